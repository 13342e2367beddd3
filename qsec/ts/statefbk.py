"""PDC state feedback over the rules of a T-S model from LMIs (like ``control/statefbk.py``).

Parallel distributed compensation (Tanaka & Wang, *Fuzzy Control Systems Design and
Analysis*, 2001, ch. 2): u = -sum_j h_j(z) K_j x, so x+ = sum_ij h_i h_j (A_i - B_i K_j) x.
With X = P^{-1}, Y_j = K_j X each condition is a pair matrix M_ij affine in (X, Y_j), and
sum_ij h_i h_j M_ij >= 0 is made PSD for all weights by one of three ``relaxation`` s:

``'none'``
    M_ij >= 0 for every ordered pair (Wang, Tanaka & Griffin, IEEE TFS 1996).
``'tanaka-wang'``
    M_ii >= 0 and (M_ij + M_ji)/2 >= 0 for i < j (Tanaka & Wang 2001, Theorem 2.2).
``'tuan'``
    M_ii >= 0 and 2/(r-1) M_ii + M_ij + M_ji >= 0 for i != j (Tuan, Apkarian, Narikiyo &
    Yamamoto, IEEE TFS 9(2), 2001, Theorem 2.2).

``common=True`` takes one gain (Y_j = Y): the loop is then affine in h and M_ii >= 0 suffices.
"""

from __future__ import annotations

import control
import numpy as np

from ._lmi import TIGHT_OPTIONS, as_matrix, as_square_psd, solve_lmi, sym_block
from ._validate import _sqrtm_psd
from .model import TSModel

__all__ = ["pdc_dlqr", "pdc_lqr", "pdc_hinf_statefbk", "pdc_stabilizing_gains", "RELAXATIONS"]

RELAXATIONS = ("none", "tanaka-wang", "tuan")
"""Names of the pair relaxations (module docstring)."""

DLQR_REGULARIZATION = 1e-3
"""Weight w of r sum_j ||Y~_j - mean Y~||_F^2 beside trace(P~) in :func:`pdc_dlqr`: it pins
the gain spread the trace leaves free (measurements: ``docs/notes/ts.md``)."""

LQR_OPTIONS = {"tol_gap_abs": 1e-14, "tol_gap_rel": 1e-14, "tol_feas": 1e-14}
"""Clarabel tolerances of :func:`pdc_lqr` (one-rule gain 2e-8 from ``control.lqr``)."""


def _checked_model(model, discrete: bool | None):
    if not isinstance(model, TSModel):
        raise ValueError("model: must be a qsec.ts.TSModel")
    if discrete is True and not model.isdtime():
        raise ValueError("model: is continuous-time; this design is discrete-time "
                         "(use model.sample(dt))")
    return model


def _conditions(r: int, relaxation: str, common: bool):
    """Each condition as a list of (i, j, weight): sum weight * M_ij >= 0."""
    if relaxation not in RELAXATIONS:
        raise ValueError(f"relaxation: one of {RELAXATIONS}, got {relaxation!r}")
    diag = [[(i, i, 1.0)] for i in range(r)]
    if common or r == 1:
        return diag
    if relaxation == "none":
        return diag + [[(i, j, 1.0)] for i in range(r) for j in range(r) if i != j]
    if relaxation == "tanaka-wang":
        return diag + [[(i, j, 0.5), (j, i, 0.5)] for i in range(r) for j in range(i + 1, r)]
    c = 2.0 / (r - 1)
    return diag + [[(i, i, c), (i, j, 1.0), (j, i, 1.0)]
                   for i in range(r) for j in range(r) if i != j]


def _combine(pair, cond):
    out = None
    for i, j, w in cond:
        term = w * pair(i, j)
        out = term if out is None else out + term
    return out


def _gain_vars(cp, r, m, n, common):
    if common:
        Y = cp.Variable((m, n))
        return [Y] * r, [Y]
    Ys = [cp.Variable((m, n)) for _ in range(r)]
    return Ys, Ys


