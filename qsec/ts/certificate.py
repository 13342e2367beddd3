"""The mean-square H-infinity level of a common P for a lifted loop, solved and proven.

:func:`networked_certificate` finds the smallest rho of (MS-BRL) with one P for every vertex
of a :class:`~qsec.ts.lifted.LiftedLoop` (cvxpy + Clarabel through
:func:`~qsec.ts._lmi.solve_lmi`), re-solves slightly above the optimum for a P with a margin,
and *proves* the inequalities in floating point (:func:`~qsec.ts.proof.verify_certificate`):
the level returned is the proven one. :func:`lower_bound` is the largest single-vertex optimum.
A loop too large for an SDP (side above ``MAX_LMI_SIDE``) needs P from elsewhere, judged by
the same proof.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from qsec.ts._lmi import LmiError, LmiInfo, solve_lmi
from qsec.ts.lifted import LiftedLoop, vertex_matrix
from qsec.ts.proof import verify_certificate

__all__ = ["NetworkedCertificate", "networked_certificate", "lower_bound", "PROOF_SLACK",
           "PROOF_SLACKS", "MAX_LMI_SIDE"]

PROOF_SLACK = 1e-5
"""The level proven is the LMI optimum times 1 + PROOF_SLACK (the optimum has no margin)."""
PROOF_SLACKS = (PROOF_SLACK, 1e-3, 1e-2, 1e-1)
"""Slacks tried in turn until the proof holds (a near-degenerate loop needs more)."""
MAX_LMI_SIDE = 200
"""Largest LMI side (N + nw) :func:`networked_certificate` poses as an SDP."""


@dataclass(frozen=True, eq=False)
class NetworkedCertificate:
    """Result of :func:`networked_certificate`.

    Attributes
    ----------
    proven : bool
        P > 0 and Phi_v(P, rho) < 0 at every vertex are proven in floating point.
    rho : float
        The proven level (inf when not proven): E sum |z|^2 <= rho sum |w|^2 from rest.
    rho_lmi : float
        The SDP's optimal level (not proven; nan when a level was given).
    P : ndarray (N, N) or None
        The certificate (None when not proven).
    lower_bound : float
        :func:`lower_bound` (up to the solver's accuracy).
    vertex_levels : ndarray (V,)
        The single-vertex optima.
    margins, error_bounds : ndarray (V,)
        The proof's relative eigenvalues and error bounds (:class:`~qsec.ts.proof.VerifiedCheck`).
    congruence : str
        Coordinates of the proof: 'none' or 'P' (P^(-1/2)).
    lmi : tuple of LmiInfo
        The solves: level, margin, and one per vertex of the lower bound.
    reason : str
        Why the proof failed ('' when proven).
    """

    proven: bool
    rho: float
    rho_lmi: float
    P: np.ndarray | None
    lower_bound: float
    vertex_levels: np.ndarray
    margins: np.ndarray
    error_bounds: np.ndarray
    congruence: str
    lmi: tuple
    reason: str = ""


def _checked_loop(loop: LiftedLoop) -> LiftedLoop:
    if not isinstance(loop, LiftedLoop):
        raise ValueError(f"loop: must be a LiftedLoop, got {type(loop).__name__}")
    if not all(np.all(np.isfinite(M)) for M in (loop.A, loop.B, loop.W, loop.Cz)):
        raise ValueError("loop: its matrices must be finite")
    side = loop.n_states + loop.n_inputs
    if side > MAX_LMI_SIDE:
        raise ValueError(f"loop: LMI side {side} exceeds MAX_LMI_SIDE = {MAX_LMI_SIDE} (use "
                         "a first-order search for P and qsec.ts.proof.verify_certificate)")
    return loop


def _sym_basis(N: int):
    """Columns vec(E_k) (column-major) of the symmetric basis E_k: P = sum_k P_ab E_k, a <= b."""
    a, b = np.triu_indices(N)
    D = np.zeros((N * N, a.size))
    D[a + N * b, np.arange(a.size)] = 1.0
    D[b + N * a, np.arange(a.size)] = 1.0
    return D


def _phi(loop: LiftedLoop, v: int, x, rho, D):
    """Phi_v(P(x), rho) as an affine cvxpy expression of the entries x of P.

    vec(M^T P M) = (M^T kron M^T) vec(P), assembled in numpy (about 30 x faster than cvxpy's
    canonicalization of M_t^T P M_t).
    """
    import cvxpy as cp
    N, nw = loop.n_states, loop.n_inputs
    side = N + nw
    Ex = np.vstack([np.eye(N), np.zeros((nw, N))])
    Ew = np.vstack([np.zeros((N, nw)), np.eye(nw)])
    hW = np.sqrt(loop.h) * loop.W @ Ex.T
    F = np.kron(hW.T, hW.T) - np.kron(Ex, Ex)
    for t, p in enumerate(loop.probabilities):
        M = np.hstack([loop.A[v, t], loop.B[v, t]])
        F += p * np.kron(M.T, M.T)
    f0 = (Ex @ loop.Cz.T @ loop.Cz @ Ex.T).ravel(order="F")
    Phi = cp.reshape((F @ D) @ x + f0, (side, side), order="F") - rho * (Ew @ Ew.T)
    return 0.5 * (Phi + Phi.T)


def _P_of(x, N, D):
    return (D @ x).reshape(N, N, order="F")


def _level(loop: LiftedLoop, vertices, name: str):
    """min rho s.t. Phi_v(P, rho) <= 0 at ``vertices``, P >= 0: (rho, P, info)."""
    import cvxpy as cp
    N, side = loop.n_states, loop.n_states + loop.n_inputs
    D = _sym_basis(N)
    x, rho = cp.Variable(D.shape[1]), cp.Variable()
    P = cp.reshape(D @ x, (N, N), order="F")
    cons = [_phi(loop, v, x, rho, D) << 0 for v in vertices] + [0.5 * (P + P.T) >> 0]
    prob = cp.Problem(cp.Minimize(rho), cons)
    info = solve_lmi(prob, name,
                     lambda: [-vertex_matrix(loop, v, _P_of(x.value, N, D), float(rho.value))
                              for v in vertices] + [_P_of(x.value, N, D)],
                     cone_sides=(side,) * len(vertices) + (N,), variables=D.shape[1] + 1)
    return float(rho.value), _P_of(x.value, N, D), info


def _with_margin(loop: LiftedLoop, rho: float):
    """At the level rho: P maximizing t with Phi_v(P, rho) <= -t I, P >= t I: (P, info)."""
    import cvxpy as cp
    N, side = loop.n_states, loop.n_states + loop.n_inputs
    D = _sym_basis(N)
    x, t = cp.Variable(D.shape[1]), cp.Variable()
    P = cp.reshape(D @ x, (N, N), order="F")
    cons = [_phi(loop, v, x, rho, D) + t * np.eye(side) << 0 for v in range(loop.n_vertices)]
    cons += [0.5 * (P + P.T) - t * np.eye(N) >> 0, t <= rho]
    prob = cp.Problem(cp.Maximize(t), cons)

    def recheck():
        tv, Pv = float(t.value), _P_of(x.value, N, D)
        # t >= 0 is re-checked too: a level with no P of positive margin is refused here
        return [-vertex_matrix(loop, v, Pv, rho) - tv * np.eye(side)
                for v in range(loop.n_vertices)] + [
            Pv - tv * np.eye(N),
            # judged against the size of P: a t of -1e-12 at |P| = 1 is rounding, not a refusal
            (np.atleast_2d(tv), max(float(np.linalg.norm(Pv, 2)), 1e-300))]

    info = solve_lmi(prob, "MS-BRL margin LMI at the proof level", recheck,
                     cone_sides=(side,) * loop.n_vertices + (N,), variables=D.shape[1] + 1)
    return _P_of(x.value, N, D), info


def lower_bound(loop: LiftedLoop) -> tuple:
    """The largest single-vertex optimal level: a lower bound on any common-P level.

    A common P satisfies (MS-BRL) at each vertex on its own. Each optimum is an SDP solution
    (gap tolerance 1e-9): the bound holds to that accuracy, it is not a floating-point proof.

    Parameters
    ----------
    loop : LiftedLoop

    Returns
    -------
    (float, ndarray (V,), tuple of LmiInfo)
        The bound, the single-vertex optima, the solves.

    Raises
    ------
    LmiError
        A vertex whose LMI is infeasible (not mean-square stable) or inaccurate.

    Examples
    --------
    >>> import control
    >>> from qsec.ts import TSModel
    >>> from qsec.ts.lifted import networked_loop
    >>> model = TSModel([control.ss([[0.5]], [[1.0]], [[1.0]], [[0.0]], 1.0)])
    >>> loop = networked_loop(model, [[[0.0]]], [[[0.0]]], Bw=[[1.0]], Dw=[[0.0]], Cz=[[1.0]])
    >>> bound, levels, _ = lower_bound(loop)
    >>> round(bound, 4)                    # |1 / (z - 0.5)|^2 peaks at z = 1: 4
    4.0
    """
    _checked_loop(loop)
    out = [_level(loop, [v], f"MS-BRL level LMI at vertex {v}") for v in range(loop.n_vertices)]
    levels = np.array([r for r, _, _ in out])
    return float(levels.max()), levels, tuple(i for _, _, i in out)


def networked_certificate(loop: LiftedLoop, *, rho: float | None = None,
                          relative_margin: float = 1e-10) -> NetworkedCertificate:
    """The mean-square H-infinity level of a common P, proven in floating point.

    1. Unless ``rho`` is given: min rho s.t. Phi_v(P, rho) <= 0 at every vertex, P >= 0
       (``rho_lmi``), and rho = rho_lmi (1 + s) for s in :data:`PROOF_SLACKS` in turn.
    2. At that level, the P of largest margin t: Phi_v(P, rho) <= -t I, P >= t I.
    3. The proof (:func:`~qsec.ts.proof.verify_certificate`), in the original coordinates, then
       in the coordinates P^(-1/2). Only a passed proof makes a certificate.

    Parameters
    ----------
    loop : LiftedLoop
    rho : float, optional
        Prove this level instead of the optimum.
    relative_margin : float
        Margin of the proof (relative to each equilibrated vertex matrix).

    Returns
    -------
    NetworkedCertificate

    Raises
    ------
    ValueError
        A bad loop or level, or an LMI side above ``MAX_LMI_SIDE``.
    LmiError
        An infeasible or inaccurate LMI (named), e.g. a loop that is not mean-square stable.

    Examples
    --------
    >>> import control
    >>> from qsec.ts import TSModel
    >>> from qsec.ts.lifted import networked_loop
    >>> model = TSModel([control.ss([[0.9]], [[1.0]], [[1.0]], [[0.0]], 1.0)])
    >>> loop = networked_loop(model, [[[0.5]]], [[[0.4]]], Bw=[[1.0, 0.0]], Dw=[[0.0, 0.1]],
    ...                       Cz=[[1.0]], downlink=(0.2, 1, 1), uplink=(0.2, 1, 1))
    >>> cert = networked_certificate(loop)
    >>> cert.proven, cert.rho >= cert.lower_bound, round(cert.rho / cert.rho_lmi - 1, 6)
    (True, True, 1e-05)
    """
    _checked_loop(loop)
    if rho is not None and not (np.isfinite(rho) and rho > 0):
        raise ValueError(f"rho: must be finite and > 0, got {rho!r}")
    infos: list[LmiInfo] = []
    if rho is None:
        rho_lmi, _, info = _level(loop, range(loop.n_vertices), "MS-BRL common-P level LMI")
        infos.append(info)
        # the optimum itself has no margin: step above it until the proof holds
        levels_to_try = [rho_lmi * (1 + s) for s in PROOF_SLACKS]
    else:
        rho_lmi, levels_to_try = float("nan"), [float(rho)]
    for k, rho_c in enumerate(levels_to_try):
        last = k == len(levels_to_try) - 1
        try:
            P, info = _with_margin(loop, rho_c)
        except LmiError:
            if last:
                raise
            continue
        infos.append(info)
        chk, how = verify_certificate(loop, P, rho_c, relative_margin), "none"
        if not chk.passed and np.linalg.eigvalsh(P)[0] > 0:
            chk, how = verify_certificate(loop, P, rho_c, relative_margin, congruence="P"), "P"
        if chk.passed:
            break
    if loop.n_vertices == 1 and rho is None:
        bound, levels, more = rho_lmi, np.array([rho_lmi]), ()
    else:
        bound, levels, more = lower_bound(loop)
    reason = "" if chk.passed else (
        "P > 0 not proven" if not chk.P_verified else
        f"not proven at vertices {np.flatnonzero(~chk.verified).tolist()}")
    return NetworkedCertificate(
        proven=chk.passed, rho=rho_c if chk.passed else float("inf"), rho_lmi=rho_lmi,
        P=P if chk.passed else None, lower_bound=bound, vertex_levels=levels,
        margins=chk.equilibrated_relative, error_bounds=chk.error_bound_relative,
        congruence=how, lmi=tuple(infos) + tuple(more), reason=reason)
