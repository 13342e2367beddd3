"""The judge: a floating-point proof that every vertex matrix of (MS-BRL) is negative definite.

:func:`verify_certificate` proves Phi_v < 0 (defined in :mod:`qsec.ts.lifted`) with a margin
relative to the norm of the assembled matrix in well-scaled coordinates: a congruence T (e.g.
P^{-1/2}) and an exact power-of-two equilibration keep the signs (Sylvester's law of inertia),
the rounding of assembly and transformation is bounded entrywise, and Rump's Cholesky test
proves the shifted matrix positive definite for every perturbation of that size. The assembly
can run in numpy's longdouble, which shrinks the bounds by about 2^11.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from qsec.ts.lifted import LiftedLoop, vertex_matrix
from qsec.ts.parallel import run_chunks
from qsec.ts._rounding import _LD, _UNIT_ROUNDOFF, _UNIT_ROUNDOFF_LD, _gamma, _gamma_ld

__all__ = ["equilibrator", "verified_positive_definite", "assembly_error_bound", "VerifiedCheck",
           "inverse_sqrt", "verify_certificate"]


def equilibrator(A) -> np.ndarray:
    """Power-of-two diagonal d with d_k^2 |A_kk| in [1/4, 1) (van der Sluis scaling, exact).

    Examples
    --------
    >>> import numpy as np
    >>> equilibrator(np.diag([16.0, 0.25])).tolist()
    [0.25, 2.0]
    """
    a = np.abs(np.diag(np.asarray(A, dtype=float)))
    d = np.ones_like(a)
    pos = a > 0
    d[pos] = 2.0 ** (-np.ceil(0.5 * np.log2(a[pos])))
    return d


def verified_positive_definite(A, radius: float = 0.0) -> bool:
    """Proof that every symmetric A + E with ||E||_2 <= radius is positive definite.

    Rump's fast test ('Verification of positive definiteness', BIT 46 (2006) 433-452; INTLAB's
    ``isspd``): after the exact scaling of :func:`equilibrator`, a floating-point Cholesky
    factorization of A - c I that completes proves A + E > 0 when
    c >= sum_i (t_i + 3) u a_ii + radius (t_i: entries left of the diagonal in row i); c is
    enlarged by a relative 1e-6 and by 4 u max a_ii for its own rounding.

    Parameters
    ----------
    A : ndarray (n, n)
        Exactly symmetric.
    radius : float
        Spectral-norm bound of E for A as given (scaled here by max d_k^2).

    Returns
    -------
    bool
        True: proven positive definite. False: not proven (it may still be).

    Raises
    ------
    ValueError
        If A is not square and exactly symmetric.

    Examples
    --------
    >>> import numpy as np
    >>> verified_positive_definite(np.eye(3)), verified_positive_definite(np.eye(3), radius=1.0)
    (True, False)
    """
    A = np.asarray(A, dtype=float)
    if A.ndim != 2 or A.shape[0] != A.shape[1] or not np.array_equal(A, A.T):
        raise ValueError("A: must be a square, exactly symmetric matrix")
    if not np.all(np.isfinite(A)) or not (np.isfinite(radius) and radius >= 0):
        return False
    if np.any(np.diag(A) <= 0):
        return False
    n = A.shape[0]
    d = equilibrator(A)
    As = A * d[:, None] * d[None, :]
    diag = np.diag(As)
    t = np.arange(n)
    c = float(np.sum((t + 3) * _UNIT_ROUNDOFF * diag)) + radius * float(d.max() ** 2)
    c = c * (1 + 1e-6) + 4 * _UNIT_ROUNDOFF * float(diag.max())
    try:
        np.linalg.cholesky(As - c * np.eye(n))
    except np.linalg.LinAlgError:
        return False
    return True


def assembly_error_bound(loop: LiftedLoop, v: int, P, rho: float, dA=None, dB=None,
                         extended: bool = False):
    """Entrywise bound on |fl(Phi_v) - Phi_v| for :func:`vertex_matrix`'s assembly.

    |error| <= gamma_k S, S = sum_t p_t |M_t|^T |P| |M_t| + h |W|^T |P| |W| + |C_z|^T |C_z|
    + |P| + rho I, M_t = [A_t B_t], k = 2 (N + nw) + T + 8 (Higham, Sec. 3.5), enlarged by a
    relative 1e-10. ``dA``, ``dB`` (entrywise error bounds of the vertex data, e.g. from blending)
    add sum_t p_t (|dM|^T |P| |M| + |M|^T |P| |dM| + |dM|^T |P| |dM|). ``extended``: gamma_k of
    numpy's longdouble (u = 2^-64) for an assembly in longdouble.

    Returns
    -------
    ndarray (N + nw, N + nw)

    Examples
    --------
    >>> import numpy as np
    >>> from qsec.ts.lifted import LiftedLoop
    >>> loop = LiftedLoop(A=np.full((1, 1, 1, 1), 0.5), B=np.ones((1, 1, 1, 1)),
    ...                   W=np.zeros((1, 1)), Cz=np.ones((1, 1)), probabilities=np.ones(1),
    ...                   modes=[(0, 0)], vertices=np.zeros(1, dtype=int), h=1.0)
    >>> bool(assembly_error_bound(loop, 0, [[4.0]], 8.0).max() < 1e-13)
    True
    """
    P = np.asarray(P, dtype=float)
    N, nw = loop.n_states, loop.n_inputs
    aP = np.abs(P)
    S = np.zeros((N + nw, N + nw))
    extra = np.zeros_like(S)
    for t, p in enumerate(loop.probabilities):
        aM = np.abs(np.hstack([loop.A[v, t], loop.B[v, t]])).astype(float)
        S += p * aM.T @ aP @ aM
        if dA is not None:
            dM = np.hstack([np.asarray(dA)[v, t], np.asarray(dB)[v, t]]).astype(float)
            X = dM.T @ aP @ aM
            extra += p * (X + X.T + dM.T @ aP @ dM)
    aW = np.abs(loop.W)
    S[:N, :N] += loop.h * aW.T @ aP @ aW + np.abs(loop.Cz).T @ np.abs(loop.Cz) + aP
    S[N:, N:] += rho * np.eye(nw)
    k = 2 * (N + nw) + len(loop.probabilities) + 8
    return ((_gamma_ld(k) if extended else _gamma(k)) * S + extra) * (1 + 1e-10)


@dataclass
class VerifiedCheck:
    """Result of :func:`verify_certificate`: a floating-point *proof* per vertex.

    Attributes
    ----------
    passed : bool
        P > 0 and Phi_v <= -relative_margin ||D Phi_v D||_2 D^-2 proven at every vertex
        (D: the power-of-two equilibrator of Phi_v).
    verified : ndarray of bool (V,)
    equilibrated_max_eigenvalue : ndarray (V,)
        lambda_max(D Phi_v D), informative (the proof is the Cholesky test).
    equilibrated_relative : ndarray (V,)
        The same divided by ||D Phi_v D||_2.
    error_bound_relative : ndarray (V,)
        ||D E_v D||_F / ||D Phi_v D||_2 (E_v the assembly error bound); NaN where no proof was
        possible.
    P_verified : bool
    relative_margin : float
    rho : float
    """

    passed: bool
    verified: np.ndarray
    equilibrated_max_eigenvalue: np.ndarray
    equilibrated_relative: np.ndarray
    error_bound_relative: np.ndarray
    P_verified: bool
    relative_margin: float
    rho: float

    def worst_relative(self) -> float:
        return float(np.max(self.equilibrated_relative))


def inverse_sqrt(P) -> np.ndarray:
    """P^{-1/2} of a symmetric positive definite P, as a congruence (its rounding needs no bound).

    Examples
    --------
    >>> import numpy as np
    >>> inverse_sqrt(np.diag([4.0, 0.25])).tolist()
    [[0.5, 0.0], [0.0, 2.0]]
    """
    P = 0.5 * (np.asarray(P, dtype=float) + np.asarray(P, dtype=float).T)
    ev, Q = np.linalg.eigh(P)
    if ev[0] <= 0:
        raise ValueError("P: must be positive definite")
    return (Q / np.sqrt(ev)) @ Q.T


def _vertex_matrix_ld(loop: LiftedLoop, v: int, Pl, rho: float):
    """Phi_v assembled in numpy's longdouble (the formula of :func:`vertex_matrix`)."""
    N, nw = loop.n_states, loop.n_inputs
    Phi = np.zeros((N + nw, N + nw), dtype=_LD)
    for t, p in enumerate(loop.probabilities):
        M = np.hstack([loop.A[v, t], loop.B[v, t]]).astype(_LD)
        Phi += _LD(p) * ((M.T @ Pl) @ M)
    W, Cz = loop.W.astype(_LD), loop.Cz.astype(_LD)
    Phi[:N, :N] += _LD(loop.h) * ((W.T @ Pl) @ W) + Cz.T @ Cz - Pl
    Phi[N:, N:] -= _LD(rho) * np.eye(nw, dtype=_LD)
    return (Phi + Phi.T) / 2


