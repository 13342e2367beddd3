"""Observers of a discrete T-S fuzzy model from LMIs, like :mod:`control.stochsys`.

:func:`pdc_dlqe` (covariance bound, H2, like :func:`control.dlqe`), :func:`pdc_hinf_filter`
(minimum H-infinity level from a disturbance to an error output) and :func:`pdc_mixed_filter`
(minimum covariance bound at an H-infinity level) design python-control's one-step predictor
``xhat(k+1) = sum_i h_i [A_i xhat + B_i u + L_i (y - C xhat - D u)]``. Its error obeys, at
every rule, ``e(k+1) = (A_i - L_i C) e + G w - L_i v`` (cov w = QN, cov v = RN), or
``e(k+1) = (A_i - L_i C) e + (Bw - L_i Dw) w`` with error output ``z = Cz e``: affine in the
grades, so one LMI per rule with a common P covers every blend (with rule-dependent C_i only
a common gain keeps it affine). In P and Z_i = P L_i, H2 in information form (P = Sigma^-1) ::

    [ P   P A_i - Z_i C   P G QN^1/2   -Z_i RN^1/2 ]
    [ .   P               0            0           ]  >= 0,    [ W  I ]
    [ .   .               I            0           ]           [ I  P ]  >= 0,
    [ .   .               .            I           ]

minimize trace(W) >= trace(Sigma); H-infinity, the discrete bounded real lemma (de Souza & Xie
1992) ::

    [ P   P A_i - Z_i C   P Bw - Z_i Dw   0         ]
    [ .   P               0               Cz^T      ]  >= 0,    minimize gamma^2,
    [ .   .               I               0         ]
    [ .   .               .               gamma^2 I ]

i.e. ``V(k+1) - V(k) <= |w|^2 - |z|^2 / gamma^2`` for V = e^T P e; P^-1 then also bounds the
covariance of unit white w, which the mixed design uses, sharing P and Z_i at a fixed gamma.
The LMIs are posed in coordinates e = S e~ (S S^T the Kalman covariance of the rule-average
model for all the design's noise), y~ = R^-1/2 y and Cz / ||Cz S||, so the variables are O(1);
the point is re-checked after the congruence diag(P^-1/2, P^-1/2, I, gamma^-1 I) and, if it
fails, re-solved once in the coordinates of its own answer (``info.problem`` says
"re-scaled by a first solve").
"""

from __future__ import annotations

import control
import numpy as np
import scipy.linalg as sla

from ._lmi import LmiError, as_matrix, as_square_psd, solve_lmi, sym_block
from ._validate import _sqrtm_psd
from .model import TSModel

__all__ = ["pdc_dlqe", "pdc_hinf_filter", "pdc_mixed_filter"]


def _discrete_model(model, common):
    """The model's A (r, n, n) and C (r, p, n), refused if not discrete or not affine."""
    if not isinstance(model, TSModel):
        raise ValueError(f"model: a qsec.ts.TSModel, got {type(model).__name__}")
    if not model.isdtime():
        raise ValueError("model: the observers are discrete-time; this model is "
                         "continuous-time (use model.sample(dt))")
    A, C = np.asarray(model.A, dtype=float), np.asarray(model.C, dtype=float)
    if not common and np.any(C != C[:1]):
        raise ValueError("model: rule-dependent gains need one output matrix C for all rules "
                         "(the C_i differ); use common=True")
    return A, C


def _coordinates(A, C, Gq, R, scaling):
    """S with e = S e~: a square root of the Kalman covariance of the rule-average model."""
    n = A.shape[1]
    if scaling is not None and not (isinstance(scaling, str) and scaling == "kalman"):
        if isinstance(scaling, str) and scaling == "identity":
            return np.eye(n)
        S = as_matrix(scaling, "scaling", (n, n))
        if np.linalg.cond(S) > 1e12:
            raise ValueError("scaling: an invertible (n, n) matrix, 'kalman' or 'identity'")
        return S
    W = Gq @ Gq.T
    W = 0.5 * (W + W.T)
    # a process noise that does not excite every mode leaves Sigma singular: regularize it
    for eps in (0.0, 1e-6 * max(np.trace(W) / n, 1e-12)):
        try:
            _, Sig, _ = control.dlqe(A.mean(axis=0), np.eye(n), C.mean(axis=0),
                                     W + eps * np.eye(n), R)
        except (ValueError, TypeError, ArithmeticError, np.linalg.LinAlgError):
            continue               # no Kalman filter of the average model: try, then identity
        ev = np.linalg.eigvalsh(np.asarray(Sig))
        if np.all(np.isfinite(ev)) and ev[0] > 1e-12 * ev[-1]:
            return _sqrtm_psd(np.asarray(Sig))
    return np.eye(n)