def _scaling(scaling, n, default):
    """T = Ps^{-1/2} (x = T x~) from the scaling matrix Ps (default: ``default()``)."""
    if scaling is None:
        try:
            Ps = np.asarray(default(), dtype=float)
            ev = np.linalg.eigvalsh(0.5 * (Ps + Ps.T))
            if not (np.all(np.isfinite(Ps)) and ev[0] > 1e-10 * ev[-1]):
                Ps = np.eye(n)
        except (ValueError, np.linalg.LinAlgError, control.ControlArgument):
            Ps = np.eye(n)      # the LMI itself then decides feasibility
    else:
        Ps = as_square_psd(scaling, "scaling", n, definite=True)
    ev, V = np.linalg.eigh(Ps)
    return (V / np.sqrt(ev)) @ V.T, (V * np.sqrt(ev)) @ V.T


def pdc_dlqr(model: TSModel, Q, R, *, common: bool = False, relaxation: str = "tanaka-wang",
             objective: str = "trace", scaling=None):
    """Guaranteed-cost PDC state feedback of a discrete T-S model (like ``control.dlqr``).

    Finds a common P with A_cl^T P A_cl - P + Q + K^T R K <= 0 for every blend of the rules
    (pair conditions of ``relaxation``), so that x0^T P x0 bounds sum_k x^T Q x + u^T R u. The
    LMI in X = P^{-1}, Y_j = K_j X is posed in delta form (an exact congruence, h = dt) in
    coordinates x = Ps^{-1/2} x~, u = R^{-1/2} u~, and minimizes trace(P~) (P~ = Ps^{-1/2} P
    Ps^{-1/2}; ``objective='trace'``) or maximizes trace(P~^{-1}) (``'inverse-trace'``), plus
    :data:`DLQR_REGULARIZATION` times the gain spread. At one rule both optima are the dlqr
    solution; over several rules they differ (the gains are not the same); the gains are flat
    at the optimum, so it is solved to ``TIGHT_OPTIONS``.

    Parameters
    ----------
    model : TSModel
        Discrete-time (dt > 0).
    Q : array_like (n, n)
        State weight, positive semidefinite.
    R : array_like (m, m)
        Input weight, positive definite.
    common : bool
        One gain for all rules (K of shape (1, m, n)).
    relaxation : {'tanaka-wang', 'tuan', 'none'}
        Pair conditions (module docstring).
    objective : {'trace', 'inverse-trace'}
        Minimize trace(P~) (the cost bound averaged over x~0 on the unit sphere) or maximize
        trace(P~^{-1}) = trace(X~) (the largest ellipsoid of cost bound 1, by trace).
    scaling : array_like (n, n), optional
        Positive definite Ps (default: ``control.dlqr``'s P of the mean rule).

    Returns
    -------
    K : ndarray, shape (r, m, n) or (1, m, n)
    P : ndarray (n, n)
        Common cost matrix.
    info : LmiInfo

    Raises
    ------
    ValueError
        Continuous-time ``model``, Q not PSD, R not PD, wrong shapes.
    LmiError
        If the guaranteed-cost LMI is infeasible or inaccurate.

    Examples
    --------
    >>> import control, numpy as np
    >>> from qsec.ts import TSModel
    >>> m = TSModel([control.ss([[1.1]], [[1.0]], [[1.0]], [[0.0]], 1.0)])
    >>> K, P, info = pdc_dlqr(m, [[1.0]], [[1.0]])
    >>> Kd, Pd, _ = control.dlqr([[1.1]], [[1.0]], [[1.0]], [[1.0]])
    >>> bool(np.allclose(K[0], Kd, rtol=1e-6)), bool(np.allclose(P, Pd, rtol=1e-6))
    (True, True)
    """
    _checked_model(model, discrete=True)
    return _guaranteed_cost(model, Q, R, common, relaxation, objective, scaling, True)


