"""Bounds on the level rho of one vertex: the mean-square H-infinity Riccati equation and the
mean-system lower bound.

:func:`riccati_policy_iteration` solves the mean-square H-infinity Riccati equation of the
lifted loop (:mod:`qsec.certify.lifted`) at a level rho by policy iteration (each step one
stochastic Lyapunov equation, :func:`qsec.ts.lyapunov.stochastic_lyapunov`); its
stabilizing solution exists iff (MS-BRL) is feasible at that vertex and rho (up to the
iteration's accuracy). :func:`vertex_optimum` bisects on that for the smallest rho of one
vertex; :func:`mean_system_hinf` is a rigorous lower bound on any mean-square rho of a
vertex, the squared peak gain of the mean system (E|z|^2 >= |E z|^2) on a frequency grid.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from qsec.certify.lifted import CHANNELS, LiftedLoop
from qsec.ts.lyapunov import stochastic_lyapunov

__all__ = ["RiccatiResult", "riccati_policy_iteration", "mean_system_hinf", "vertex_optimum"]


@dataclass
class RiccatiResult:
    P: np.ndarray | None
    feasible: bool
    iterations: int
    reason: str = ""


def riccati_policy_iteration(As, Bs, probs, Q, Rw, Ws=(), max_iter=80, tol=1e-11, F0=None,
                             Sc=None):
    """Stabilizing solution of the mean-square H-infinity Riccati equation by policy iteration.

    P = sum_t p_t A_t^T P A_t + sum W^T P W + Q + (S + Sc)^T (Rw - H)^{-1} (S + Sc),
    S = sum_t p_t B_t^T P A_t, H = sum_t p_t B_t^T P B_t, for the game with stage cost
    xi^T Q xi + 2 xi^T Sc^T w - w^T Rw w and worst-case input w = F xi,
    F = (Rw - H)^{-1} (S + Sc). Starting from F = 0, each step evaluates the policy by a
    stochastic Lyapunov equation; the values increase monotonically to the stabilizing
    solution when it exists.

    Returns
    -------
    RiccatiResult
        ``feasible`` is False when a policy is not mean-square stable or Rw - H loses
        definiteness (rho below the optimum, up to the iteration's accuracy).
    """
    N = As.shape[-1]
    nw = Bs.shape[-1]
    F = np.zeros((nw, N)) if F0 is None else F0
    Sc = np.zeros((nw, N)) if Sc is None else Sc
    P_old = None
    F_old = None

    def evaluate(F):
        Acl = As + Bs @ F
        Qf = Q - F.T @ Rw @ F + F.T @ Sc + Sc.T @ F
        return stochastic_lyapunov(Acl, probs, Qf, Ws)

    for it in range(1, max_iter + 1):
        P = evaluate(F)
        if P is None and F_old is not None:
            # damped step: the greedy policy may leave the mean-square stable set
            for alpha in (0.5, 0.25):
                Fa = F_old + alpha * (F - F_old)
                P = evaluate(Fa)
                if P is not None:
                    F = Fa
                    break
        if P is None:
            return RiccatiResult(None, False, it, "policy not mean-square stable")
        F_old = F
        H = np.zeros((nw, nw))
        S = Sc.copy()
        for t, p in enumerate(probs):
            PB = P @ Bs[t]
            H += p * Bs[t].T @ PB
            S += p * PB.T @ As[t]
        M = Rw - H
        try:
            c = sla.cho_factor(0.5 * (M + M.T))
        except np.linalg.LinAlgError:
            return RiccatiResult(None, False, it, "Rw - B^T P B not positive definite")
        F = sla.cho_solve(c, S)
        if P_old is not None and np.linalg.norm(P - P_old) <= tol * np.linalg.norm(P):
            return RiccatiResult(P, True, it)
        P_old = P
    return RiccatiResult(P, True, max_iter, "max_iter reached")


def _vertex_data(loop: LiftedLoop, v, eps: float):
    """Modes, inputs, weights of one vertex, or (v = None) of all vertices as equiprobable modes."""
    N = loop.n_states
    Q = loop.Cz.T @ loop.Cz + eps * np.eye(N)
    Ws = (np.sqrt(loop.h) * loop.W,)
    if v is None:
        V, T = loop.n_vertices, len(loop.probabilities)
        probs = np.tile(loop.probabilities, V) / V
        return (loop.A.reshape(V * T, N, N), loop.B.reshape(V * T, N, loop.n_inputs), Q, Ws,
                probs)
    return loop.A[v], loop.B[v], Q, Ws, loop.probabilities


def mean_system_hinf(loop: LiftedLoop, v: int, n_freq: int = 400) -> tuple:
    """Squared peak gain of the mean system (sum_t p_t A_t, sum_t p_t B_t, C_z) over a grid.

    A lower bound on any mean-square rho at vertex v (E|z|^2 >= |E z|^2; E xi follows the
    mean system for deterministic w), also on a frequency grid.

    Returns
    -------
    (gain2, omega, channel_gains)
        Squared peak gain, its frequency (rad/sample) and the squared peak per input channel.
    """
    A = loop.mean_A(v)
    B = loop.mean_B(v)
    if np.max(np.abs(np.linalg.eigvals(A))) >= 1:
        return np.inf, 0.0, {}
    w = np.concatenate([[0.0], np.logspace(-6, np.log10(np.pi), n_freq)])
    Tm, Z = sla.schur(A, output="complex")
    Bt = Z.conj().T @ B
    Ct = loop.Cz @ Z
    best, wbest = -1.0, 0.0
    chans = {k: 0.0 for k in CHANNELS}
    N = A.shape[0]
    for om in w:
        G = Ct @ sla.solve_triangular(np.exp(1j * om) * np.eye(N) - Tm, Bt)
        s = np.linalg.norm(G, 2) ** 2
        if s > best:
            best, wbest = s, om
        for k, c in CHANNELS.items():
            chans[k] = max(chans[k], np.linalg.norm(G[:, c], 2) ** 2)
    return float(best), float(wbest), chans


def vertex_optimum(loop: LiftedLoop, v: int, rho_lo: float | None = None, rel_tol: float = 1e-3,
                   eps: float = 1e-7, progress=None):
    """Smallest rho of (MS-BRL) at one vertex, by bisection on the Riccati's feasibility.

    Returns
    -------
    dict with 'rho' (feasible), 'rho_infeasible' (largest tested infeasible), 'P', 'lower'
    (the mean-system bound) and 'evaluations'.
    """
    lb, _, _ = mean_system_hinf(loop, v)
    if not np.isfinite(lb):
        return {"rho": np.inf, "rho_infeasible": np.inf, "P": None, "lower": lb,
                "evaluations": 0}
    A, B, Q, Ws, probs = _vertex_data(loop, v, eps)
    lo = max(lb, rho_lo or 0.0) * (1 - 1e-9)
    hi = lo * 1.05
    n_eval = 0
    best = None
    while True:
        r = riccati_policy_iteration(A, B, probs, Q, hi * np.eye(loop.n_inputs), Ws)
        n_eval += 1
        if r.feasible:
            best = (hi, r.P)
            break
        lo, hi = hi, hi * 1.5
        if hi > 1e12:
            return {"rho": np.inf, "rho_infeasible": lo, "P": None, "lower": lb,
                    "evaluations": n_eval}
    while (hi - lo) > rel_tol * hi:
        mid = 0.5 * (lo + hi)
        r = riccati_policy_iteration(A, B, probs, Q, mid * np.eye(loop.n_inputs), Ws)
        n_eval += 1
        if r.feasible:
            hi, best = mid, (mid, r.P)
        else:
            lo = mid
        if progress:
            progress(f"vertex {v}: rho in [{lo:.4g}, {hi:.4g}]")
    return {"rho": best[0], "rho_infeasible": lo, "P": best[1], "lower": lb, "evaluations": n_eval}