def _checked_P(loop: LiftedLoop, P, rho: float, relative_margin: float) -> np.ndarray:
    """Check the arguments of :func:`verify_certificate`; return P symmetrized."""
    P = np.asarray(P, dtype=float)
    if P.shape != (loop.n_states, loop.n_states) or not np.all(np.isfinite(P)):
        raise ValueError(f"P: must be a finite {loop.n_states}x{loop.n_states} matrix")
    if not (np.isfinite(rho) and rho > 0):
        raise ValueError(f"rho: must be finite and > 0, got {rho}")
    if not (np.isfinite(relative_margin) and relative_margin >= 0):
        raise ValueError(f"relative_margin: must be finite and >= 0, got {relative_margin}")
    return 0.5 * (P + P.T)


def _congruence_matrix(loop: LiftedLoop, P, congruence):
    """T-hat = diag(T, I) of the congruence (T = P^{-1/2} for 'P'), or None."""
    if isinstance(congruence, str):
        if congruence != "P":
            raise ValueError(f"congruence: a matrix or 'P' (for P^(-1/2)), got {congruence!r}")
        congruence = inverse_sqrt(P)
    if congruence is None:
        return None
    T = np.asarray(congruence, dtype=float)
    if T.shape != (loop.n_states, loop.n_states) or not np.all(np.isfinite(T)):
        raise ValueError(f"congruence: must be a finite {loop.n_states}x{loop.n_states} "
                         "matrix")
    n = loop.n_states + loop.n_inputs
    That = np.eye(n)
    That[:loop.n_states, :loop.n_states] = T
    return That


