"""Filter gains and levels of the observer-error system (no delays): step 2 of the synthesis.

* :func:`hinf_filter_gain`: the central discrete a priori (one-step predictor) H-infinity
  filter for sum |Q1^{1/2} e|^2 <= rho sum |w|^2, computed exactly through its game Riccati
  equation;
* :func:`filter_level_bracket`, :func:`optimal_filter_level`: bisection on rho for the
  optimal a priori filter level;
* :func:`architecture_lower_bound`: that level at every rule, a lower bound on rho valid for
  every choice of gains of the architecture (with or without the network delays).

The observer-error system is that of observer (32) on the augmented model (25), with
w = [v, n, delta_a, delta_s] (attack states) or w = [v, n, f_a, f_s] (no attack states: the
attacks enter as disturbances). The models come from a
:class:`~qsec.model.models.DesignModels` (built here when not given).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from qsec import certify
from qsec.model.models import DesignModels, design_models
from qsec.model.params import Setup
from qsec.model.quadrotor import sensor_attack_matrix

__all__ = ["hinf_filter_gain", "optimal_filter_level", "filter_level_bracket",
           "architecture_lower_bound"]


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


def hinf_filter_gain(A, B, C, D, Cz, rho):
    """Central a priori (one-step predictor) H-infinity filter gain for level rho, or None.

    Observer (32) is strictly causal: X-hat(k+1) = A X-hat(k) + B u(k) + L (y(k) - C X-hat(k))
    uses y(0..k) to estimate X(k+1), so X-hat(k) is an *a priori* estimate of X(k) from
    y(0..k-1), and its error obeys e(k+1) = (A - L C) e + (B - L D) w. The level rho (squared)
    is achieved when sum |Cz e|^2 <= rho sum |w|^2 for every w in l2 (e(0) = 0).

    The test is the a priori filter condition of Hassibi, Sayed and Kailath ("Indefinite-
    Quadratic Estimation and Control", SIAM 1999) in its dual, state-feedback form: the
    transposed error system is zeta(k+1) = A^T zeta + C^T u + Cz^T w~, cost
    |B^T zeta + D^T u|^2 - rho |w~|^2, u = -L^T zeta. With X the stabilizing solution of its game
    Riccati equation (``scipy.linalg.solve_discrete_are``, indefinite weight
    diag(D D^T, -rho I), cross term [B D^T, 0]) and R~ = diag(D D^T, -rho I) + [C; Cz] X [C; Cz]^T,
    the a priori level (u(k) does not see w~(k): the observer (32)) needs X >= 0 and
    rho I - Cz X Cz^T > 0, the w~-block of R~ itself negative definite (Basar and Bernhard,
    "H-infinity Optimal Control and Related Minimax Design Problems", 2nd ed., ch. 3). The a
    posteriori test (the Schur complement of the output block of R~, an estimate from y(0..k))
    is weaker and accepts levels the returned L does not achieve (details/design.md). The
    central gain is the u-part of the saddle-point feedback,
    [L^T; .] = R~^{-1} ([C; Cz] X A^T + [D B^T; 0]).

    Parameters
    ----------
    A, B, C, D, Cz : ndarray
        (n, n), (n, nw), (ny, n), (ny, nw), (nz, n).
    rho : float
        Squared level, > 0.

    Returns
    -------
    (L, reason)
        L (n, ny), or None when rho is not achieved (reason says which condition failed).
    """
    if not (np.isfinite(rho) and rho > 0):
        raise ValueError(f"rho: the squared level must be positive and finite, got {rho!r}")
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
    if np.linalg.eigvalsh(Rt[:ny, :ny])[0] <= 0:
        return None, "output block not positive definite"
    # the a priori condition: the disturbance block itself, not its Schur complement (that
    # would be the a posteriori filter, which may use y(k) to estimate Cz X(k))
    if np.linalg.eigvalsh(Rt[ny:, ny:])[-1] >= 0:
        return None, "a priori condition fails: rho I - Cz X Cz^T not positive definite"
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

    rho is achievable by a strictly causal linear estimator of Cz x(k) from y(0..k-1) iff the
    game Riccati equation of :func:`hinf_filter_gain` has its stabilizing solution X >= 0 with
    rho I - Cz X Cz^T > 0 (the a priori H-infinity filtering theorem; the central filter has the
    observer form (32)). Bisection in log scale; the lower end is a level the test rejects.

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


def architecture_lower_bound(setup: Setup, rules=None, *,
                             models: DesignModels | None = None) -> dict:
    """A lower bound on rho valid for every choice of gains of the architecture (ours).

    Whatever K1, K2 and L are, the performance output z of the certificate contains
    Q1^{1/2} e with e = X-bar - X-hat. We take w = [v, n, delta_a, delta_s] with r = 0 (the
    certificate's w also has r: restricting w can only lower the worst ratio).

    Without network delays the error of observer (32) obeys
    e(k+1) = (A-bar_i - L C-bar) e + (G-bar - L D-bar) w: it does not depend on the controller
    (the observer knows u). X-hat(k) is a strictly causal estimate of X-bar(k) from y(0..k-1),
    so sum |Q1^{1/2} e|^2 / sum |w|^2 can be no smaller than the optimal a priori H-infinity
    filtering level gamma_i of (A-bar_i, G-bar, C-bar, D-bar, Q1^{1/2}) over *all* strictly
    causal estimators (:func:`hinf_filter_gain`), at every rule i the certificate covers.

    With the Bernoulli delays the bound holds in mean, hence for the mean-square certificate.
    The delays are i.i.d. and independent of the state, and the Wiener term sigma(X) dW has
    zero mean given X, so for deterministic w the mean E xi of the lifted state follows the
    delay-mean system, in which E y_o(k) = sum_tau p_tau E y(k - tau) (measurements at the
    observer) and E u_p(k) = sum_tau p_tau E u(k - tau) (commands at the plant). Split the
    plant's mean state as x_w + x_u: x_w the delay-free plant driven by w alone (output
    y_w = C-bar x_w + D-bar w), x_u its response to E u_p. E X-hat(k) and E u(0..k-1), hence
    x_u(k), are linear functions of E y(0..k-1) (the observer updates X-hat(k+1) from y_o(k)
    and X-hat(k); the controller reads X-hat), and E y = y_w + C-bar x_u with x_u(j) fixed by
    E y(0..j-1): E y(0..k-1) and y_w(0..k-1) determine each other. So
    E e(k) = x_w(k) - (E X-hat(k) - x_u(k)) is the error of one strictly causal linear
    estimator of x_w(k) from y_w(0..k-1), whatever K1, K2, L, the buffers and the delay laws,
    and E sum |z|^2 >= sum |E z|^2 >= sum |Q1^{1/2} E e|^2 gives rho >= gamma_i again.

    Scope: every gain of the architecture, with or without the network delays, at every rule
    whose plant-and-observer linear loop the certificate covers; exact up to the Riccati test
    (the returned bracket).

    Parameters
    ----------
    setup : Setup
    rules : sequence of int, optional
        Default all 32 (16 distinct models are evaluated once each).
    models : DesignModels, optional
        The models of ``setup`` (:func:`qsec.model.models.design_models`); default built here.

    Returns
    -------
    dict
        'per_rule' {rule: [rho_lo, rho_hi]}, 'lower_bound' (max over rules of rho_lo),
        'argmax_rule', 'scope'.
    """
    models = design_models(setup) if models is None else models.check_setup(setup)
    m = models.security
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
            "scope": "every gain, with or without the network delays (the delay-mean loop); "
                     "a priori H-infinity filtering level of the estimation channel"}


def _filter_data(setup: Setup, attack_states: bool, models: DesignModels | None = None):
    """Centre model and disturbance maps of the observer-error system (no delays)."""
    models = design_models(setup) if models is None else models.check_setup(setup)
    m = models.augmented(attack_states)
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