def pdc_lqr(model: TSModel, Q, R, *, common: bool = False, relaxation: str = "tanaka-wang",
            scaling=None):
    """Guaranteed-cost PDC state feedback of a continuous T-S model (like ``control.lqr``).

    Finds a common P with A_cl^T P + P A_cl + Q + K^T R K <= 0 for every blend (the pair
    conditions on [[-(H_ij + H_ij^T), X Q^1/2, Y_j^T R^1/2], [., I, 0], [., ., I]] >= 0,
    H_ij = A_i X - B_i Y_j), so that x0^T P x0 bounds int x^T Q x + u^T R u dt; coordinates and
    objective as :func:`pdc_dlqr`. At one rule the optimum is the ``control.lqr`` answer.

    Parameters
    ----------
    model : TSModel
        Continuous-time (dt = 0).
    Q, R, common, relaxation, scaling
        As :func:`pdc_dlqr` (default ``scaling``: ``control.lqr``'s P of the mean rule).

    Returns
    -------
    K : ndarray, shape (r, m, n) or (1, m, n)
    P : ndarray (n, n)
    info : LmiInfo

    Raises
    ------
    ValueError
        Discrete-time ``model``, Q not PSD, R not PD, wrong shapes.
    LmiError
        If the guaranteed-cost LMI is infeasible or inaccurate.

    Examples
    --------
    >>> import control, numpy as np
    >>> from qsec.ts import TSModel
    >>> m = TSModel([control.ss([[0.5]], [[1.0]], [[1.0]], [[0.0]])])
    >>> K, P, info = pdc_lqr(m, [[1.0]], [[1.0]])
    >>> Kc, Pc, _ = control.lqr([[0.5]], [[1.0]], [[1.0]], [[1.0]])
    >>> bool(np.allclose(K[0], Kc, rtol=1e-6)), bool(np.allclose(P, Pc, rtol=1e-6))
    (True, True)
    """
    _checked_model(model, discrete=None)
    if model.isdtime():
        raise ValueError("model: is discrete-time; this design is continuous-time (pdc_dlqr)")
    return _guaranteed_cost(model, Q, R, common, relaxation, "trace", scaling, False)


