"""Our designs (not the paper's): security observer-based tracking, and the conventional
baseline of the paper's [43], with certificates proven in floating point.

Theorem 3 as printed cannot be satisfied (FINDINGS.md / REPRODUCTION.md), so this module keeps
the paper's architecture and replaces its LMIs by a two-step synthesis followed by a joint
mean-square analysis of the delayed loop (:mod:`qsec.certify`).

Architecture (paper, eqs. (25), (32)-(34)): augmented state X-bar = [X; F_a; F_s] with the
smoothed attack models (7)-(10); observer (32) with a common gain L (M = 1); controller (33)-(34)
U = U0 + K1 X-hat + K2 (X-hat - X-bar_r) with K1 = [0, -C_fa, 0] (cancels the estimated actuator
attack) and K2 = [K, 0, 0]. Common gains (M = 1); the spread of the 32 local models, which
grows with the widened operating-point box (D18), is given by :func:`model_spread`.

Synthesis
---------
1. Controller: LQR gain of the hover model with :data:`TRACKING_WEIGHTS` (both designs).
2. Observer, ``observer='kalman'`` (default, stored as ``ours_security``): the steady-state
   Kalman gain (``control.dlqe``) of the hover augmented model with
   :data:`SECURITY_OBSERVER_WEIGHTS` (:func:`kalman_security_gains`); both weight sets chosen
   by a screen on the *nonlinear* plant (``benchmarks/design_screen.py``): the gains must fly
   the paper's scenario.
3. Observer, ``observer='hinf'`` (stored as ``ours_security_hinf``): the central discrete
   H-infinity filter (:func:`hinf_filter_gain`) of the centre model for
   sum |Q1^{1/2} e|^2 <= rho_o sum |v-bar|^2, v-bar = [v, n, delta_a, delta_s] (or
   [v, n, f_a, f_s] without attack states), computed exactly through its game Riccati equation
   and bisection on rho_o, at rho_d = factor * rho_o*, regularized by fictitious channels along
   the model spread (kappa); theta = (kappa, factor, input_scale) minimizes
   max_{i in corners} ||T_i^mean(theta)||^2 of the lifted delay-mean loop (:func:`synthesize`).
   Its level is far lower than the Kalman design's, but its gains diverge on the nonlinear
   plant in the paper's scenario: at the thrust-attack step its sensor-attack state absorbs
   the z innovation (REPRODUCTION.md, 'Design').
The delta-operator LMI of the filter (:func:`observer_lmi`) is kept for reference: on this
machine Clarabel returns 'optimal_inaccurate' for one vertex and fails for four vertices or the
robust form.

Analysis (:func:`certify_design`)
---------------------------------
Rigorous mean-system bound at the distinct rules, one common P (first-order search at
:data:`SECURITY_TARGET_FACTOR` / :data:`CONVENTIONAL_TARGET_FACTOR` x that bound; the per-rule
Riccati bisection is optional), a floating-point proof of the certificate at all rules
(:func:`qsec.certify.verify_certificate`), and checks at the membership-mismatch vertices
(:data:`CHECKED_GRADE_MISMATCH`) and at every plant/observer rule pair, reported whether or not
they pass.
A failed step gives a :class:`DesignFailure` (gains kept as 'uncertified' for diagnosis), never a
design marked certified.

Conventional baseline ([43])
----------------------------
Observer without attack states (attacks are disturbances; Kalman by default, H-infinity filter
with ``observer='hinf'``, which diverges on the nonlinear plant after the thrust attack),
designed without delays, no cancellation (K1 = 0); certified, with delays, against
w = [v, n, f_a, f_s, r].
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from qsec import certify
from qsec.model import fuzzy
from qsec.model.augmented import augmented_models
from qsec.gains import ObserverBasedDesign, save_design
from qsec.model.params import Setup, paper_setup

__all__ = ["DesignResult", "DesignFailure", "model_spread", "design_vertices",
           "observer_lmi", "certify_design", "filter_level_bracket", "architecture_lower_bound", "security_design", "conventional_design",
           "standin_certificate",
           "TRACKING_WEIGHTS", "SECURITY_OBSERVER_WEIGHTS", "PREVIOUS_OBSERVER_WEIGHTS",
           "tracking_weights", "kalman_security_gains"]


@dataclass
class DesignResult:
    """A certified design: the gains (status 'certified'), the certificate and the numbers.

    Attributes
    ----------
    design : ObserverBasedDesign
    P : ndarray
        The common certificate matrix of (MS-BRL) (see :mod:`qsec.certify`).
    rho : float
        Certified level over all vertices.
    report : dict
        JSON-able: synthesis levels, lower bounds, margins, problem sizes, timings.
    """

    design: ObserverBasedDesign
    P: np.ndarray
    rho: float
    report: dict
    ok: bool = True



@dataclass
class DesignFailure:
    """An explicit failed design: why and where, the uncertified gains for diagnosis only.

    ``ok`` is False; there is no ``design`` attribute (nothing to simulate as if valid).
    """

    name: str
    stage: str
    reason: str
    gains: dict = field(default_factory=dict)
    report: dict = field(default_factory=dict)
    ok: bool = False


def _progress(progress, msg):
    if progress is not None:
        progress(msg)


def model_spread(setup: Setup) -> dict:
    """Measured spread of the 32 discrete local models (the justification of common gains).

    Returns
    -------
    dict
        'max_dA', 'max_dB' (largest entry of A_i - A_j, B_i - B_j over all pairs),
        'within_cluster_dA', 'within_cluster_dB' (the same inside the four (phi_1, theta_1)
        clusters), 'relative_dA' (max |dA| / ||hA||_max).
    """
    m = augmented_models(setup, attack_states=False, rules="fuzzy")
    A, B = m.A, m.B
    dA = np.abs(A[:, None] - A[None]).max()
    dB = np.abs(B[:, None] - B[None]).max()
    tab = fuzzy.rule_table()
    wa, wb = 0.0, 0.0
    for s1 in (0, 1):
        for s2 in (0, 1):
            idx = np.flatnonzero((tab[:, 1] == s1) & (tab[:, 3] == s2))
            wa = max(wa, np.abs(A[idx][:, None] - A[idx][None]).max())
            wb = max(wb, np.abs(B[idx][:, None] - B[idx][None]).max())
    hA = np.abs(A - np.eye(12)).max()
    return {"max_dA": float(dA), "max_dB": float(dB), "within_cluster_dA": float(wa),
            "within_cluster_dB": float(wb), "relative_dA": float(dA / hA)}


def design_vertices(setup: Setup) -> list:
    """The four design vertices: rules with (phi_1, theta_1) at their corners, others low."""
    tab = fuzzy.rule_table()
    return [int(i) for i in range(len(tab)) if tab[i, 0] == 0 and tab[i, 2] == 0 and tab[i, 4] == 0]


# ----------------------------------------------------------------------------- LMIs

def _solve(cp, prob):
    try:
        prob.solve(solver="CLARABEL")
    except Exception as exc:  # solver error -> reported as failure by the caller
        return f"solver error: {exc}"
    return prob.status


def _filter_uncertainty(A, tol=1e-10):
    """A_i - A_c = U Delta_i sigma V^T with ||Delta_i|| <= 1 over all rules (A: (M, n, n))."""
    Ac = 0.5 * (A.max(axis=0) + A.min(axis=0))
    D = A - Ac[None]
    rows = np.flatnonzero(np.abs(D).max(axis=(0, 2)) > tol)
    if rows.size == 0:
        return Ac, None, None, 0.0
    _, sv, Vt = np.linalg.svd(D[:, rows, :].reshape(-1, A.shape[2]), full_matrices=False)
    r = int(np.sum(sv > 1e-12 * sv[0]))
    V = Vt[:r].T
    U = np.zeros((A.shape[1], rows.size))
    U[rows, np.arange(rows.size)] = 1.0
    sigma = max(np.linalg.norm(D[i][rows] @ V, 2) for i in range(A.shape[0]))
    return Ac, U, V, float(sigma)


def observer_lmi(setup: Setup, attack_states: bool = True, robust: bool = False,
                 margin: float = 1e-7) -> dict:
    """Step 2: common observer gain L by the delta-operator robust H-infinity filter LMI.

    Error system (plant and observer at the same rule i, no delays):
    e(k+1) = (A-bar_i - L C-bar) e + (G-bar_w - L D-bar_w) w, z_o = Q1^{1/2} e, with
    w = [v, n, delta_a, delta_s] (attack states) or w = [v, n, f_a, f_s] (no attack states: the
    attacks enter as disturbances through B_i and D). All 32 rules are covered at once by
    A-bar_i = A-bar_c + U Delta_i sigma V^T, ||Delta_i|| <= 1 (``robust=True``; the centre
    A-bar_c of the box only with ``robust=False``). With p = Delta q, q = sigma V^T e and the
    S-procedure multiplier lam >= 0, minimize rho_o over (P > 0, Y, lam >= 0) subject to

        [[He(P A_d - Y C) + (Q1 + lam sigma^2 V V^T)/h, P B_d - Y D, P U / h, (P A_d - Y C)^T],
         [*, -(rho_o / h) I, 0, (P B_d - Y D)^T],
         [*, *, -(lam / h) I, U^T P / h],
         [*, *, *, -P / h]]  < 0,

    A_d = (A-bar_c - I)/h, B_d = G-bar_w/h, L = h P^{-1} Y (the discrete bounded-real lemma of
    the error system with inputs [w; p], divided by h).

    Returns
    -------
    dict with 'L' (n, 6), 'rho' (squared level), 'lambda', 'status', 'seconds', 'size'.
    """
    import cvxpy as cp
    from qsec.model.quadrotor import sensor_attack_matrix
    t0 = time.perf_counter()
    h = setup.h
    m = augmented_models(setup, attack_states=attack_states, rules="fuzzy")
    n = m.n_states
    q1, _ = certify._weights(setup, n)
    Cm = m.C[0]
    Ac, U, V, sigma = _filter_uncertainty(m.A)
    Bc = 0.5 * (m.B.max(axis=0) + m.B.min(axis=0))
    if attack_states:
        G, D = m.G, m.D
    else:
        # attacks as disturbances: f_a through B (its rule spread is small; centre used), f_s via D
        G = np.hstack([m.G[:, :18], Bc, np.zeros((12, 1))])
        D = np.hstack([m.D[:, :18], np.zeros((6, 4)), sensor_attack_matrix(setup.attacks)])
    if not robust or U is None:
        U = np.zeros((n, 0))
        V = np.zeros((n, 0))
    nw, nu = G.shape[1], U.shape[1]
    P = cp.Variable((n, n), symmetric=True)
    Y = cp.Variable((n, 6))
    r = cp.Variable()
    lam = cp.Variable(nonneg=True)
    Ad = (Ac - np.eye(n)) / h
    Bd = G / h
    PA = P @ Ad - Y @ Cm
    PB = P @ Bd - Y @ D
    Q = np.diag(q1) / h
    Z = np.zeros
    blocks = [[PA + PA.T + Q + lam * (sigma ** 2 / h) * (V @ V.T), PB, P @ U / h, PA.T],
              [PB.T, -(r / h) * np.eye(nw), Z((nw, nu)), PB.T],
              [U.T @ P / h, Z((nu, nw)), -(lam / h) * np.eye(nu), U.T @ P / h],
              [PA, PB, P @ U / h, -P / h]]
    if nu == 0:
        blocks = [[b for j, b in enumerate(row) if j != 2] for i, row in enumerate(blocks) if i != 2]
    M = cp.bmat(blocks)
    M = 0.5 * (M + M.T)
    side = 2 * n + nw + nu
    prob = cp.Problem(cp.Minimize(r), [P >> margin * np.eye(n), M << -margin * np.eye(side)])
    status = _solve(cp, prob)
    out = {"status": status, "seconds": time.perf_counter() - t0, "robust": bool(robust),
           "sigma": sigma, "uncertainty_rank": int(V.shape[1]),
           "size": {"lmis": 1, "side": int(side),
                    "variables": n * (n + 1) // 2 + 6 * n + 2}}
    if P.value is None or Y.value is None:
        out.update(L=None, rho=np.inf, **{"lambda": np.nan})
        return out
    out.update(L=h * np.linalg.solve(P.value, Y.value), rho=float(r.value),
               **{"lambda": float(lam.value)})
    return out


# ----------------------------------------------------------------------------- Riccati synthesis

def hinf_filter_gain(A, B, C, D, Cz, rho):
    """Central discrete H-infinity filter gain for sum |Cz e|^2 <= rho sum |w|^2, or None.

    Error system e(k+1) = (A - L C) e + (B - L D) w. Its transpose is a state-feedback game
    zeta(k+1) = A^T zeta + C^T u + Cz^T w~ with cost |B^T zeta + D^T u|^2 - rho |w~|^2 and
    u = -L^T zeta; its game Riccati equation (``scipy.linalg.solve_discrete_are`` with the
    indefinite weight diag(D D^T, -rho I)) has a stabilizing solution X >= 0 with
    rho I - (Schur complement) > 0 iff the level rho is achievable (bounded-real lemma).

    Returns
    -------
    (L, reason)
        L is None when rho is not achieved (reason says why).
    """
    import scipy.linalg as sla
    n, ny, nz = A.shape[0], C.shape[0], Cz.shape[0]
    a = A.T
    b = np.hstack([C.T, Cz.T])
    q = B @ B.T
    r = sla.block_diag(D @ D.T, -rho * np.eye(nz))
    s = np.hstack([B @ D.T, np.zeros((n, nz))])
    try:
        X = sla.solve_discrete_are(a, b, q, r, s=s)
    except Exception as exc:
        return None, f"Riccati: {exc}"
    X = 0.5 * (X + X.T)
    if not np.all(np.isfinite(X)) or np.linalg.eigvalsh(X)[0] < -1e-9 * max(1.0, np.abs(X).max()):
        return None, "Riccati solution not positive semidefinite"
    Rt = r + b.T @ X @ b
    Ryy = Rt[:ny, :ny]
    if np.linalg.eigvalsh(Ryy)[0] <= 0:
        return None, "output block not positive definite"
    Sc = Rt[ny:, ny:] - Rt[ny:, :ny] @ np.linalg.solve(Ryy, Rt[:ny, ny:])
    if np.linalg.eigvalsh(Sc)[-1] >= 0:
        return None, "disturbance block not negative definite"
    F = np.linalg.solve(Rt, b.T @ X @ a + s.T)
    L = F[:ny].T
    if np.max(np.abs(np.linalg.eigvals(A - L @ C))) >= 1.0:
        return None, "A - L C not Schur"
    return L, "ok"


def optimal_filter_level(A, B, C, D, Cz, lo=1e-3, hi=1e8, rel_tol=1e-3):
    """Smallest achievable filter level rho_o*: the feasible end of :func:`filter_level_bracket`."""
    return filter_level_bracket(A, B, C, D, Cz, lo, hi, rel_tol)[1]


def filter_level_bracket(A, B, C, D, Cz, lo=1e-3, hi=1e8, rel_tol=1e-4):
    """(infeasible, feasible) bracket of the optimal a priori H-infinity filter level.

    The level rho is achievable by some strictly causal linear estimator of Cz x(k) from
    y(0..k-1) iff the game Riccati equation of :func:`hinf_filter_gain` has its stabilizing
    solution (the a priori H-infinity filtering theorem; the central filter has the observer
    form (32)). Bisection in log scale; the lower end is a level the Riccati test rejects.

    Returns
    -------
    (rho_lo, rho_hi) : floats; (inf, inf) when even ``hi`` is not achieved.
    """
    if hinf_filter_gain(A, B, C, D, Cz, hi)[0] is None:
        return np.inf, np.inf
    if hinf_filter_gain(A, B, C, D, Cz, lo)[0] is not None:
        return 0.0, lo
    while hi / lo > 1 + rel_tol:
        mid = np.sqrt(lo * hi)
        if hinf_filter_gain(A, B, C, D, Cz, mid)[0] is None:
            lo = mid
        else:
            hi = mid
    return float(lo), float(hi)


def architecture_lower_bound(setup: Setup, rules=None) -> dict:
    """A lower bound on rho valid for every choice of gains of the architecture (ours).

    Whatever K1, K2 and L are, the performance output z of the certificate contains
    Q1^{1/2} e with e = X-bar - X-hat, and without delays the error of observer (32) obeys
    e(k+1) = (A-bar_i - L C-bar) e + (G-bar - L D-bar) w: it does not depend on the controller
    (the observer knows u). X-hat(k) is a strictly causal estimate of X-bar(k) from y(0..k-1),
    so sum |Q1^{1/2} e|^2 / sum |w|^2 can be no smaller than the optimal a priori H-infinity
    filtering level of (A-bar_i, G-bar, C-bar, D-bar, Q1^{1/2}) over *all* strictly causal
    estimators, at every rule i the certificate covers. We take w = [v, n, delta_a, delta_s]
    (the reference channel only adds).

    Scope: exact (up to the Riccati test) for the loop without network delays; with the
    Bernoulli delays the error also depends on u - u_p and on older measurements, and the
    bound is not proven there (the observer's information can only shrink with delays, but
    the controller then enters the error).

    Parameters
    ----------
    setup : Setup
    rules : sequence of int, optional
        Default all 32 (16 distinct models are evaluated once each).

    Returns
    -------
    dict
        'per_rule' {rule: [rho_lo, rho_hi]}, 'lower_bound' (max over rules of rho_lo),
        'argmax_rule', 'scope'.
    """
    m = augmented_models(setup, attack_states=True, rules="fuzzy")
    q1, _ = certify._weights(setup, m.n_states)
    G, D = m.G[:, :23], m.D[:, :23]
    Cz = np.diag(np.sqrt(q1))
    rules = range(m.n_rules) if rules is None else [int(r) for r in rules]
    per_rule, seen = {}, {}
    for r in rules:
        key = m.A[r].tobytes()
        if key not in seen:
            seen[key] = filter_level_bracket(m.A[r], G, m.C[0], D, Cz)
        per_rule[r] = list(seen[key])
    arg = max(per_rule, key=lambda r: per_rule[r][0])
    return {"per_rule": per_rule, "lower_bound": float(per_rule[arg][0]), "argmax_rule": int(arg),
            "scope": "loop without network delays; a priori H-infinity filtering level of the "
                     "estimation channel"}


def _filter_data(setup: Setup, attack_states: bool):
    """Centre model and disturbance maps of the observer-error system (no delays)."""
    from qsec.model.quadrotor import sensor_attack_matrix
    m = augmented_models(setup, attack_states=attack_states, rules="fuzzy")
    n = m.n_states
    q1, _ = certify._weights(setup, n)
    Ac, U, V, sigma = _filter_uncertainty(m.A)
    Bc = 0.5 * (m.B.max(axis=0) + m.B.min(axis=0))
    if attack_states:
        G, D = m.G[:, :23], m.D[:, :23]
    else:
        G = np.hstack([m.G[:, :18], Bc, np.zeros((12, 1))])
        D = np.hstack([m.D[:, :18], np.zeros((6, 4)), sensor_attack_matrix(setup.attacks)])
    return m, Ac, Bc, U, V, sigma, G, D, np.diag(np.sqrt(q1))


def observer_gain(setup: Setup, attack_states: bool, level_factor: float,
                  robustness: float = 0.0):
    """Observer gain L: central H-infinity filter of the centre model at rho_d = factor rho_o*.

    With ``robustness`` = kappa > 0 the model-spread directions are added as fictitious
    channels (input kappa U, output kappa sigma V^T): the S-procedure form of the robust filter
    with a fixed multiplier, used here as a regularizer (the unweighted S-procedure, which would
    guarantee all 32 rules, is infeasible for every level: measured).

    Returns
    -------
    dict with 'L', 'rho_opt' (rho_o* of the regularized problem), 'rho_design'.
    """
    m, Ac, Bc, U, V, sigma, G, D, Cz = _filter_data(setup, attack_states)
    if robustness > 0 and U is not None:
        B = np.hstack([G, robustness * U])
        Dx = np.hstack([D, np.zeros((D.shape[0], U.shape[1]))])
        Czx = np.vstack([Cz, robustness * sigma * V.T])
    else:
        B, Dx, Czx = G, D, Cz
    Cm = m.C[0]
    rho_opt = optimal_filter_level(Ac, B, Cm, Dx, Czx)
    if not np.isfinite(rho_opt):
        return {"L": None, "rho_opt": rho_opt, "rho_design": np.inf}
    rd = level_factor * rho_opt
    L, why = hinf_filter_gain(Ac, B, Cm, Dx, Czx, rd)
    return {"L": L, "rho_opt": float(rho_opt), "rho_design": float(rd), "reason": why}


def tracking_gain(setup: Setup, input_scale: float = 1.0, state_weights=None):
    """State-feedback gain K (u = K x) of the centre plant model by ``control.dlqr``.

    Weights: the stand-in LQR weights (:data:`qsec.standin.DEFAULT_STATE_WEIGHTS`,
    :data:`~qsec.standin.DEFAULT_INPUT_WEIGHTS`), the input weights scaled by ``input_scale``.
    """
    import control
    from qsec.design.standin import DEFAULT_INPUT_WEIGHTS, DEFAULT_STATE_WEIGHTS
    m = augmented_models(setup, attack_states=False, rules="fuzzy")
    Ac = 0.5 * (m.A.max(axis=0) + m.A.min(axis=0))
    Bc = 0.5 * (m.B.max(axis=0) + m.B.min(axis=0))
    sw = DEFAULT_STATE_WEIGHTS if state_weights is None else state_weights
    K, _, _ = control.dlqr(Ac, Bc, np.diag(sw), input_scale * np.diag(DEFAULT_INPUT_WEIGHTS))
    return -np.asarray(K)


def _assemble(setup: Setup, attack_states: bool, K, L, name, label, status="uncertified",
              info=None) -> ObserverBasedDesign:
    n = L.shape[0]
    K1 = np.zeros((4, n))
    K2 = np.zeros((4, n))
    K2[:, :12] = K
    if attack_states:
        K1[:, 12:16] = -np.eye(4)          # cancel f-hat_a(k) = C_fa F-hat_a(k), form (33)
    return ObserverBasedDesign(name=name, K1=K1, K2=K2, L=L, attack_states=attack_states,
                               lag=setup.lag, status=status, label=label, info=info or {})


def synthesis_objective(setup: Setup, design: ObserverBasedDesign, vertices, n_freq=200) -> float:
    """max over the given vertices of the squared peak gain of the lifted mean system.

    This is the lower bound (:func:`qsec.certify.mean_system_hinf`) of the certified rho at
    those vertices: the quantity the synthesis grid minimizes.
    """
    try:
        loop = certify.lifted_loop(setup, design, vertices=vertices)
    except ValueError:
        return np.inf
    return max(certify.mean_system_hinf(loop, v, n_freq)[0] for v in range(loop.n_vertices))


DEFAULT_GRID = {"level_factor": (1.1, 1.5, 3.0, 10.0), "robustness": (0.0, 0.3, 1.0, 3.0),
                "input_scale": (1.0,)}
QUICK_GRID = {"level_factor": (1.5, 3.0), "robustness": (0.0, 1.0), "input_scale": (1.0,)}


def synthesize(setup: Setup, attack_states: bool = True, grid=None, vertices=None,
               progress=None) -> dict:
    """Two-step synthesis: filter gain L (robust H-infinity filter) and LQR K, over a grid.

    The optimization written down: minimize over theta = (level_factor, robustness,
    input_scale) the largest squared H-infinity norm of the lifted mean loop over the design
    vertices (:func:`synthesis_objective`), where L(theta) is the central H-infinity filter of
    the centre model and K(theta) the LQR gain (both exact Riccati solutions).

    Returns
    -------
    dict with 'K', 'L', 'theta', 'objective', 'table' (every grid point), 'seconds'.
    """
    t0 = time.perf_counter()
    grid = DEFAULT_GRID if grid is None else grid
    vertices = design_vertices(setup) if vertices is None else list(vertices)
    table = []
    best = None
    Ks = {s: tracking_gain(setup, s) for s in grid["input_scale"]}
    for kappa in grid["robustness"]:
        for lf in grid["level_factor"]:
            obs = observer_gain(setup, attack_states, lf, kappa)
            for s, K in Ks.items():
                row = {"level_factor": lf, "robustness": kappa, "input_scale": s,
                       "rho_filter_opt": obs["rho_opt"], "rho_filter_design": obs["rho_design"]}
                if obs["L"] is None:
                    row["objective"] = np.inf
                else:
                    d = _assemble(setup, attack_states, K, obs["L"], "tmp", "tmp")
                    row["objective"] = synthesis_objective(setup, d, vertices)
                table.append(row)
                _progress(progress, f"synthesis: kappa={kappa:g} factor={lf:g} input_scale={s:g}"
                                    f" -> objective {row['objective']:.4g}")
                if best is None or row["objective"] < best[0]:
                    best = (row["objective"], K, obs["L"], row)
    return {"K": best[1], "L": best[2], "theta": best[3], "objective": float(best[0]),
            "table": table, "vertices": vertices, "seconds": time.perf_counter() - t0}


# ----------------------------------------------------------------------------- certification

def certify_design(setup: Setup, design: ObserverBasedDesign, vertices=None,
                   target_factor: float = 1.25, max_eval: int = 3000, margin: float = 1e-9,
                   relative_margin: float = 1e-10, steps: int = 1, pairs: bool = True,
                   n_freq: int = 120, vertex_bisection: bool = False, mismatch=None,
                   mismatch_rounds: int = 1, mismatch_max_eval: int = 600,
                   progress=None) -> dict:
    """Joint analysis (step 3): lower bounds, per-vertex optimum, one common P, re-checks.

    1. The rules whose lifted matrices coincide are certified once (16 distinct of 32:
       z2 enters only through linear drag; :func:`qsec.certify.distinct_rules`).
    2. Rigorous lower bound: the mean-system bound (:func:`qsec.certify.mean_system_hinf`,
       a frequency grid; any frequency gives a valid bound) at every distinct vertex.
    3. With ``vertex_bisection``, the per-vertex optimum rho_v at the vertex of the largest
       mean-system bound (Riccati bisection; its feasible end re-checked by eigenvalues, its
       infeasible end a level the Riccati rejects: reported, not claimed as a proof). By
       default rho_v is replaced by the mean-system bound (measured within 0.1 % of rho_v).
    4. One common P: first-order search (:func:`qsec.certify.first_order_common_P`) at
       rho = target_factor * rho_v over the distinct vertices, started from the Riccati
       solution of the vertex-averaged loop. With ``mismatch`` (a bound delta_q on the
       difference of the premise grades of X and X-hat, per premise) the search also covers
       the vertices of bounded plant/observer membership mismatch
       (:func:`qsec.certify.mismatch_grade_vertices`, :class:`qsec.certify.BlendedLoops`) by
       an active set (:func:`qsec.certify.active_set_common_P`, ``mismatch_rounds`` rounds of
       at most ``mismatch_max_eval`` evaluations) started from the rules' solution; if that
       fails, the rules' certificate stands and the mismatch is reported as not covered.
       ``mismatch_rounds=1`` (default) only checks the rules' P at the mismatch vertices:
       further rounds cost minutes each and, for ``ours_security`` at delta = 0.02, failed in
       round 2 (64 vertices, 600 evaluations; REPRODUCTION.md, 'Design').
    5. The judge: :func:`qsec.certify.verify_certificate` (a floating-point proof with the
       margin ``relative_margin`` relative to the norm of each assembled matrix in the
       coordinates P^{-1/2}) at every requested rule ('ok') and, with ``mismatch``, at every
       mismatch vertex ('mismatch' -> 'passed'). Reported beside it: the eigenvalues in the original coordinates
       (:func:`qsec.certify.check_certificate`, margin relative to ||Phi_v||), the check
       (``pairs``) at every ordered pair (plant rule i, observer rule j) of distinct rules
       (the unrestricted double sum, delta = 1), and the largest perturbation of P the
       certificate survives (:func:`qsec.certify.perturbation_radius`).

    Returns
    -------
    dict
        'ok' (a common P proven at all rules and mismatch vertices), 'P', 'rho', 'check',
        'verified', 'mismatch', 'lower_bound' (rigorous, mean system), 'vertexwise', 'pairs'
        (the unrestricted double-sum check), 'perturbation', 'size', timings.
    """
    t0 = time.perf_counter()
    full = certify.lifted_loop(setup, design, vertices=vertices)
    first, _ = certify.distinct_rules(full)
    rules = [int(full.vertices[v]) for v in first]
    loop = certify.lifted_loop(setup, design, vertices=rules)
    size = full.size()
    size["distinct_vertices"] = loop.n_vertices
    _progress(progress, f"analysis: lifted loop {size}")
    lbs = np.array([certify.mean_system_hinf(loop, v, n_freq)[0] for v in range(loop.n_vertices)])
    out = {"size": size, "lower_bounds_mean_system": lbs.tolist(), "distinct_rules": rules,
           "vertices": full.vertices.tolist(), "modes": [list(m) for m in loop.modes],
           "probabilities": loop.probabilities.tolist(), "margin": float(margin),
           "relative_margin": float(relative_margin),
           "seconds_lower_bound": time.perf_counter() - t0}
    if not np.all(np.isfinite(lbs)):
        out.update(ok=False, reason="the delay-mean loop is unstable at some vertex",
                   seconds=time.perf_counter() - t0)
        return out
    _progress(progress, f"analysis: mean-system bound {lbs.max():.6g} (rule "
                        f"{rules[int(np.argmax(lbs))]}, rigorous)")
    t1 = time.perf_counter()
    v_star = int(np.argmax(lbs))
    out["lower_bound_mean_system"] = float(lbs.max())
    out["lower_bound"] = float(lbs.max())
    out["lower_bound_kind"] = "rigorous: H-infinity norm of the delay-mean system (E z follows it)"
    rho_base = float(lbs.max())
    if vertex_bisection:
        vo = certify.vertex_optimum(loop, v_star, rel_tol=1e-2)
        if not np.isfinite(vo["rho"]):
            out.update(ok=False, reason=f"no level found at rule {rules[v_star]}",
                       seconds=time.perf_counter() - t0)
            return out
        sub = certify.lifted_loop(setup, design, vertices=[rules[v_star]])
        chk_v = certify.check_certificate(sub, vo["P"], vo["rho"], margin)
        out["vertexwise"] = {"rules": [rules[v_star]], "rho": [vo["rho"]],
                             "rho_riccati_rejected": [vo["rho_infeasible"]],
                             "max_eigenvalues": [float(chk_v.max_eigenvalues[0])],
                             "passed": bool(chk_v.passed), "rho_max": float(vo["rho"]),
                             "seconds": time.perf_counter() - t1}
        _progress(progress, f"analysis: rule {rules[v_star]}: rho_v = {vo['rho']:.6g} (re-check "
                            f"{chk_v.max_eigenvalues[0]:.2e}); Riccati rejects "
                            f"{vo['rho_infeasible']:.6g}")
        rho_base = float(vo["rho"])
    t2 = time.perf_counter()
    A, B, Q, Ws, pr = certify._vertex_data(loop, None, 1e-6)
    best = None
    history = []
    rho = target_factor * rho_base
    if mismatch is not None and vertices is not None:
        raise ValueError("mismatch: the mismatch vertices blend all rules; use vertices=None "
                         "or mismatch=None")
    if mismatch is not None:
        # the vertices of bounded plant/observer membership mismatch (certify.BlendedLoops)
        blend = certify.BlendedLoops(setup, design)
        g, gh = certify.mismatch_grade_vertices(mismatch, blend.relevant)
        _progress(progress, f"analysis: {g.shape[0]} membership-mismatch vertices "
                            f"(|h-grade(X) - h-grade(X-hat)| <= {list(mismatch)})")
    for step in range(steps):
        r = certify.riccati_policy_iteration(A, B, pr, Q, rho * np.eye(loop.n_inputs), Ws)
        if not r.feasible:
            history.append({"rho": rho, "result": "averaged Riccati infeasible"})
            break
        res = certify.first_order_common_P(loop, rho, r.P, max_eval=max_eval, progress=progress)
        entry = {"rho": rho, "evaluations": res["evaluations"],
                 "max_scaled_eigenvalue": res["max_scaled_eigenvalue"]}
        if res["P"] is not None:
            # the judge: a floating-point proof at every rule (certify.verify_certificate);
            # the eigenvalues in the original coordinates are reported beside it
            vchk = certify.verify_certificate(full, res["P"], rho, relative_margin,
                                              congruence="P", precision="extended")
            chk = certify.check_certificate(full, res["P"], rho, margin)
            entry.update(check_max_eigenvalue=float(chk.max_eigenvalues.max()),
                         verified=bool(vchk.passed),
                         worst_equilibrated_relative=vchk.worst_relative())
            if vchk.passed:
                best = (rho, res["P"], chk, vchk, res["S"], r.P)
        history.append(entry)
        if best is None or best[0] != rho:
            break
        nxt = 0.5 * (rho + float(lbs.max()))
        if rho - nxt < 0.01 * rho:
            break
        rho = nxt
    out["common"] = {"history": _jsonable(history), "seconds": time.perf_counter() - t2,
                     "method": "L-BFGS on squared-hinge eigenvalue penalty, scaled by the "
                               "vertex-averaged Riccati P"}
    if best is None:
        out.update(ok=False, reason="no common P over all rules passed the verified re-check "
                                    f"(tried rho = {history[0]['rho']:.5g})" if history else
                   "the averaged Riccati equation has no solution", seconds=time.perf_counter() - t0)
        return out
    if mismatch is not None:
        # extend the certificate to the membership-mismatch vertices: an active-set search
        # from the rules' solution, at the same rho; without success the rules' P stays and
        # the mismatch is reported as not covered (with the count of proven vertices)
        t4 = time.perf_counter()
        rho_m, P_m, _, _, S_m, P0_m = best
        ext = certify.active_set_common_P(loop, blend, g, gh, rho_m, P0_m, relative_margin,
                                          max_eval=mismatch_max_eval, rounds=mismatch_rounds,
                                          progress=progress, S0=S_m)
        ok_ext = False
        # the active set judged in double precision; the claim is judged in extended below
        if ext["P"] is not None and ext["extra_check"].passed:
            v2 = certify.verify_certificate(full, ext["P"], rho_m, relative_margin,
                                            congruence="P", precision="extended")
            if v2.passed:
                ok_ext = True
                best = (rho_m, ext["P"], certify.check_certificate(full, ext["P"], rho_m, margin),
                        v2, None, None)
        # the claim is judged in extended precision; a failure is reported from the
        # active set's double-precision check (the counts differ only in rounding bounds)
        last = (certify.verify_blends(blend, g, gh, best[1], rho_m, relative_margin)
                if ok_ext else ext["extra_check"])
        out["mismatch"] = {
            "delta": [float(x) for x in mismatch], "premises": list(fuzzy.PREMISE_NAMES),
            "relevant": [fuzzy.PREMISE_NAMES[q] for q in blend.relevant],
            "vertices": int(g.shape[0]), "passed": bool(ok_ext and last.passed),
            "proven_vertices": int(last.verified.sum()),
            "worst_equilibrated_relative": last.worst_relative(),
            "active_set": _jsonable(ext["history"]), "evaluations": int(ext["evaluations"]),
            "seconds": time.perf_counter() - t4}
        _progress(progress, f"analysis: mismatch vertices {'proven' if ok_ext else 'NOT proven'}"
                            f" ({int(last.verified.sum())} of {g.shape[0]})")
    rho, P, chk, vchk = best[:4]
    if pairs and len(rules) > 1:
        t3 = time.perf_counter()
        ij = [(i, j) for i in rules for j in rules if i != j]
        pl = certify.lifted_loop(setup, design, vertices=[i for i, _ in ij],
                                 observer_rules=[j for _, j in ij])
        pc = certify.check_certificate(pl, P, rho, margin)
        pv = certify.verify_certificate(pl, P, rho, relative_margin, congruence="P")
        worst = int(np.argmax(pv.equilibrated_relative))
        out["pairs"] = {"count": len(ij), "passed": bool(pv.passed),
                        "proven": int(pv.verified.sum()),
                        "max_eigenvalue": float(pc.max_eigenvalues.max()),
                        "max_relative_to_norm": float(pc.relative_to_norm.max()),
                        "worst_equilibrated_relative": pv.worst_relative(),
                        "failed": int(np.sum(~pv.verified)), "worst_pair": list(ij[worst]),
                        "seconds": time.perf_counter() - t3}
        _progress(progress, f"analysis: unrestricted double sum ({len(ij)} pairs): "
                            f"{'proven' if pv.passed else 'NOT proven'} ({int(pv.verified.sum())} "
                            f"proven), max eigenvalue {pc.max_eigenvalues.max():.3e}")
    pert = certify.perturbation_radius(full, P, rho)
    pert.update(certify.relative_perturbation_radius(full, P, rho))
    out["perturbation"] = pert
    out.update(ok=True, P=P, rho=float(rho), check=chk,
               max_eigenvalue=float(chk.max_eigenvalues.max()),
               max_relative_eigenvalue=float(chk.relative.max()),
               max_eigenvalue_relative_to_norm=float(chk.relative_to_norm.max()),
               min_eig_P=float(chk.min_eig_P), tightness=float(rho / lbs.max()),
               verified={"passed": bool(vchk.passed), "relative_margin": float(relative_margin),
                         "worst_equilibrated_relative": vchk.worst_relative(),
                         "max_error_bound_relative": float(vchk.error_bound_relative.max()),
                         "P_verified": bool(vchk.P_verified),
                         "method": "Rump's floating-point Cholesky proof in the coordinates "
                                   "T = P^(-1/2) (then exact power-of-two equilibration), "
                                   "assembly and transformation errors bounded"},
               seconds=time.perf_counter() - t0)
    return out


def _result(setup, name, label, attack_states, K, L, cert, extra_info, t0):
    info = dict(extra_info)
    rep = {k: v for k, v in cert.items() if k not in ("P", "check", "P_vertices")}
    if "check" in cert:
        rep["check_max_eigenvalues"] = cert["check"].max_eigenvalues.tolist()
        rep["check_cholesky_ok"] = bool(np.all(cert["check"].cholesky_ok))
    rep["total_seconds"] = time.perf_counter() - t0
    info.update(certificate=_jsonable(rep))
    if not cert.get("ok", False):
        unc = _assemble(setup, attack_states, K, L, name, label + " [common-P certificate FAILED: "
                        "uncertified]", status="uncertified", info=info)
        return DesignFailure(name=name, stage="certificate", reason=cert.get("reason", "failed"),
                             gains={"K": K, "L": L, "design": unc}, report=info)
    design = _assemble(setup, attack_states, K, L, name, label, status="certified", info=info)
    return DesignResult(design=design, P=cert["P"], rho=float(cert["rho"]), report=info)


TRACKING_WEIGHTS = {"position": 10.2, "velocity": 326.0, "angle": 56.8, "rate": 0.807,
                    "yaw": 15.4, "thrust_input": 0.0811, "torque_input": 0.884}
"""LQR weights of the tracking controller K (ours; both shipped designs use the same K):
diagonal state weights on positions, velocities, roll/pitch, angular rates and yaw, input
weights on the thrust and the torques. Chosen, with :data:`SECURITY_OBSERVER_WEIGHTS`, by a
screen on the *nonlinear* plant in the paper's scenario (REPRODUCTION.md, 'Design'); then
re-screened alone (observer fixed, about 160 candidates, 10-30 runs each, the best 7 on 100
runs) for the x/y tracking target, which :data:`PREVIOUS_TRACKING_WEIGHTS` missed."""

PREVIOUS_TRACKING_WEIGHTS = {"position": 6.34, "velocity": 28.4, "angle": 36.0, "rate": 5.14,
                             "yaw": 15.8, "thrust_input": 0.0227, "torque_input": 1.5}
"""The tracking weights shipped before the re-screen (kept for the ablation table): x / y
tracking RMS after 10 s 0.171 / 0.164 m against the target 0.15."""

SECURITY_OBSERVER_WEIGHTS = {"disturbance_std": 0.00624, "thrust_increment_std": 0.657,
                             "torque_increment_std": 0.00088,
                             "yaw_torque_increment_std": 0.000197,
                             "sensor_increment_std": 0.00734,
                             "position_noise_std": 0.0111, "angle_noise_std": 0.00911}
"""Kalman weights of the security observer (ours): std per sample of v, of the thrust,
roll/pitch-torque and yaw-torque increments delta_a, of delta_s, and the measurement-noise
std assumed on positions and on angles. Slow torque-attack estimation keeps the measurement
noise out of the cancelled torques; the price is a large certified rho (the worst case is a
slow torque ramp): see REPRODUCTION.md, 'Design'."""

CONVENTIONAL_TARGET_FACTOR = 2.0
"""Level of the common-P search of ``conventional`` as a multiple of its rigorous lower bound
(ours). With the re-screened tracking gain, 1.25 stopped at a max scaled eigenvalue of +1.7e-6
after 3001 evaluations (130 s)."""

SECURITY_TARGET_FACTOR = 4.0
"""Level of the common-P search of ``ours_security`` as a multiple of its rigorous lower bound
(ours). At 1.25 (the conventional design's level) the search found no P in 3001 evaluations
(42 min); at 4 it finds one in about 1400 evaluations (about 3 min on one core)."""

CHECKED_GRADE_MISMATCH = (1.0, 0.1, 0.1, 0.1, 0.1)
"""Bound delta_q on the plant/observer premise-grade mismatch |G_q(X) - G_q(X-hat)| at which
the certificate of ``ours_security`` is checked (ours; order of
:data:`qsec.fuzzy.PREMISE_NAMES`; z2 moves no local model, so any mismatch of it is immaterial:
1.0). The simulator flies the plant on h(X) and the observer on h(X-hat); the paper's proof
takes them equal. 0.1 contains every flown sample after 10 s (100 runs; the share is stored in
``data/design/scorecard.csv``). The unrestricted double sum (delta = 1) cannot be certified for
these gains: some frozen plant/observer pairs are not mean-square stable."""

PREVIOUS_OBSERVER_WEIGHTS = {"disturbance_std": 0.05, "thrust_increment_std": 2.0,
                             "torque_increment_std": 0.1, "yaw_torque_increment_std": 0.1,
                             "sensor_increment_std": 0.05,
                             "position_noise_std": 0.01, "angle_noise_std": 0.01}
"""The weights of the first shipped design (kept for the ablation table), with the stand-in's
LQR weights :data:`qsec.standin.DEFAULT_STATE_WEIGHTS`."""


def _checked_weights(defaults: dict, overrides, field: str) -> dict:
    """``defaults`` updated by ``overrides``; unknown names and non-positive values raise."""
    w = dict(defaults)
    for key in (overrides or {}):
        if key not in w:
            raise ValueError(f"{field}.{key}: unknown; expected {sorted(w)}")
    w.update(overrides or {})
    for key, val in w.items():
        if not (np.isfinite(val) and val > 0):
            raise ValueError(f"{field}.{key}: must be finite and > 0, got {val}")
    return w


def tracking_weights(weights=None):
    """LQR (state, input) diagonals from :data:`TRACKING_WEIGHTS` with overrides (checked).

    ``weights='standin'`` gives the stand-in's :data:`qsec.standin.DEFAULT_STATE_WEIGHTS` and
    :data:`qsec.standin.DEFAULT_INPUT_WEIGHTS` (the first shipped design's controller).
    """
    from qsec.design import standin  # same floor: the stand-in's weights
    if isinstance(weights, str):
        if weights != "standin":
            raise ValueError(f"lqr_weights: a dict of overrides or 'standin', got {weights!r}")
        return standin.DEFAULT_STATE_WEIGHTS, standin.DEFAULT_INPUT_WEIGHTS
    w = _checked_weights(TRACKING_WEIGHTS, weights, "tracking_weights")
    state = [w["position"], w["velocity"]] * 3 + [w["angle"], w["rate"]] * 2 + [w["yaw"], w["rate"]]
    inputs = [w["thrust_input"]] + [w["torque_input"]] * 3
    return tuple(state), tuple(inputs)


def kalman_security_gains(setup: Setup, kalman_weights=None, lqr_weights=None):
    """Gains of the Kalman security design from named weights (synthesis only, uncertified).

    Parameters
    ----------
    setup : Setup
    kalman_weights : dict, optional
        Overrides of :data:`SECURITY_OBSERVER_WEIGHTS`.
    lqr_weights : dict or 'standin', optional
        See :func:`tracking_weights`.

    Returns
    -------
    (ObserverBasedDesign, dict)
        The stand-in construction (``control.dlqr`` x ``control.dlqe`` on the hover models)
        with these weights, and the checked observer weights.
    """
    from qsec.design import standin  # same floor: the stand-in's Riccati gain routines
    w = _checked_weights(SECURITY_OBSERVER_WEIGHTS, kalman_weights, "kalman_weights")
    state_w, input_w = tracking_weights(lqr_weights)
    t_std, y_std = w["torque_increment_std"], w["yaw_torque_increment_std"]
    gains = standin.standin_security_design(
        setup, state_weights=state_w, input_weights=input_w,
        actuator_increment_std=(w["thrust_increment_std"], t_std, t_std, y_std),
        disturbance_std=w["disturbance_std"], sensor_increment_std=w["sensor_increment_std"],
        measurement_std=(w["position_noise_std"],) * 3 + (w["angle_noise_std"],) * 3)
    return gains, w


def security_design(setup: Setup | None = None, vertices=None, grid=None, max_eval: int = 3000,
                    progress=None, observer: str = "kalman", kalman_weights=None,
                    lqr_weights=None, name: str | None = None, certify_options=None):
    """Our certified security design (module docstring): synthesis, analysis, re-check.

    Parameters
    ----------
    setup : Setup, optional
        Default :func:`qsec.params.paper_setup`.
    vertices : sequence of int, optional
        Rules to certify (default all 32); the synthesis uses :func:`design_vertices`
        restricted to them.
    grid : dict, optional
        Synthesis grid of the 'hinf' observer (default :data:`DEFAULT_GRID`).
    max_eval : int
        Evaluation budget of each first-order common-P search.
    progress : callable(str), optional
    observer : {'kalman', 'hinf'}
        'kalman' (default): the steady-state Kalman gain (``control.dlqe``) of the hover
        augmented model with :data:`SECURITY_OBSERVER_WEIGHTS`, with the LQR gain of
        :data:`TRACKING_WEIGHTS`: the gains that fly the nonlinear plant;
        stored as 'ours_security'. 'hinf': the grid synthesis of :func:`synthesize` (central
        H-infinity filter x LQR, lowest mean-system bound), stored as 'ours_security_hinf';
        its gains diverge on the nonlinear plant in the paper's scenario.
    kalman_weights : dict, optional
        Overrides of :data:`SECURITY_OBSERVER_WEIGHTS` (e.g. :data:`PREVIOUS_OBSERVER_WEIGHTS`).
    lqr_weights : dict or 'standin', optional
        Overrides of :data:`TRACKING_WEIGHTS`, or 'standin' for the stand-in's LQR weights.
    name : str, optional
        Stored name (default 'ours_security' / 'ours_security_hinf').
    certify_options : dict, optional
        Keyword arguments of :func:`certify_design` (e.g. ``target_factor``, ``vertex_bisection``).

    Returns
    -------
    DesignResult or DesignFailure
        Either way the same certification (step 3) judged by the eigenvalue re-check.
    """
    t0 = time.perf_counter()
    setup = paper_setup() if setup is None else setup
    dv = design_vertices(setup)
    if vertices is not None:
        dv = [v for v in dv if v in set(int(x) for x in vertices)] or [int(vertices[0])]
    if observer not in ("kalman", "hinf"):
        raise ValueError(f"observer: must be 'kalman' or 'hinf', got {observer!r}")
    if observer == "kalman":
        ts = time.perf_counter()
        base, weights = kalman_security_gains(setup, kalman_weights, lqr_weights)
        _progress(progress, f"synthesis: Kalman observer (dlqe, hover augmented model) {weights}"
                            " x LQR (dlqr)")
        K, L = base.K2[0][:, :12].copy(), base.L[0].copy()
        syn = {"theta": {"observer": "kalman", **weights,
                         "lqr": lqr_weights if lqr_weights == "standin" else
                         dict(TRACKING_WEIGHTS, **(lqr_weights or {}))},
               "seconds": time.perf_counter() - ts,
               "objective": synthesis_objective(setup, base, dv), "table": []}
        name = name or "ours_security"
        label = ("ours (not the paper's): Kalman observer on the augmented model (d attack lags),"
                 " LQR tracking, estimated actuator attack cancelled; common gains certified by"
                 " one common P over all rules and delay modes (plant and observer on the same"
                 " rule; membership mismatch checked, see the certificate report)")
    else:
        _progress(progress, "synthesis: H-infinity filter x LQR grid (security, attack states)")
        syn = synthesize(setup, True, grid=grid, vertices=dv, progress=progress)
        if syn["L"] is None or not np.isfinite(syn["objective"]):
            return DesignFailure(name="ours_security_hinf", stage="synthesis",
                                 reason="no grid point gave a mean-square stable loop",
                                 report={"synthesis": _jsonable(syn["table"])})
        K, L = syn["K"], syn["L"]
        name = name or "ours_security_hinf"
        label = ("ours (not the paper's): robust H-infinity filter on the augmented model "
                 "(d attack lags), LQR tracking, estimated actuator attack cancelled; "
                 "common gains certified by one common P over all rules and delay modes")
    opts = {"target_factor": SECURITY_TARGET_FACTOR, "mismatch": CHECKED_GRADE_MISMATCH}
    opts.update(certify_options or {})
    cert = certify_design(setup, _assemble(setup, True, K, L, "tmp", "tmp"),
                          vertices=vertices, max_eval=max_eval, progress=progress, **opts)
    info = {"synthesis": {"theta": _jsonable(syn["theta"]), "objective": syn["objective"],
                          "table": _jsonable(syn["table"]), "design_vertices": dv,
                          "seconds": syn["seconds"]},
            "model_spread": model_spread(setup),
            "certified_signals": "w = [v, n, delta_a, delta_s, r]; z = [Q1^1/2 (Xbar - Xhat), "
                                 "Q2^1/2 (X - X_r)]; mean-square, zero initial state, Bernoulli "
                                 "delays on both channels, Wiener term, every listed rule"}
    return _result(setup, name, label, True, K, L, cert, info, t0)


def conventional_design(setup: Setup | None = None, vertices=None, level_factor: float = 1.5,
                        max_eval: int = 3000, progress=None, observer: str = "kalman",
                        disturbance_std: float = 0.05, lqr_weights=None, certify_options=None):
    """The conventional baseline ([43]): observer without attack states, delays ignored.

    Synthesis on the delay-free 12-state plant, no cancellation (K1 = 0), the same LQR gain as
    ours (:data:`TRACKING_WEIGHTS`, or ``lqr_weights``), and an observer gain from

    * ``observer='kalman'`` (default): the steady-state Kalman gain (``control.dlqe``) with
      process std ``disturbance_std`` on v (the stand-in conventional observer); or
    * ``observer='hinf'``: the H-infinity filter of the centre model with w = [v, n, f_a, f_s]
      (attacks as disturbances) at ``level_factor`` times its optimum. Its gains diverge on the
      nonlinear plant in the paper's scenario after the 15 N thrust attack (measured), so it is
      not the default.

    Certified afterwards, for the loop *with* delays, against w = [v, n, f_a, f_s, r] (the
    attacks' own energy: against delta_a, delta_s no finite bound exists for this loop), by
    :func:`certify_design` with ``certify_options`` (default: ``target_factor`` =
    :data:`CONVENTIONAL_TARGET_FACTOR`).

    Returns
    -------
    DesignResult or DesignFailure
    """
    from qsec.design import standin  # same floor: the stand-in's Riccati gain routines
    t0 = time.perf_counter()
    setup = paper_setup() if setup is None else setup
    if observer not in ("kalman", "hinf"):
        raise ValueError(f"observer: must be 'kalman' or 'hinf', got {observer!r}")
    if observer == "kalman":
        _progress(progress, "synthesis: Kalman observer (conventional, no attack states, no delays)")
        state_w, input_w = tracking_weights(lqr_weights)
        base = standin.standin_conventional_design(setup, state_weights=state_w,
                                                   input_weights=input_w,
                                                   disturbance_std=disturbance_std)
        K, L = base.K2[0].copy(), base.L[0].copy()
        syn = {"observer": "kalman", "disturbance_std": disturbance_std, "delays_in_design": False}
        label = ("conventional baseline after [43] (ours): Kalman observer without attack states, "
                 "LQR tracking, no cancellation, designed without delays")
    else:
        _progress(progress, "synthesis: H-infinity filter (conventional, no attack states, no delays)")
        obs = observer_gain(setup, False, level_factor, 0.0)
        K = tracking_gain(setup, 1.0)
        if obs["L"] is None:
            return DesignFailure(name="conventional_hinf", stage="synthesis",
                                 reason="filter infeasible", report={"observer": _jsonable(obs)})
        L = obs["L"]
        syn = {"observer": "hinf", "rho_filter_opt": obs["rho_opt"],
               "rho_filter_design": obs["rho_design"], "level_factor": level_factor,
               "delays_in_design": False}
        label = ("conventional baseline after [43] (ours): H-infinity filter without attack "
                 "states, LQR tracking, no cancellation, designed without delays")
    opts = {"target_factor": CONVENTIONAL_TARGET_FACTOR}
    opts.update(certify_options or {})
    cert = certify_design(setup, _assemble(setup, False, K, L, "tmp", "tmp"),
                          vertices=vertices, max_eval=max_eval, progress=progress, **opts)
    info = {"synthesis": syn,
            "certified_signals": "w = [v, n, f_a, f_s, r] (attacks as disturbances); z = "
                                 "[Q1^1/2 (X - Xhat), Q2^1/2 (X - X_r)]; mean-square, with delays"}
    name = "conventional" if observer == "kalman" else "conventional_hinf"
    return _result(setup, name, label, False, K, L, cert, info, t0)


def standin_certificate(setup: Setup | None = None, vertices=None, progress=None) -> dict:
    """Certify the stand-in Riccati design of :mod:`qsec.standin` with the same machinery."""
    from qsec.design.standin import standin_security_design
    setup = paper_setup() if setup is None else setup
    d = standin_security_design(setup)
    return certify_design(setup, d, vertices=vertices, progress=progress)


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        f = float(obj)
        return f if np.isfinite(f) else str(f)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    return obj


def save_result(result, setup: Setup, out_dir="data/gains") -> Path:
    """Store a design: npz + manifest (:func:`qsec.gains.save_design`), certificate P alongside.

    A :class:`DesignFailure` with gains is stored with status 'uncertified' and its failure
    (stage, reason, the measured numbers) in the manifest; without gains only a
    ``<name>.failed.json`` record is written.
    """
    import hashlib
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if not result.ok:
        design = result.gains.get("design")
        if design is None:
            path = out_dir / f"{result.name}.failed.json"
            path.write_text(json.dumps(_jsonable({"name": result.name, "status": "failed",
                                                  "stage": result.stage, "reason": result.reason,
                                                  "setup_hash": setup.hash(),
                                                  "report": result.report}), indent=2) + "\n")
            return path
        # a certificate of earlier gains must not stay beside gains it does not certify
        stale = out_dir / f"{design.name}_certificate.npz"
        if stale.exists():
            stale.unlink()
        cert = result.report.get("certificate", {})
        extra = {"solver": _SOLVER_TEXT, "rho": None, "certificate_status": "failed",
                 "failure": {"stage": result.stage, "reason": result.reason},
                 "vertexwise_rho_max": cert.get("vertexwise", {}).get("rho_max"),
                 "lower_bound": cert.get("lower_bound"),
                 "timings": {"total_seconds": cert.get("total_seconds"),
                             "analysis_seconds": cert.get("seconds")}}
        return save_design(design, out_dir / design.name, setup, manifest_extra=_jsonable(extra))
    d = result.design
    cert = d.info["certificate"]
    pfile = out_dir / f"{d.name}_certificate.npz"
    np.savez(pfile, P=result.P, rho=np.array(result.rho))
    extra = {"solver": _SOLVER_TEXT, "certificate_status": "passed",
             "rho": result.rho, "lower_bound": cert.get("lower_bound"),
             "max_eigenvalue": cert.get("max_eigenvalue"), "margin": cert.get("margin"),
             "timings": {"total_seconds": cert.get("total_seconds"),
                         "analysis_seconds": cert.get("seconds")},
             "certificate_file": pfile.name,
             "certificate_sha256": hashlib.sha256(pfile.read_bytes()).hexdigest()}
    return save_design(d, out_dir / d.name, setup, manifest_extra=_jsonable(extra))


_SOLVER_TEXT = ("scipy.linalg.solve_discrete_are (H-infinity filter, bisection), control.dlqr; "
                "mean-square Riccati policy iteration (vertex optima); L-BFGS (scipy) on an "
                "eigenvalue hinge (common P); numpy.linalg.eigvalsh/cholesky re-check")
