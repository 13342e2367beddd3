"""The independent eigenvalue re-check of a certificate and how far it survives perturbation.

:func:`check_certificate` takes the largest eigenvalue (and a Cholesky factorization) of every
vertex matrix of (MS-BRL); its margin is relative to ||Phi_v||, which rho and ||P|| dominate
(the floating-point proof is :func:`qsec.ts.proof.verify_certificate`).
:func:`perturbation_radius` and :func:`relative_perturbation_radius` bound the perturbations
of P a certificate survives; :func:`distinct_rules` finds the bitwise distinct vertices.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from qsec.ts.lifted import LiftedLoop, vertex_matrix
from qsec.ts._rounding import _UNIT_ROUNDOFF

__all__ = ["CertificateCheck", "check_certificate", "perturbation_radius",
           "relative_perturbation_radius", "distinct_rules"]


@dataclass
class CertificateCheck:
    """Result of :func:`check_certificate`.

    Attributes
    ----------
    max_eigenvalues : ndarray (V,)
        Largest eigenvalue of Phi_v at the given P, rho.
    relative : ndarray (V,)
        The same divided by max(||P||_2, rho).
    cholesky_ok : ndarray of bool (V,)
        Whether -Phi_v - margin I has a Cholesky factor.
    min_eig_P : float
    margin : float
        Required margin: passed iff max_eigenvalues <= -margin everywhere and P > 0.
    passed : bool
    rho : float
    relative_to_norm : ndarray (V,)
        max_eigenvalues divided by ||Phi_v||_2.
    relative_margin : float
    """

    max_eigenvalues: np.ndarray
    relative: np.ndarray
    cholesky_ok: np.ndarray
    min_eig_P: float
    margin: float
    passed: bool
    rho: float
    relative_to_norm: np.ndarray | None = None
    relative_margin: float = 0.0


def check_certificate(loop: LiftedLoop, P, rho: float, margin: float = 0.0,
                      relative_margin: float = 0.0) -> CertificateCheck:
    """Independent judge: max eigenvalue of every vertex matrix Phi_v(P, rho) <= -margin_v.

    Parameters
    ----------
    loop : LiftedLoop
    P : ndarray (N, N)
    rho : float
    margin : float
        Absolute margin demanded of the eigenvalues (>= 0).
    relative_margin : float
        margin_v = max(margin, relative_margin * ||Phi_v||_2).

    Returns
    -------
    CertificateCheck

    Raises
    ------
    ValueError
        A P of the wrong shape or not finite.

    Examples
    --------
    >>> import numpy as np
    >>> from qsec.ts.lifted import LiftedLoop
    >>> loop = LiftedLoop(A=np.full((1, 1, 1, 1), 0.5), B=np.ones((1, 1, 1, 1)),
    ...                   W=np.zeros((1, 1)), Cz=np.ones((1, 1)), probabilities=np.ones(1),
    ...                   modes=[(0, 0)], vertices=np.zeros(1, dtype=int), h=1.0)
    >>> c = check_certificate(loop, [[4.0]], 8.0)      # Phi = [[-2, 2], [2, -4]]
    >>> c.passed, c.max_eigenvalues.round(4).tolist()
    (True, [-0.7639])
    """
    P = np.asarray(P, dtype=float)
    if P.shape != (loop.n_states, loop.n_states):
        raise ValueError(f"P: must be {loop.n_states}x{loop.n_states}, got {P.shape}")
    if not np.all(np.isfinite(P)):
        raise ValueError("P: must be finite")
    P = 0.5 * (P + P.T)
    eP = np.linalg.eigvalsh(P)
    scale = max(eP[-1], rho)
    lam = np.empty(loop.n_vertices)
    chol = np.zeros(loop.n_vertices, dtype=bool)
    norms = np.empty(loop.n_vertices)
    need = np.empty(loop.n_vertices)
    for v in range(loop.n_vertices):
        Phi = vertex_matrix(loop, v, P, rho)
        ev = np.linalg.eigvalsh(Phi)
        lam[v] = ev[-1]
        norms[v] = max(abs(ev[0]), abs(ev[-1]))
        need[v] = max(margin, relative_margin * norms[v])
        try:
            np.linalg.cholesky(-Phi - need[v] * np.eye(Phi.shape[0]))
            chol[v] = True
        except np.linalg.LinAlgError:
            pass
    passed = bool(eP[0] > 0 and np.all(lam <= -need) and np.all(chol))
    return CertificateCheck(max_eigenvalues=lam, relative=lam / scale, cholesky_ok=chol,
                            min_eig_P=float(eP[0]), margin=float(margin), passed=passed,
                            rho=float(rho), relative_to_norm=lam / norms,
                            relative_margin=float(relative_margin))


def perturbation_radius(loop: LiftedLoop, P, rho: float) -> dict:
    """Largest normwise perturbation of P that a certificate provably survives.

    Phi_v(P + D) = Phi_v(P) + L_v(D), ||L_v(D)||_2 <= c_v ||D||_2 with
    c_v = sum_t p_t ||[A_t B_t]||_2^2 + h ||W||_2^2 + 1, so every symmetric D with
    ||D||_2 < r = min(min_v -lambda_max(Phi_v) / c_v, lambda_min(P)) keeps the certificate (a
    guaranteed radius, not the largest).

    Returns
    -------
    dict
        'radius' (spectral norm), 'relative' (radius / ||P||_2), 'limited_by' ('vertex v' or
        'P > 0'), 'cond_P'.

    Examples
    --------
    >>> import numpy as np
    >>> from qsec.ts.lifted import LiftedLoop
    >>> loop = LiftedLoop(A=np.full((1, 1, 1, 1), 0.5), B=np.ones((1, 1, 1, 1)),
    ...                   W=np.zeros((1, 1)), Cz=np.ones((1, 1)), probabilities=np.ones(1),
    ...                   modes=[(0, 0)], vertices=np.zeros(1, dtype=int), h=1.0)
    >>> round(perturbation_radius(loop, [[4.0]], 8.0)['radius'], 4)
    0.3395
    """
    P = 0.5 * (np.asarray(P, dtype=float) + np.asarray(P, dtype=float).T)
    eP = np.linalg.eigvalsh(P)
    wn = loop.h * np.linalg.norm(loop.W, 2) ** 2
    best, why = float(eP[0]), "P > 0"
    for v in range(loop.n_vertices):
        lam = np.linalg.eigvalsh(vertex_matrix(loop, v, P, rho))[-1]
        c = sum(p * np.linalg.norm(np.hstack([loop.A[v, t], loop.B[v, t]]), 2) ** 2
                for t, p in enumerate(loop.probabilities)) + wn + 1.0
        r = max(-lam, 0.0) / c
        if r < best:
            best, why = float(r), f"vertex {v}"
    return {"radius": best, "relative": best / float(eP[-1]), "limited_by": why,
            "cond_P": float(eP[-1] / eP[0]) if eP[0] > 0 else float("inf")}


def relative_perturbation_radius(loop: LiftedLoop, P, rho: float) -> dict:
    """Largest perturbation of P, relative to P itself, that the certificate survives.

    In coordinates xi = P^{-1/2} xi~, w = sqrt(rho) w~ (P~ = I), every symmetric -r P <= Delta-P
    <= r P keeps every Phi_v < 0 for r = min(1, min_v (-lambda_max(Phi~_v) - e_v) / c_v),
    c_v = sum_t p_t ||P^{1/2} [A_t T, B_t / sqrt(rho)]||^2 + h ||P^{1/2} W T||^2 + 1,
    e_v = 2 (N + nw) u ||Phi~_v|| for rounding (an estimate, not a proof). Unlike
    :func:`perturbation_radius` it is not tiny when P is ill-conditioned.

    Returns
    -------
    dict
        'relative_to_P' (r), 'limited_by'.

    Examples
    --------
    >>> import numpy as np
    >>> from qsec.ts.lifted import LiftedLoop
    >>> loop = LiftedLoop(A=np.full((1, 1, 1, 1), 0.5), B=np.ones((1, 1, 1, 1)),
    ...                   W=np.zeros((1, 1)), Cz=np.ones((1, 1)), probabilities=np.ones(1),
    ...                   modes=[(0, 0)], vertices=np.zeros(1, dtype=int), h=1.0)
    >>> round(relative_perturbation_radius(loop, [[4.0]], 8.0)['relative_to_P'], 4)
    0.0837
    """
    P = 0.5 * (np.asarray(P, dtype=float) + np.asarray(P, dtype=float).T)
    ev, Q = np.linalg.eigh(P)
    if ev[0] <= 0:
        raise ValueError("P: must be positive definite")
    R = (Q * np.sqrt(ev)) @ Q.T
    T = (Q / np.sqrt(ev)) @ Q.T
    N, nw = loop.n_states, loop.n_inputs
    D = np.eye(N + nw)
    D[:N, :N] = T
    D[N:, N:] /= np.sqrt(rho)
    wn = loop.h * np.linalg.norm(R @ loop.W @ T, 2) ** 2
    best, why = 1.0, "P > 0"
    for v in range(loop.n_vertices):
        Phi = D.T @ vertex_matrix(loop, v, P, rho) @ D
        lam = np.linalg.eigvalsh(0.5 * (Phi + Phi.T))
        e = 2 * (N + nw) * _UNIT_ROUNDOFF * max(abs(lam[0]), abs(lam[-1]))
        c = sum(p * np.linalg.norm(R @ np.hstack([loop.A[v, t] @ T, loop.B[v, t] / np.sqrt(rho)]),
                                   2) ** 2 for t, p in enumerate(loop.probabilities)) + wn + 1.0
        r = max(-lam[-1] - e, 0.0) / c
        if r < best:
            best, why = float(r), f"vertex {v}"
    return {"relative_to_P": best, "limited_by": why}


def distinct_rules(loop: LiftedLoop) -> tuple:
    """Indices of the bitwise distinct vertices (certified once each), and the map vertex -> index.

    Examples
    --------
    >>> import numpy as np
    >>> from qsec.ts.lifted import LiftedLoop
    >>> loop = LiftedLoop(A=np.full((1, 1, 1, 1), 0.5), B=np.ones((1, 1, 1, 1)),
    ...                   W=np.zeros((1, 1)), Cz=np.ones((1, 1)), probabilities=np.ones(1),
    ...                   modes=[(0, 0)], vertices=np.zeros(1, dtype=int), h=1.0)
    >>> distinct_rules(loop)
    ([0], [0])
    """
    keys, first, mapping = {}, [], []
    for v in range(loop.n_vertices):
        k = loop.A[v].tobytes() + loop.B[v].tobytes()
        if k not in keys:
            keys[k] = len(first)
            first.append(v)
        mapping.append(keys[k])
    return first, mapping