def _guaranteed_cost(model, Q, R, common, relaxation, objective, scaling, disc):
    """The LMI of :func:`pdc_dlqr` (``disc``, delta form) or of :func:`pdc_lqr`."""
    import cvxpy as cp
    n, m, r = model.n_states, model.n_inputs, model.n_rules
    Q = as_square_psd(Q, "Q", n)
    R = as_square_psd(R, "R", m, definite=True)
    if objective not in ("trace", "inverse-trace"):
        raise ValueError(f"objective: 'trace' or 'inverse-trace', got {objective!r}")
    inverse = objective == "inverse-trace"
    conds = _conditions(r, relaxation, common)
    A, B, h = model.A, model.B, (model.dt if disc else 1.0)
    riccati = control.dlqr if disc else control.lqr
    T, Ti = _scaling(scaling, n, lambda: riccati(A.mean(0), B.mean(0), Q, R)[1])
    Rs = _sqrtm_psd(R)
    Rsi = np.linalg.inv(Rs)
    F = [(Ti @ A[i] @ T - disc * np.eye(n)) / h for i in range(r)]
    G = [Ti @ B[i] @ Rsi / h for i in range(r)]
    Qh = _sqrtm_psd(T @ Q @ T)
    s = np.sqrt(h)
    X = cp.Variable((n, n), symmetric=True)
    Y, Yfree = _gain_vars(cp, r, m, n, common)

    def pair_at(Xv, Yv):
        def pair(i, j):
            H = F[i] @ Xv - G[i] @ Yv[j]
            if not disc:
                return sym_block({(0, 0): -(H + H.T), (0, 1): Xv @ Qh, (0, 2): Yv[j].T,
                                  (1, 1): np.eye(n), (2, 2): np.eye(m)}, [n, n, m])
            return sym_block({(0, 0): -(H + H.T), (0, 1): s * H.T, (0, 2): Xv @ Qh / s,
                              (0, 3): Yv[j].T / s, (1, 1): Xv, (2, 2): np.eye(n),
                              (3, 3): np.eye(m)}, [n, n, n, m])
        return pair

    def bound(Wv, Xv):            # W >= X^{-1} = P~
        return sym_block({(0, 0): Wv, (0, 1): np.eye(n), (1, 1): Xv}, [n, n])

    pair = pair_at(X, Y)
    cons = [_combine(pair, c) >> 0 for c in conds]
    Ybar = sum(Yfree) / len(Yfree)
    reg = DLQR_REGULARIZATION * len(Yfree) * sum(cp.sum_squares(y - Ybar) for y in Yfree)
    if inverse:         # maximize trace(X~) = trace(P~^-1): no bound W needed
        prob = cp.Problem(cp.Minimize(-cp.trace(X) + reg), cons)
    else:
        W = cp.Variable((n, n), symmetric=True)
        cons.append(bound(W, X) >> 0)
        prob = cp.Problem(cp.Minimize(cp.trace(W) + reg), cons)

    def recheck():
        pv = pair_at(X.value, [y.value for y in Y])
        return [_combine(pv, c) for c in conds] + ([] if inverse else [bound(W.value, X.value)])

    kind = "common-gain" if common else f"PDC ({relaxation})"
    kind += "" if disc else " continuous-time"
    info = solve_lmi(prob, f"{kind} guaranteed-cost LMI ({r} rules, {len(conds)} conditions)",
                     recheck, cone_sides=[(2 + disc) * n + m] * len(conds)
                     + ([] if inverse else [2 * n]),
                     variables=n * (n + 1) // (2 if inverse else 1) + m * n * len(Yfree),
                     options=TIGHT_OPTIONS if disc else LQR_OPTIONS)
    Xv = X.value
    K = np.stack([Rsi @ np.linalg.solve(Xv.T, y.value.T).T @ Ti for y in Yfree])
    Pt = np.linalg.inv(0.5 * (Xv + Xv.T))
    P = Ti @ Pt @ Ti
    return K, 0.5 * (P + P.T), info


