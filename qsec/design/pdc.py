"""Rule-dependent (PDC) gains of the controller (34) and the observer (32) from LMIs (ours).

Theorem 3 as printed cannot be satisfied (REPRODUCTION.md), so the gains K_j, L_i of (32),
(34) are synthesized here by the two-step convexification of the PDC literature (Tanaka &
Wang, *Fuzzy Control Systems Design and Analysis*, 2001, ch. 2-3), controller then observer,
each an LMI in cvxpy solved by Clarabel; the loop with delays and attacks is certified by
:func:`qsec.design.certificate.certify_design` (nothing here is a certificate of the loop).

Controller (guaranteed-cost PDC state feedback, delta form)
    u = sum_j h_j K_j (x - X_r) on the local plant models (A_i, B_i) = (I + h F_i, h G_i).
    With X = P^{-1}, Y_j = K_j X and the pair matrices H_ij = F_i X + G_i Y_j, the LQR
    inequality (A_cl^T P A_cl - P + Q + K^T R K <= 0) divided by h reads, by Schur, ::

        [ -(H + H^T)    sqrt(h) H^T   X Q^1/2 / sqrt(h)   Y^T R^1/2 / sqrt(h) ]
        [  sqrt(h) H    X             0                   0                   ]  >= 0
        [  ...          0             I                   0                   ]
        [  ...          0             0                   I                   ]

    at H = (H_ij + H_ji)/2, Y = (Y_i + Y_j)/2 for every pair i <= j of the design rules
    (the relaxation of Tanaka-Wang Theorem 2.2: sum_ij h_i h_j of these pair matrices is the
    blended closed loop). Objective: maximize trace(P_0 X), P_0 the hover Riccati solution,
    posed as maximize trace(X~) in the coordinates x = T x~ with T = P_0^{-1/2} (the symmetric
    square root). At one rule the optimum is the LQR gain (tested against ``control.dlqr``).
    Dividing by h makes the LMI well posed at h = 0.01 (the x(k+1) form is not: design.md).

Observer (H2 / Kalman-type PDC filter, information form)
    e(k+1) = (A_i - L_i C) e + G w - L_i n for the augmented models (25), cov w = Q_N,
    cov n = R_N. With P = Sigma^{-1} and Z_i = P L_i, the covariance inequality
    Sigma >= A_L Sigma A_L^T + B_L B_L^T is, after the congruence diag(P, P, I), ::

        [ P            P A_i - Z_i C   P G Q_N^1/2   -Z_i R_N^1/2 ]
        [ ...          P               0             0            ]  >= 0
        [ ...          0               I             0            ]
        [ ...          0               0             I            ]

    at every design rule (the error dynamics are affine in the observer's grades: no pairs),
    with one common P; objective maximize trace(P). States are scaled by the hover Kalman
    covariance (e = Sigma_0^{1/2} e~, so the scaled P is near I) and the outputs by
    R_N^{-1/2}. At one rule the optimum is the Kalman predictor gain (tested against
    ``control.dlqe``).

Gains are scheduled on roll and pitch (:data:`GAIN_PREMISES`, the four design rules of
:func:`~qsec.design.synthesis.design_vertices`); rule i takes the gains of rule
:func:`gain_rule` (i); the certificate, not this choice, covers all 32 rules. Both LMIs are
delay-free (:data:`SYNTHESIS_DELAYS`); the delays are in the certificate. Every solve goes
through :func:`qsec.ts.solve_lmi` with :data:`CLARABEL_OPTIONS`, is recorded
(:class:`~qsec.ts.LmiInfo`, alias :class:`LmiSolve`) and re-checked by our own eigenvalues; a
status other than 'optimal' or a re-check below ``-RECHECK_TOLERANCE`` raises
:class:`LmiSolveError`, never gains.
"""

from __future__ import annotations

import control
import numpy as np

from qsec.model import fuzzy
from qsec.model.models import DesignModels
from qsec.ts import LmiError, LmiInfo, solve_lmi, sym_block

__all__ = ["LmiSolve", "LmiSolveError", "GAIN_PREMISES", "gain_rule", "gain_premises",
           "design_rules", "pdc_tracking_gains", "pdc_observer_gains", "RECHECK_TOLERANCE",
           "CLARABEL_OPTIONS", "SYNTHESIS_DELAYS"]