def _transformed_vertex_matrix(loop: LiftedLoop, v: int, P, rho: float, That, Pl, Tl):
    """(assembled Phi_v, transformed symmetrized float Phi), in double or (``Pl``) longdouble."""
    if Pl is None:
        Phi0 = vertex_matrix(loop, v, P, rho)
        Phi = Phi0
        if That is not None:
            Phi = That.T @ Phi0 @ That
            Phi = 0.5 * (Phi + Phi.T)
        return Phi0, Phi
    Phl0 = _vertex_matrix_ld(loop, v, Pl, rho)
    Phl = Phl0
    if Tl is not None:
        Phl = (Tl.T @ Phl0) @ Tl
        Phl = (Phl + Phl.T) / 2
    return Phl0, Phl.astype(float)


def _error_bound(loop: LiftedLoop, v: int, P, rho: float, dA, dB, That, Phi0, Phi,
                 ext: bool) -> np.ndarray:
    """Entrywise bound on the error of Phi (assembly, congruence, final rounding)."""
    if That is not None:
        n = loop.n_states + loop.n_inputs
        aT = np.abs(That)
    if not ext:
        E = assembly_error_bound(loop, v, P, rho, dA, dB)
        if That is not None:
            E = (_gamma(2 * n + 2) * aT.T @ np.abs(Phi0) @ aT + aT.T @ E @ aT) * (1 + 1e-10)
            E = E + _UNIT_ROUNDOFF * np.abs(Phi)          # the symmetrization
    else:
        E = assembly_error_bound(loop, v, P, rho, dA, dB, extended=True)
        if That is not None:
            aPhi = np.abs(Phi0.astype(float))
            E = (_gamma_ld(2 * n + 2) * aT.T @ aPhi @ aT + aT.T @ E @ aT) * (1 + 1e-6)
            E = E + 2 * _UNIT_ROUNDOFF_LD * np.abs(Phi)
        E = E + 1.001 * _UNIT_ROUNDOFF * np.abs(Phi)      # the rounding to double
    return E


def _proven_with_margin(Ps, E, d, nrm: float, relative_margin: float) -> tuple:
    """Rump's test of -Ps - m I (m = relative_margin nrm) at error E: (relative error, proven)."""
    eb = float(np.linalg.norm(E * d[:, None] * d[None, :]))
    rel_err = eb / nrm
    # the scaled matrix is passed unscaled to the prover: -Ps - m I, radius eb
    # (verified_positive_definite rescales by powers of two near 1 only)
    A = -Ps - relative_margin * nrm * np.eye(Ps.shape[0])
    # + the rounding of that subtraction on the diagonal
    eb += 2 * _UNIT_ROUNDOFF * (float(np.abs(np.diag(Ps)).max()) + relative_margin * nrm)
    return rel_err, verified_positive_definite(0.5 * (A + A.T), eb)