def pdc_hinf_statefbk(model: TSModel, Bw, Cz, Dzu=None, Dzw=None, *, common: bool = False,
                      relaxation: str = "tanaka-wang"):
    """PDC state feedback minimizing the H-infinity level from w to z over the rules.

    Plant x+ = A_i x + B_i u + Bw w, z = Cz x + Dzu u + Dzw w, u = -sum_j h_j K_j x. The
    discrete bounded-real lemma of the transposed loop gives the pair matrix ::

        [ X   0     (A_i X - B_i Y_j)^T   (Cz X - Dzu Y_j)^T ]
        [ .   g I   Bw^T                  Dzw^T              ]  >= 0
        [ .   .     X                     0                  ]
        [ .   .     .                     g I                ]

    posed in delta form (block row 0 minus row 2, divided by sqrt(dt): exact, and well posed when
    A_i is near I); minimize g. At one rule g is the optimal state-feedback H-infinity level.

    Parameters
    ----------
    model : TSModel
        Discrete-time.
    Bw : array_like (n, nw)
    Cz : array_like (nz, n)
    Dzu : array_like (nz, m), optional
        Default zero.
    Dzw : array_like (nz, nw), optional
        Default zero.
    common : bool
    relaxation : {'tanaka-wang', 'tuan', 'none'}

    Returns
    -------
    K : ndarray (r, m, n) or (1, m, n)
    gamma : float
    info : LmiInfo

    Raises
    ------
    ValueError
        Continuous-time ``model`` or wrong shapes.
    LmiError
        If the bounded-real LMI is infeasible or inaccurate.

    Examples
    --------
    >>> import control
    >>> from qsec.ts import TSModel
    >>> m = TSModel([control.ss([[0.5]], [[1.0]], [[1.0]], [[0.0]], 1.0)])
    >>> K, gamma, info = pdc_hinf_statefbk(m, Bw=[[1.0]], Cz=[[1.0], [0.0]], Dzu=[[0.0], [1.0]])
    >>> round(gamma, 4)
    1.118
    """
    import cvxpy as cp
    _checked_model(model, discrete=True)
    n, m, r = model.n_states, model.n_inputs, model.n_rules
    Bw = as_matrix(Bw, "Bw", (n, None))
    nw = Bw.shape[1]
    Cz = as_matrix(Cz, "Cz", (None, n))
    nz = Cz.shape[0]
    Dzu = np.zeros((nz, m)) if Dzu is None else as_matrix(Dzu, "Dzu", (nz, m))
    Dzw = np.zeros((nz, nw)) if Dzw is None else as_matrix(Dzw, "Dzw", (nz, nw))
    conds = _conditions(r, relaxation, common)
    A, B = model.A, model.B
    X = cp.Variable((n, n), symmetric=True)
    g = cp.Variable()
    Y, Yfree = _gain_vars(cp, r, m, n, common)

    h = model.dt
    s = np.sqrt(h)
    F = [(A[i] - np.eye(n)) / h for i in range(r)]
    G = [B[i] / h for i in range(r)]

    def pair_at(Xv, Yv, gv):      # delta form: block row 0 minus row 2, then / sqrt(h)
        def pair(i, j):
            D = F[i] @ Xv - G[i] @ Yv[j]
            return sym_block({(0, 0): -(D + D.T), (0, 1): -Bw / s, (0, 2): s * D.T,
                              (0, 3): (Cz @ Xv - Dzu @ Yv[j]).T / s, (1, 1): gv * np.eye(nw),
                              (1, 2): Bw.T, (1, 3): Dzw.T, (2, 2): Xv, (3, 3): gv * np.eye(nz)},
                             [n, nw, n, nz])
        return pair

    pair = pair_at(X, Y, g)
    prob = cp.Problem(cp.Minimize(g), [_combine(pair, c) >> 0 for c in conds])

    def recheck():
        pv = pair_at(X.value, [y.value for y in Y], float(g.value))
        return [_combine(pv, c) for c in conds]

    kind = "common-gain" if common else f"PDC ({relaxation})"
    info = solve_lmi(prob, f"{kind} H-infinity state-feedback LMI ({r} rules, "
                           f"{len(conds)} conditions)", recheck,
                     cone_sides=[2 * n + nw + nz] * len(conds),
                     variables=n * (n + 1) // 2 + 1 + m * n * len(Yfree))
    K = np.stack([np.linalg.solve(X.value.T, y.value.T).T for y in Yfree])
    return K, float(g.value), info


def pdc_stabilizing_gains(model: TSModel, *, relaxation: str = "tanaka-wang",
                          decay: float = 0.0, common: bool = False):
    """PDC gains with a common quadratic Lyapunov function, continuous or discrete.

    Continuous (Tanaka & Wang 2001, Theorem 2.2): M_ij = -(H_ij + H_ij^T) - 2 decay X,
    H_ij = A_i X - B_i Y_j, so every blend has Re(lambda) <= -decay. Discrete (Schur form, in
    delta form): M_ij = [[rho X, H_ij^T], [H_ij, rho X]], rho = 1 - decay, so V(x+) <= rho^2 V(x).
    Posed strictly (margin 1e-6 max(1, max_i ||A_i||), (A_i - I)/dt in discrete time) with X >= I;
    returns the point of least ||X||_F^2 + sum_j ||Y_j||_F^2 (unique gains).

    Parameters
    ----------
    model : TSModel
    relaxation : {'tanaka-wang', 'tuan', 'none'}
    decay : float
        Continuous: >= 0 (decay rate). Discrete: in [0, 1).
    common : bool

    Returns
    -------
    K : ndarray (r, m, n) or (1, m, n)
        u = -sum_j h_j K_j x.
    P : ndarray (n, n)
        The Lyapunov matrix X^{-1}.
    info : LmiInfo

    Raises
    ------
    ValueError
        Bad ``decay`` or ``relaxation``.
    LmiError
        If the stabilization LMI is infeasible.

    Examples
    --------
    >>> import control, numpy as np
    >>> from qsec.ts import TSModel
    >>> m = TSModel([control.ss([[1.0]], [[1.0]], [[1.0]], [[0.0]])])
    >>> K, P, info = pdc_stabilizing_gains(m, decay=0.5)
    >>> bool(1.0 - K[0, 0, 0] <= -0.5 + 1e-6)
    True
    """
    import cvxpy as cp
    _checked_model(model, discrete=None)
    n, m, r = model.n_states, model.n_inputs, model.n_rules
    disc = model.isdtime()
    decay = float(decay)
    if not (0 <= decay < 1 if disc else decay >= 0):
        raise ValueError(f"decay: must be in {'[0, 1)' if disc else '[0, inf)'}, got {decay}")
    conds = _conditions(r, relaxation, common)
    A, B = model.A, model.B
    h = model.dt if disc else 1.0
    s = np.sqrt(h)
    Ad = [(a - np.eye(n)) / h if disc else a for a in A]    # the delta form's drift
    eps = 1e-6 * max(1.0, max(np.linalg.norm(a, 2) for a in Ad))
    X = cp.Variable((n, n), symmetric=True)
    Y, Yfree = _gain_vars(cp, r, m, n, common)
    side = 2 * n if disc else n

    def pair_at(Xv, Yv):
        def pair(i, j):
            if disc:              # delta form of [[rho X, H^T], [H, rho X]], H = X + h D
                D = Ad[i] @ Xv - B[i] @ Yv[j] / h
                return sym_block({(0, 0): -(D + D.T) - 2 * decay * Xv / h,
                                  (0, 1): s * D.T + decay * Xv / s,
                                  (1, 1): (1 - decay) * Xv}, [n, n])
            H = A[i] @ Xv - B[i] @ Yv[j]
            return sym_block({(0, 0): -(H + H.T) - 2 * decay * Xv}, [n])
        return pair

    def shifted(Xv, Yv):          # each relative to the size of its terms (LmiInfo.margin)
        pv = pair_at(Xv, Yv)
        return [(_combine(pv, c) - eps * np.eye(side),
                 sum(abs(w) * np.linalg.norm(pv(i, j), 2) for i, j, w in c)
                 + sum(abs(w) * 2 * np.linalg.norm(Ad[i] @ Xv, 2) for i, j, w in c))
                for c in conds] + [at_least_one(Xv)]

    def at_least_one(Xv):         # X >= I as [[X, I], [I, I]] >= 0: a norm >= 1 to compare with
        return sym_block({(0, 0): Xv, (0, 1): np.eye(n), (1, 1): np.eye(n)}, [n, n])

    pair = pair_at(X, Y)
    cons = [_combine(pair, c) - eps * np.eye(side) >> 0 for c in conds] + [at_least_one(X) >> 0]
    prob = cp.Problem(cp.Minimize(cp.sum_squares(X) + sum(cp.sum_squares(y) for y in Yfree)),
                      cons)
    kind = "common-gain" if common else f"PDC ({relaxation})"
    info = solve_lmi(prob, f"{kind} {'discrete' if disc else 'continuous'} stabilization LMI "
                           f"({r} rules, {len(conds)} conditions, decay {decay:g})",
                     lambda: shifted(X.value, [y.value for y in Y]),
                     cone_sides=[side] * len(conds) + [2 * n],
                     variables=n * (n + 1) // 2 + m * n * len(Yfree), options=TIGHT_OPTIONS)
    Xv = X.value
    K = np.stack([np.linalg.solve(Xv.T, y.value.T).T for y in Yfree])
    P = np.linalg.inv(0.5 * (Xv + Xv.T))
    return K, 0.5 * (P + P.T), info