def _design(A, C, common, name, *, h2=None, hinf=None, gamma=None, scaling=None):
    """Pose, solve and re-check the LMIs: (L, P, gamma or None, info).

    ``h2 = (Gq, RN)`` with Gq = G QN^1/2; ``hinf = (Bw, Dw, Cz)``; both: the mixed design at
    ``gamma``. P is the covariance bound (H2, mixed) or the storage matrix (H-infinity).
    """
    import cvxpy as cp
    r, n, p = A.shape[0], A.shape[1], C.shape[1]
    # scale by the Kalman filter of all the noise the design sees (H2 noise and/or unit w)
    Gq = np.hstack(([h2[0]] if h2 else []) + ([hinf[0]] if hinf else []))
    R = (h2[1] if h2 else 0) + (hinf[1] @ hinf[1].T if hinf else 0)
    if np.linalg.eigvalsh(R)[0] <= 1e-12 * max(np.abs(R).max(), 1e-300):
        R = R + 1e-6 * max(np.abs(R).max(), 1.0) * np.eye(p)     # used to scale only
    ev, V = np.linalg.eigh(R)
    T = (V / np.sqrt(ev)) @ V.T                                    # y~ = T y
    S = _coordinates(A, C, Gq, R, scaling)

    def attempt(S, label):
        Si = np.linalg.inv(S)
        At, Ct = Si @ A @ S, T @ C @ S                                 # stacked over rules
        P = cp.Variable((n, n), symmetric=True)
        Z = [cp.Variable((n, p))] * r if common else [cp.Variable((n, p)) for _ in range(r)]
        nvar = n * (n + 1) // 2 + n * p * (1 if common else r)
        cons, sides, blocks = [], [], []
        if h2 is not None:
            Gt, Rt = Si @ h2[0], T @ _sqrtm_psd(h2[1])                     # Rt = I without w
            nq = Gt.shape[1]
            blocks.append(lambda i, Pv, Zi, _: sym_block(
                {(0, 0): Pv, (0, 1): Pv @ At[i] - Zi @ Ct[i], (0, 2): Pv @ Gt, (0, 3): -Zi @ Rt,
                 (1, 1): Pv, (2, 2): np.eye(nq), (3, 3): np.eye(p)}, [n, n, nq, p]))
            sides += [2 * n + nq + p] * r
            W = cp.Variable((n, n), symmetric=True)
            cons.append(sym_block({(0, 0): W, (0, 1): np.eye(n), (1, 1): P}, [n, n]) >> 0)
            sides.append(2 * n)
            nvar += n * (n + 1) // 2
            S2 = S @ S.T                # trace(Sigma) = trace(S Sigma~ S^T), normalized
            objective = cp.Minimize(cp.trace(S2 @ W) / np.trace(S2))
        if hinf is not None:
            Bw, Dw, Cz = hinf
            cz = np.linalg.norm(Cz @ S, 2)
            Bt, Dt, Czt = Si @ Bw, T @ Dw, Cz @ S / cz                 # gamma~ = gamma / cz
            nw, nz = Bt.shape[1], Czt.shape[0]
            t = cp.Variable() if gamma is None else (gamma / cz) ** 2  # t = gamma~^2
            blocks.append(lambda i, Pv, Zi, tv: sym_block(
                {(0, 0): Pv, (0, 1): Pv @ At[i] - Zi @ Ct[i], (0, 2): Pv @ Bt - Zi @ Dt,
                 (1, 1): Pv, (1, 3): Czt.T, (2, 2): np.eye(nw), (3, 3): tv * np.eye(nz)},
                [n, n, nw, nz]))
            sides += [2 * n + nw + nz] * r
            if gamma is None:
                objective, nvar = cp.Minimize(t), nvar + 1
        else:
            t = None
        cons += [F(i, P, Z[i], t) >> 0 for F in blocks for i in range(r)]
        out = {}

        def recheck():
            Pv = P.value
            if hinf is None and (not common or r == 1):
                # the gain that minimizes each rule's covariance at the common Sigma (pdc_dlqe)
                Sig = np.linalg.inv(Pv)
                Lt = [At[i] @ Sig @ Ct[i].T @ np.linalg.inv(Ct[i] @ Sig @ Ct[i].T + Rt @ Rt.T)
                      for i in range(r)]
            else:
                Lt = [np.linalg.solve(Pv, Zi.value) for Zi in Z]
            out["Lt"] = Lt
            out["t"] = None if t is None else float(t.value) if gamma is None else t
            # congruence by diag(P^-1/2, P^-1/2, I, I) (same inertia): the relative margin of the
            # raw blocks is blind when P spans many decades
            ev, V = np.linalg.eigh(Pv)
            if not ev[0] > 0:
                raise ValueError("P is not positive definite")
            Ph = (V / np.sqrt(ev)) @ V.T
            mats = []
            for F in blocks:
                for i in range(r):
                    M = F(i, Pv, Pv @ Lt[i], out["t"])
                    d = np.ones(M.shape[0])
                    if F is blocks[-1] and hinf is not None:
                        d[-nz:] = 1 / np.sqrt(out["t"])             # and the gamma^2 I block
                    D = sla.block_diag(Ph, Ph, np.diag(d[2 * n:]))
                    mats.append(D @ M @ D)
            return mats

        problem = cp.Problem(objective, cons)
        where = f"{r} rule{'s' if r > 1 else ''}, {'common gain' if common else 'PDC'}"
        try:
            info = solve_lmi(problem, f"{name} ({where}){label}", recheck,
                             cone_sides=tuple(sides), variables=nvar)
        except LmiError as exc:
            exc.scaled_P = P.value          # for the re-scaled second attempt
            raise
        L = np.stack([S @ Li @ T for Li in out["Lt"][:1 if common else r]])
        Pv = P.value
        if h2 is not None:
            return L, S @ np.linalg.inv(Pv) @ S.T, None, info
        return L, Si.T @ Pv @ Si, float(np.sqrt(out["t"]) * cz), info

    try:
        return attempt(S, "")
    except LmiError as exc:
        # the P-normalized re-check amplifies Clarabel's error by 1 / lambda_min(P~): re-solve
        # once in the coordinates in which the first answer is P~ = I
        Pt = getattr(exc, "scaled_P", None)
        if Pt is None or not np.all(np.isfinite(Pt)) or np.linalg.eigvalsh(Pt)[0] <= 0:
            raise
        ev, V = np.linalg.eigh(0.5 * (Pt + Pt.T))
        return attempt(S @ (V / np.sqrt(ev)) @ V.T, " re-scaled by a first solve")