GAIN_PREMISES = ("phi", "theta")
"""Premises the PDC gains are scheduled on (ours): roll and pitch move the drift A_i - I by up
to 35 %, phi-dot and theta-dot by 6.6 %, z-dot not at all (relative, Frobenius; test_pdc.py)."""

RECHECK_TOLERANCE = 1e-7
"""Smallest eigenvalue, relative to the matrix norm, that the re-check of a returned LMI
point accepts (the interior-point tolerance is 1e-8)."""

CLARABEL_OPTIONS = {"direct_solve_method": "faer", "static_regularization_constant": 1e-6,
                    "tol_gap_abs": 1e-8, "tol_gap_rel": 1e-8, "tol_feas": 1e-8}
"""Clarabel settings (ours) over :func:`qsec.ts.solve_lmi`'s: 'faer' factorization (faster),
static regularization 1e-6 (1e-8 ends 'optimal_inaccurate'), Clarabel's default tolerances (those
the stored gains were solved with; ``qsec.ts`` tightens them to 1e-9). Measurements: notes."""

SYNTHESIS_DELAYS = ("not in the synthesis LMIs (delay-free controller and observer LMIs); "
                    "in the certificate")
"""The record's ``delays``: both LMIs are delay-free (a delay probability of 0.2 gives the gains
of 0.05); the certificate carries the delays in mean square."""

LmiSolve = LmiInfo
"""The solve record (:class:`qsec.ts.LmiInfo`; its re-check margin is ``margin``)."""


class LmiSolveError(LmiError):
    """A failed solve: a :class:`qsec.ts.LmiError` whose record is also ``.record``.

    Examples
    --------
    >>> err = LmiSolveError('demo LMI: infeasible', None)
    >>> err.record is err.info, isinstance(err, LmiError)
    (True, True)
    """

    record = property(lambda self: self.info, doc="The :class:`~qsec.ts.LmiInfo` record.")


def gain_premises(setup=None) -> tuple:
    """Premises the gains are scheduled on: :data:`GAIN_PREMISES`, and psi with the yaw premise
    of ``setup`` (``FuzzyParams.yaw_points``: psi turns the tilt direction by 90 degrees)."""
    names = fuzzy.premise_names(setup)
    return GAIN_PREMISES + tuple(p for p in names if p == fuzzy.YAW_PREMISE[0])


def gain_rule(rule: int, setup=None) -> int:
    """The design rule whose gains rule ``rule`` of ``setup`` uses: its bits of the gain premises
    (z2 most significant, :func:`qsec.model.fuzzy.rule_table`), the others cleared."""
    names = fuzzy.premise_names(setup)
    return int(rule) & sum(1 << (len(names) - 1 - names.index(p)) for p in gain_premises(setup))


def design_rules(setup=None) -> list:
    """The distinct gain rules: the four corners of roll and pitch, [0, 2, 8, 10] (with the
    yaw premise the eight corners of roll, pitch and yaw)."""
    return sorted({gain_rule(i, setup) for i in range(fuzzy.n_rules(setup))})


def _sym_sqrt(M):
    ev, V = np.linalg.eigh(0.5 * (M + M.T))
    if ev[0] <= 0:
        raise ValueError("scaling: the Riccati solution must be positive definite")
    return (V * np.sqrt(ev)) @ V.T, (V / np.sqrt(ev)) @ V.T


def _solve(problem, name, cones, variables, recheck):
    """:func:`qsec.ts.solve_lmi` with this module's settings: 'optimal' only, re-checked."""
    try:
        return solve_lmi(problem, name, recheck, cone_sides=cones, variables=variables,
                         tol=RECHECK_TOLERANCE, accept_inaccurate=False,
                         options=CLARABEL_OPTIONS)
    except LmiError as exc:
        raise LmiSolveError(str(exc), exc.info) from None


def _checked_rules(rules, setup=None):
    rules = design_rules(setup) if rules is None else [int(r) for r in rules]
    M = fuzzy.n_rules(setup)
    if not rules or min(rules) < 0 or max(rules) >= M or len(set(rules)) != len(rules):
        raise ValueError(f"rules: distinct rule indices in [0, {M}), got {rules}")
    return rules


