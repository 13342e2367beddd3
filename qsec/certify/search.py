"""The search of one certificate matrix P for all vertices at a level rho.

:func:`first_order_common_P` searches one P for all vertices by L-BFGS on a squared hinge of
the eigenvalues of the vertex matrices of (MS-BRL), in scaled coordinates around a start P0
(the Riccati solution of the vertex-averaged loop,
:func:`qsec.certify.bounds.riccati_policy_iteration`); :func:`active_set_common_P` adds an
active set of the membership-mismatch vertices of :mod:`qsec.certify.blends`;
:func:`select_vertices` picks vertices of one or two loops. The search only proposes a P; the
judge is :func:`qsec.ts.proof.verify_certificate`.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.optimize import minimize

from qsec._progress import Progress
from qsec.certify.blends import BlendedLoops, verify_blends
from qsec.certify.lifted import LiftedLoop
from qsec.ts.parallel import run_chunks

__all__ = ["first_order_common_P", "select_vertices", "active_set_common_P"]


class _ScaledFamily:
    """Vertex matrices Phi_v in coordinates xi = R^{-1} xi~, w = w~ / sqrt(rho) (R = P0^{1/2}).

    Phi~_v(S) = sum_t p_t M_vt^T S M_vt + h W~^T S W~ + C~^T C~ - diag(S, I), with
    M_vt = [R A_vt R^{-1}, R B_vt / sqrt(rho)]; P = R S R and Phi_v(P, rho) = D Phi~_v D,
    D = diag(R, sqrt(rho) I). The spread lives in the k rows that vary: M_vt = M_ct + U~ Gamma_vt.
    """

    def __init__(self, loop: LiftedLoop, rho: float, P0):
        N, nw = loop.n_states, loop.n_inputs
        ev, Q = np.linalg.eigh(0.5 * (P0 + P0.T))
        if ev[0] <= 0:
            raise ValueError("P0: must be positive definite")
        self.R = (Q * np.sqrt(ev)) @ Q.T
        self.Ri = (Q / np.sqrt(ev)) @ Q.T
        self.N, self.nw, self.rho = N, nw, rho
        self.p = loop.probabilities
        M = np.concatenate([loop.A, loop.B / np.sqrt(rho)], axis=3)       # (V, T, N, N+nw)
        Mc = M.mean(axis=0)
        dev = M - Mc[None]
        rows = np.flatnonzero(np.abs(dev).max(axis=(0, 1, 3)) > 0)
        Dr = np.eye(N + nw)
        Dr[:N, :N] = self.Ri
        self.Mc = np.einsum("ij,tjk,kl->til", self.R, Mc, Dr)              # (T, N, N+nw)
        self.U = self.R[:, rows]                                           # (N, k)
        self.G = np.einsum("vtjk,kl->vtjl", dev[:, :, rows, :], Dr)        # (V, T, k, N+nw)
        self.W = self.R @ (np.sqrt(loop.h) * loop.W) @ self.Ri
        self.C = loop.Cz @ self.Ri
        self.const = np.zeros((N + nw, N + nw))
        self.const[:N, :N] = self.C.T @ self.C
        self.const[N:, N:] = -np.eye(nw)
        self.V = loop.n_vertices

    def matrices(self, S):
        """Phi~_v(S) of every vertex (V, N + nw, N + nw), in chunks of vertices on threads."""
        N = self.N
        SU = S @ self.U
        out = np.empty((self.V, N + self.nw, N + self.nw))
        base = self.const.copy()
        base[:N, :N] += self.W.T @ S @ self.W - S
        cross = []
        for t, p in enumerate(self.p):
            Mc = self.Mc[t]
            base += p * Mc.T @ S @ Mc
            cross.append((p, Mc.T @ SU))
        USU = self.U.T @ SU

        def chunk(lo, hi):
            for v in range(lo, hi):
                Phi = base.copy()
                for t, (p, McSU) in enumerate(cross):
                    Gm = self.G[v, t]
                    X = McSU @ Gm
                    Phi += p * (X + X.T + Gm.T @ USU @ Gm)
                out[v] = 0.5 * (Phi + Phi.T)

        run_chunks(chunk, self.V)
        return out

    def adjoint(self, Gs):
        """Gradient of sum_v <G_v, Phi~_v(S)> in S (symmetric G_v); the modes' terms run in
        chunks on threads and are added in the order of the modes."""
        N = self.N
        Gsum = Gs.sum(axis=0)
        grad = self.W @ Gsum[:N, :N] @ self.W.T - Gsum[:N, :N]
        T = len(self.p)
        k = self.U.shape[1]
        terms = np.empty((T, 2, N, N))

        def chunk(lo, hi):
            for t in range(lo, hi):
                p = self.p[t]
                Mc = self.Mc[t]
                terms[t, 0] = p * Mc @ Gsum @ Mc.T
                A1 = np.zeros((N + self.nw, k))
                A2 = np.zeros((k, k))
                for v in range(self.V):
                    Gm = self.G[v, t]
                    A1 += Gs[v] @ Gm.T
                    A2 += Gm @ Gs[v] @ Gm.T
                X = Mc @ A1 @ self.U.T
                terms[t, 1] = p * (X + X.T + self.U @ A2 @ self.U.T)

        run_chunks(chunk, T)
        for t in range(T):
            grad += terms[t, 0]
            grad += terms[t, 1]
        return 0.5 * (grad + grad.T)


def _eigh(Phis):
    """np.linalg.eigh of a stack, in chunks on threads (each matrix on its own: serial numbers)."""
    lam = np.empty(Phis.shape[:2])
    vec = np.empty(Phis.shape)

    def chunk(lo, hi):
        lam[lo:hi], vec[lo:hi] = np.linalg.eigh(Phis[lo:hi])

    run_chunks(chunk, Phis.shape[0])
    return lam, vec


def _hinge_weights(vec, h1):
    """sum_j 2 (lambda_j + target)_+ u_j u_j^T per vertex (batched products, in chunks)."""
    Gs = np.empty(vec.shape)

    def chunk(lo, hi):
        v = vec[lo:hi]
        np.matmul(v * (2 * h1[lo:hi])[:, None, :], np.swapaxes(v, 1, 2), out=Gs[lo:hi])

    run_chunks(chunk, vec.shape[0])
    return Gs


def first_order_common_P(loop: LiftedLoop, rho: float, P0, target: float = 1e-4,
                         max_eval: int = 600, progress=None, S0=None):
    """Search one P for all vertices at level rho by a first-order method on the eigenvalues.

    In the scaled coordinates of :class:`_ScaledFamily` (start S = I, i.e. P = P0), L-BFGS
    minimizes f(S) = sum_{v, j} max(0, lambda_j(Phi~_v(S)) + target)^2
    + sum_j max(0, target - lambda_j(S))^2 (f = 0: every vertex matrix <= -target I and
    S >= target I); the gradient is the adjoint of S -> Phi~_v(S) at
    sum_j 2 (lambda_j + target)_+ u_j u_j^T.

    Returns
    -------
    dict with 'P' (original coordinates, or None), 'S', 'max_scaled_eigenvalue', 'evaluations'.
    """
    fam = _ScaledFamily(loop, rho, P0)
    N = fam.N
    S = np.eye(N) if S0 is None else S0
    n_eval = [0]
    # minutes of L-BFGS: a count, rate and estimate on a terminal (silent elsewhere)
    meter = Progress(int(max_eval), f"common-P search at rho={rho:.5g}", unit="evaluations",
                     delay=10.0)
    best = {"S": S, "val": np.inf}

    class Done(Exception):
        pass

    def fun(x):
        S = x.reshape(N, N)
        S = 0.5 * (S + S.T)
        n_eval[0] += 1
        meter.update(1)
        Phis = fam.matrices(S)
        lam, vec = _eigh(Phis)
        ls, vs = np.linalg.eigh(S)
        if ls[0] > 0 and lam.max() < best["val"]:
            best["val"], best["S"] = float(lam.max()), S.copy()
        if ls[0] >= target and lam.max() <= -target:
            raise Done
        h1 = np.maximum(lam + target, 0.0)
        h2 = np.maximum(target - ls, 0.0)
        f = float(np.sum(h1 ** 2) + np.sum(h2 ** 2))
        Gs = _hinge_weights(vec, h1)
        grad = fam.adjoint(Gs) - (vs * (2 * h2)) @ vs.T
        return f, grad.ravel()

    try:
        minimize(fun, S.ravel(), jac=True, method="L-BFGS-B",
                 options={"maxiter": max_eval, "maxfun": max_eval, "maxcor": 50,
                          "gtol": 1e-20, "ftol": 1e-20})
    except Done:
        pass
    finally:
        meter.close()
    if progress:
        progress(f"first-order common P at rho={rho:.5g}: max scaled eigenvalue "
                 f"{best['val']:.3e} after {n_eval[0]} evaluations")
    ok = best["val"] <= -0.5 * target
    P = fam.R @ best["S"] @ fam.R if ok else None
    return {"P": None if P is None else 0.5 * (P + P.T), "S": best["S"],
            "max_scaled_eigenvalue": best["val"], "evaluations": n_eval[0]}


def select_vertices(loop: LiftedLoop, index, other: LiftedLoop | None = None,
                    other_index=None) -> LiftedLoop:
    """A LiftedLoop of some vertices of ``loop`` (and, appended, some of ``other``)."""
    index = np.asarray(index, dtype=int)
    A, B, verts = loop.A[index], loop.B[index], np.asarray(loop.vertices)[index]
    if other is not None and other_index is not None and len(other_index):
        oi = np.asarray(other_index, dtype=int)
        A = np.concatenate([A, other.A[oi]])
        B = np.concatenate([B, other.B[oi]])
        verts = np.concatenate([verts, np.asarray(other.vertices)[oi]])
    return dataclasses.replace(loop, A=A, B=B, vertices=verts)


def active_set_common_P(loop: LiftedLoop, blend: BlendedLoops, plant_grades, observer_grades,
                        rho: float, P0, relative_margin: float = 1e-10, max_eval: int = 1500,
                        rounds: int = 6, add_per_round: int = 24, progress=None,
                        S0=None) -> dict:
    """One P for the vertices of ``loop`` and the blended (mismatch) vertices of ``blend``.

    :func:`first_order_common_P` runs on ``loop`` plus an active set of the blended vertices;
    after each search every blended vertex is judged by :func:`verify_blends` (double
    precision) and the ``add_per_round`` worst failures join the active set (the search
    restarts from its last S). Stops when all are proven, after ``rounds``, or when a search
    fails.

    Returns
    -------
    dict
        'P' (or None), 'extra_check' (VerifiedCheck of the blended vertices at the last P),
        'active' (their indices searched on), 'evaluations', 'history'.
    """
    g = np.asarray(plant_grades, dtype=float)
    gh = np.asarray(observer_grades, dtype=float)
    active = np.zeros(0, dtype=int)
    P, chk = None, None
    history, n_eval = [], 0
    for rnd in range(rounds):
        if active.size:
            extra, _, _ = blend.loop(g[active], gh[active])
            search = select_vertices(loop, np.arange(loop.n_vertices), extra,
                                     np.arange(extra.n_vertices))
        else:
            search = loop
        res = first_order_common_P(search, rho, P0, max_eval=max_eval, progress=progress, S0=S0)
        n_eval += res["evaluations"]
        S0 = res["S"]
        entry = {"round": rnd, "searched_vertices": int(search.n_vertices),
                 "max_scaled_eigenvalue": res["max_scaled_eigenvalue"],
                 "evaluations": res["evaluations"]}
        if res["P"] is None:
            entry["result"] = "search failed"
            history.append(entry)
            P = None
            break
        P = res["P"]
        chk = verify_blends(blend, g, gh, P, rho, relative_margin, precision="double")
        bad = np.flatnonzero(~chk.verified)
        entry.update(extra_failed=int(bad.size),
                     extra_worst_relative=float(chk.equilibrated_relative.max()))
        history.append(entry)
        if progress:
            progress(f"active set round {rnd}: {search.n_vertices} vertices searched, "
                     f"{bad.size} of {g.shape[0]} mismatch vertices not proven")
        if bad.size == 0:
            break
        new = bad[np.argsort(-chk.equilibrated_relative[bad])][:add_per_round]
        active = np.union1d(active, new)
    return {"P": P, "extra_check": chk, "active": active.tolist(), "evaluations": n_eval,
            "history": history}