def _noise(n, p, G, QN, RN):
    G = as_matrix(G, "G", (n, None))
    QN = as_square_psd(QN, "QN", G.shape[1])
    RN = as_square_psd(RN, "RN", p, definite=True)
    return G @ _sqrtm_psd(QN), RN


def _disturbance(n, p, Bw, Dw, Cz):
    Bw = as_matrix(Bw, "Bw", (n, None))
    Dw = as_matrix(Dw, "Dw", (p, Bw.shape[1]))
    Cz = as_matrix(Cz, "Cz", (None, n))
    if not np.any(Cz):
        raise ValueError("Cz: the error output z = Cz e must not be identically zero")
    return Bw, Dw, Cz


def pdc_dlqe(model, G, QN, RN, *, common=False, scaling=None):
    """Covariance-bound (H2, Kalman-type) observer over the rules of a discrete T-S model.

    Like :func:`control.dlqe`: for ``x(k+1) = sum_i h_i (A_i x + B_i u) + G w``,
    ``y = C x + D u + v`` the predictor gains L_i and one covariance bound
    ``P >= (A_i - L_i C) P (A_i - L_i C)^T + G QN G^T + L_i RN L_i^T`` at every rule, minimizing
    trace(P) (strictly convex in P^-1, so P is unique). L_i = A_i P C^T (C P C^T + RN)^-1, the
    gain minimizing rule i's covariance at P; at one rule L and P equal ``control.dlqe``'s
    (the predictor gain and the a priori covariance).

    Parameters
    ----------
    model : TSModel
        Discrete-time; with ``common=False`` one output matrix C for all rules.
    G : array_like, (n, nw)
        Process noise input matrix.
    QN : array_like, (nw, nw)
        Process noise covariance, positive semidefinite.
    RN : array_like, (p, p)
        Measurement noise covariance, positive definite.
    common : bool, optional
        One gain for all rules (returned with shape (1, n, p)).
    scaling : {None, 'kalman', 'identity'} or array_like (n, n), optional
        State coordinates e = S e~ of the LMI (module doc); default ``'kalman'``.

    Returns
    -------
    L : ndarray, (r, n, p) or (1, n, p)
        Observer gains.
    P : ndarray, (n, n)
        Common covariance bound of every blend.
    info : LmiInfo

    Raises
    ------
    ValueError
        Bad arguments, naming the argument.
    LmiError
        If the LMI is infeasible or its solution does not pass the re-check.

    Examples
    --------
    >>> import control, numpy as np
    >>> from qsec.ts.model import TSModel
    >>> from qsec.ts.stochsys import pdc_dlqe
    >>> A1, A2 = [[1, 0.1], [0, 1]], [[1, 0.1], [-0.3, 0.95]]
    >>> model = TSModel([control.ss(A, [[0], [0.1]], [[1, 0]], 0, 0.1) for A in (A1, A2)])
    >>> L, P, info = pdc_dlqe(model, np.eye(2), 0.01 * np.eye(2), [[0.1]])
    >>> L.shape, info.ok
    ((2, 2, 1), True)
    >>> L1, P1, _ = control.dlqe(A1, np.eye(2), [[1, 0]], 0.01 * np.eye(2), [[0.1]])
    >>> bool(np.trace(P) >= np.trace(P1))      # the common bound covers rule 1's Kalman one
    True
    """
    A, C = _discrete_model(model, common)
    Gq, RN = _noise(A.shape[1], C.shape[1], G, QN, RN)
    L, Sigma, _, info = _design(A, C, common, "H2 observer LMI", h2=(Gq, RN),
                                scaling=scaling)
    return L, Sigma, info