def _scaled_lqr_weights(models: DesignModels, state_weights, input_weights):
    """(Q, R, P0): the checked LQR weights scaled to O(1), and the hover Riccati solution."""
    Q = np.diag(np.asarray(state_weights, dtype=float))
    R = np.diag(np.asarray(input_weights, dtype=float))
    if Q.shape != (12, 12) or R.shape != (4, 4) or min(np.diag(Q)) < 0 or min(np.diag(R)) <= 0:
        raise ValueError("state_weights, input_weights: 12 values >= 0 and 4 values > 0")
    # a common factor of (Q, R) leaves K unchanged: scale both to O(1)
    c = float(np.sqrt(np.diag(Q).max() * np.diag(R).max()))
    Q, R = Q / c, R / c
    hov = models.hover_conventional
    return Q, R, np.asarray(control.dlqr(hov.A[0], hov.B[0], Q, R)[1])


def _tracking_pair_matrix(H, X, Y, Qh, Rh, h):
    """The pair LMI of the module docstring at (H, Y); numpy or cvxpy blocks."""
    n, m = X.shape[0], Y.shape[0]
    s = np.sqrt(h)
    return sym_block({(0, 0): -(H + H.T), (0, 1): s * H.T, (0, 2): X @ Qh / s,
                      (0, 3): Y.T @ Rh / s, (1, 1): X, (2, 2): np.eye(n), (3, 3): np.eye(m)},
                     [n, n, n, m])


def pdc_tracking_gains(models: DesignModels, state_weights, input_weights, rules=None,
                       common: bool = False):
    """Rule-dependent tracking gains K_j of (34) from the guaranteed-cost PDC LMI (module doc).

    Parameters
    ----------
    models : DesignModels
        Their 12-state plant models ((A_i, B_i) of (23) discretized) are used at ``rules``.
    state_weights, input_weights : sequence of float
        Diagonals of the LQR weights Q (12) and R (4)
        (:func:`qsec.design.weights.tracking_weights`).
    rules : sequence of int, optional
        Design rules (default :func:`design_rules`).
    common : bool
        One gain for all rules (Y_j = Y: the robust state feedback of the polytope, one LMI
        per rule since the blended loop is then affine in h).

    Returns
    -------
    (dict, LmiSolve)
        ``{rule: K}`` with u - U0 = K (x-hat - X_r), K of shape (4, 12), and the solve record.

    Raises
    ------
    LmiError
        If Clarabel does not end 'optimal' or the re-check fails (naming the LMI).
    """
    import cvxpy as cp
    rules = _checked_rules(rules, models.setup)
    Q, R, P0 = _scaled_lqr_weights(models, state_weights, input_weights)
    h = models.setup.h
    m = models.conventional
    T = _sym_sqrt(np.linalg.inv(P0))[0]       # x = T x~: the hover P becomes I
    Ti = np.linalg.inv(T)
    F = {i: Ti @ ((m.A[i] - np.eye(12)) / h) @ T for i in rules}
    G = {i: Ti @ (m.B[i] / h) for i in rules}
    Qh = _sym_sqrt(T.T @ Q @ T)[0]
    Rh = np.sqrt(R)
    X = cp.Variable((12, 12), symmetric=True)
    if common:
        Yc = cp.Variable((4, 12))
        Y = {j: Yc for j in rules}
        pairs = [(i, i) for i in rules]
    else:
        Y = {j: cp.Variable((4, 12)) for j in rules}
        pairs = [(i, j) for a, i in enumerate(rules) for j in rules[a:]]

    def pair(i, j, Xv, Yv):
        H = 0.5 * (F[i] @ Xv + G[i] @ Yv[j] + F[j] @ Xv + G[j] @ Yv[i])
        return _tracking_pair_matrix(H, Xv, 0.5 * (Yv[i] + Yv[j]), Qh, Rh, h)

    cons = [pair(i, j, X, Y) >> 0 for i, j in pairs]
    prob = cp.Problem(cp.Maximize(cp.trace(X)), cons)

    def recheck():
        Xv, Yv = X.value, {j: Y[j].value for j in rules}
        return [pair(i, j, Xv, Yv) for i, j in pairs]

    kind = "common-gain" if common else "PDC"
    rec = _solve(prob, f"{kind} tracking LMI ({len(rules)} rules, {len(pairs)} pairs)",
                 [40] * len(pairs), 78 + 48 * (1 if common else len(rules)), recheck)
    Xi = np.linalg.inv(X.value)
    # K~ = Y X^-1 acts on x~ = T^-1 x: K = K~ T^-1; u - U0 = K (x - X_r)
    return {j: Y[j].value @ Xi @ Ti for j in rules}, rec