def verify_certificate(loop: LiftedLoop, P, rho: float, relative_margin: float = 1e-10,
                       dA=None, dB=None, congruence=None,
                       precision: str = "double") -> VerifiedCheck:
    """Floating-point proof of (MS-BRL) at every vertex, with a margin relative to the norm.

    For each vertex: assemble Phi_v, bound its error E_v entrywise (:func:`assembly_error_bound`),
    scale by the power-of-two equilibrator D of Phi_v and prove -D Phi_v D - m I > 0 for every
    perturbation of norm ||D E_v D||_F, m = relative_margin ||D Phi_v D||_2
    (:func:`verified_positive_definite`); P > 0 likewise. Unlike
    :func:`qsec.ts.check.check_certificate` (margin relative to ||Phi_v||, dominated by rho and
    ||P||) the margin is relative to the equilibrated matrix.

    Parameters
    ----------
    loop : LiftedLoop
    P : ndarray (N, N)
    rho : float
    relative_margin : float
    dA, dB : ndarray, optional
        Entrywise error bounds of loop.A, loop.B (same shapes), e.g. of blended vertices.
    congruence : ndarray (N, N) or 'P', optional
        State transformation T applied first ('P': T = P^{-1/2}): the proof is about
        T-hat^T Phi_v T-hat, T-hat = diag(T, I), which proves Phi_v < 0 (Sylvester).
    precision : {'double', 'extended'}
        'extended': assemble and transform in numpy's longdouble, then round to double.

    Returns
    -------
    VerifiedCheck

    Raises
    ------
    ValueError
        Bad P, rho, margin, congruence or precision.

    Examples
    --------
    >>> import numpy as np
    >>> from qsec.ts.lifted import LiftedLoop
    >>> loop = LiftedLoop(A=np.full((1, 1, 1, 1), 0.5), B=np.ones((1, 1, 1, 1)),
    ...                   W=np.zeros((1, 1)), Cz=np.ones((1, 1)), probabilities=np.ones(1),
    ...                   modes=[(0, 0)], vertices=np.zeros(1, dtype=int), h=1.0)
    >>> chk = verify_certificate(loop, [[4.0]], 8.0)   # Phi = [[-2, 2], [2, -4]]
    >>> chk.passed, chk.verified.tolist()
    (True, [True])
    """
    P = _checked_P(loop, P, rho, relative_margin)
    V = loop.n_vertices
    ok = np.zeros(V, dtype=bool)
    lam = np.empty(V)
    rel = np.empty(V)
    err = np.empty(V)
    That = _congruence_matrix(loop, P, congruence)
    if precision not in ("double", "extended"):
        raise ValueError(f"precision: 'double' or 'extended', got {precision!r}")
    ext = precision == "extended"
    Pl = P.astype(_LD) if ext else None
    Tl = That.astype(_LD) if ext and That is not None else None

    def one(v):
        Phi0, Phi = _transformed_vertex_matrix(loop, v, P, rho, That, Pl, Tl)
        d = equilibrator(Phi)
        Ps = Phi * d[:, None] * d[None, :]
        ev = np.linalg.eigvalsh(Ps)
        nrm = max(abs(ev[0]), abs(ev[-1]))
        lam[v], rel[v] = ev[-1], ev[-1] / nrm
        if ev[-1] >= -relative_margin * nrm:       # no proof can succeed: no bound (NaN)
            err[v] = np.nan
            return
        E = _error_bound(loop, v, P, rho, dA, dB, That, Phi0, Phi, ext)
        err[v], ok[v] = _proven_with_margin(Ps, E, d, nrm, relative_margin)

    # every vertex on its own: chunks on qsec.ts.parallel's threads give the serial numbers
    run_chunks(lambda lo, hi: [one(v) for v in range(lo, hi)], V)
    Pok = verified_positive_definite(P, 0.0)
    return VerifiedCheck(passed=bool(Pok and ok.all()), verified=ok,
                         equilibrated_max_eigenvalue=lam, equilibrated_relative=rel,
                         error_bound_relative=err, P_verified=bool(Pok),
                         relative_margin=float(relative_margin), rho=float(rho))