def pdc_hinf_filter(model, Bw, Dw, Cz, *, common=False, scaling=None):
    """H-infinity filter over the rules of a discrete T-S model: minimum level gamma.

    For ``x(k+1) = sum_i h_i (A_i x + B_i u) + Bw w``, ``y = C x + D u + Dw w`` and the predictor
    of :func:`pdc_dlqe`: gains L_i and the least gamma with ``sum |z|^2 <= gamma^2 sum |w|^2``
    (z = Cz e, e(0) = 0) for every grade sequence, one common P. Only gamma is pinned.

    Parameters
    ----------
    model : TSModel
        Discrete-time; with ``common=False`` one output matrix C for all rules.
    Bw : array_like, (n, nw)
        Disturbance input to the plant.
    Dw : array_like, (p, nw)
        Disturbance input to the measurement.
    Cz : array_like, (nz, n)
        Error output z = Cz e.
    common : bool, optional
        One gain for all rules (returned with shape (1, n, p)).
    scaling : {None, 'kalman', 'identity'} or array_like (n, n), optional
        As :func:`pdc_dlqe`.

    Returns
    -------
    L : ndarray, (r, n, p) or (1, n, p)
        Observer gains.
    gamma : float
        H-infinity level from w to z (not squared).
    P : ndarray, (n, n)
        Storage matrix: ``V(k+1) - V(k) <= |w|^2 - |z|^2 / gamma^2`` for V = e^T P e.
    info : LmiInfo

    Raises
    ------
    ValueError
        Bad arguments, naming the argument.
    LmiError
        If the LMI is infeasible or its solution does not pass the re-check.

    Examples
    --------
    >>> import control, numpy as np
    >>> from qsec.ts.model import TSModel
    >>> from qsec.ts.stochsys import pdc_hinf_filter
    >>> A1, A2 = [[1, 0.1], [0, 1]], [[1, 0.1], [-0.3, 0.95]]
    >>> model = TSModel([control.ss(A, [[0], [0.1]], [[1, 0]], 0, 0.1) for A in (A1, A2)])
    >>> Bw, Dw = [[0.1, 0], [0.1, 0]], [[0, 0.3]]
    >>> L, gamma, P, info = pdc_hinf_filter(model, Bw, Dw, np.eye(2))
    >>> L.shape, info.ok, round(gamma, 3)
    ((2, 2, 1), True, 0.712)
    """
    A, C = _discrete_model(model, common)
    dist = _disturbance(A.shape[1], C.shape[1], Bw, Dw, Cz)
    L, P, gamma, info = _design(A, C, common, "H-infinity filter LMI", hinf=dist,
                                scaling=scaling)
    return L, gamma, P, info