def pdc_observer_gains(models: DesignModels, attack_states: bool, process_std, measurement_std,
                       rules=None):
    """Rule-dependent observer gains L_i of (32) from the PDC H2 filter LMI (module doc).

    Parameters
    ----------
    models : DesignModels
    attack_states : bool
        Augmented models (25) with the smoothed attack states (security) or the 12-state plant.
    process_std : sequence of float
        Std per sample of v (12) then, with attack states, delta_a (4) and delta_s (1).
    measurement_std : sequence of 6 float
        Std of the measurement noise assumed on x, y, z, phi, theta, psi.
    rules : sequence of int or 'hover', optional
        Design rules (default :func:`design_rules`), or ``'hover'``: one common gain from the
        hover model (the key ``'hover'`` of the result).

    Returns
    -------
    (dict, LmiSolve)
        ``{rule: L}`` with L of shape (n, 6), and the solve record.

    Raises
    ------
    LmiError
        If Clarabel does not end 'optimal' or the re-check fails (naming the LMI).
    """
    import cvxpy as cp
    hov = models.augmented(attack_states, rules="hover")
    if isinstance(rules, str) and rules == "hover":
        m, rules, keys = hov, [0], {0: "hover"}
    else:
        m = models.augmented(attack_states)
        rules = _checked_rules(rules, models.setup)
        keys = {i: i for i in rules}
    n = m.n_states
    cols = np.r_[0:12, 18:23] if attack_states else np.r_[0:12]
    qstd = np.asarray(process_std, dtype=float)
    rstd = np.asarray(measurement_std, dtype=float)
    if qstd.shape != (cols.size,) or not np.all(qstd > 0):
        raise ValueError(f"process_std: {cols.size} values > 0 (v, then delta_a, delta_s with "
                         f"attack states), got {np.shape(process_std)}")
    if rstd.shape != (6,) or not np.all(rstd > 0):
        raise ValueError(f"measurement_std: 6 values > 0, got {np.shape(measurement_std)}")
    Gq = hov.G[:, cols] * qstd
    C = m.C[0]
    if np.any(m.C != C):
        raise ValueError("models: the output matrix C-bar_i must not vary with i")
    _, Sig0, _ = control.dlqe(hov.A[0], Gq, C, np.eye(cols.size), np.diag(rstd**2))
    S, Si = _sym_sqrt(np.asarray(Sig0))          # e = S e~: the hover covariance becomes I
    Ct = (C @ S) / rstd[:, None]
    Gt = Si @ Gq
    At = {i: Si @ m.A[i] @ S for i in rules}
    nw = Gt.shape[1]
    P = cp.Variable((n, n), symmetric=True)
    Z = {i: cp.Variable((n, 6)) for i in rules}

    def block(i, Pv, Zi):
        return sym_block({(0, 0): Pv, (0, 1): Pv @ At[i] - Zi @ Ct, (0, 2): Pv @ Gt,
                          (0, 3): -Zi, (1, 1): Pv, (2, 2): np.eye(nw), (3, 3): np.eye(6)},
                         [n, n, nw, 6])

    cons = [block(i, P, Z[i]) >> 0 for i in rules]
    prob = cp.Problem(cp.Maximize(cp.trace(P)), cons)

    def recheck():
        return [block(i, P.value, Z[i].value) for i in rules]

    where = "hover model" if keys[rules[0]] == "hover" else f"{len(rules)} rules"
    rec = _solve(prob, f"H2 observer LMI ({'security' if attack_states else 'conventional'}, "
                       f"{where})", [2 * n + nw + 6] * len(rules),
                 n * (n + 1) // 2 + 6 * n * len(rules), recheck)
    Pv = P.value
    # L~ = P^-1 Z acts on scaled outputs: L = S L~ diag(1/r)
    return {keys[i]: S @ np.linalg.solve(Pv, Z[i].value) / rstd[None, :] for i in rules}, rec