def pdc_mixed_filter(model, G, QN, RN, Bw, Dw, Cz, gamma, *, common=False, scaling=None):
    """Mixed H2/H-infinity observer: minimum covariance bound with an H-infinity level.

    The LMIs of :func:`pdc_dlqe` and :func:`pdc_hinf_filter` sharing P^-1 and Z_i = P^-1 L_i
    (the usual, conservative, one-Lyapunov-matrix design): minimize trace(P) for the noise
    (G, QN, RN) at the level ``gamma`` from w to z = Cz e. As ``gamma`` grows the answer tends to
    the H2 design for both noises; below :func:`pdc_hinf_filter`'s level it is infeasible.

    Parameters
    ----------
    model : TSModel
        Discrete-time; with ``common=False`` one output matrix C for all rules.
    G, QN, RN : array_like
        Noise model, as :func:`pdc_dlqe`.
    Bw, Dw, Cz : array_like
        Disturbance and error output, as :func:`pdc_hinf_filter`.
    gamma : float
        H-infinity level to keep (not squared), > 0.
    common : bool, optional
        One gain for all rules (returned with shape (1, n, p)).
    scaling : {None, 'kalman', 'identity'} or array_like (n, n), optional
        As :func:`pdc_dlqe`.

    Returns
    -------
    L : ndarray, (r, n, p) or (1, n, p)
        Observer gains.
    P : ndarray, (n, n)
        Covariance bound of the noise (G, QN, RN); e^T P^-1 e is the storage of the level.
    info : LmiInfo

    Raises
    ------
    ValueError
        Bad arguments, naming the argument.
    LmiError
        If the LMI is infeasible (e.g. gamma below the achievable level).

    Examples
    --------
    >>> import control, numpy as np
    >>> from qsec.ts.model import TSModel
    >>> from qsec.ts.stochsys import pdc_dlqe, pdc_mixed_filter
    >>> A1, A2 = [[1, 0.1], [0, 1]], [[1, 0.1], [-0.3, 0.95]]
    >>> model = TSModel([control.ss(A, [[0], [0.1]], [[1, 0]], 0, 0.1) for A in (A1, A2)])
    >>> G, QN, RN = np.eye(2), 0.01 * np.eye(2), [[0.1]]
    >>> L, P, info = pdc_mixed_filter(model, G, QN, RN, [[0.1, 0], [0.1, 0]], [[0, 0.3]],
    ...                               np.eye(2), 1.5)
    >>> _, P2, _ = pdc_dlqe(model, G, QN, RN)
    >>> info.ok, bool(np.trace(P) >= np.trace(P2) * (1 - 1e-6))   # the price of the level
    (True, True)
    """
    A, C = _discrete_model(model, common)
    n, p = A.shape[1], C.shape[1]
    Gq, RN = _noise(n, p, G, QN, RN)
    dist = _disturbance(n, p, Bw, Dw, Cz)
    if not (np.isscalar(gamma) and np.isfinite(gamma) and gamma > 0):
        raise ValueError(f"gamma: a positive finite H-infinity level, got {gamma!r}")
    L, P, _, info = _design(A, C, common, "mixed H2/H-infinity observer LMI",
                            h2=(Gq, RN), hinf=dist, gamma=float(gamma), scaling=scaling)
    return L, P, info
