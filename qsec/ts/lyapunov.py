"""Mean-square stability of the lifted loop: the second-moment operator and its Lyapunov equation.

For xi(k+1) = A_theta xi + W xi dW (:mod:`qsec.ts.lifted`) the second-moment operator is
L(P) = sum_t p_t A_t^T P A_t + sum_W W^T P W; the loop is mean-square stable iff
P = L(P) + Q has a solution P > 0 for Q > 0. :class:`SecondMomentOperator` splits L around
the mean mode (a Stein map, one real Schur factorization, plus a positive remainder: a regular
splitting); :func:`stochastic_lyapunov` solves the equation by the splitting's fixed point,
with a Krylov solve for slow modes.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
from scipy.linalg import lapack
from scipy.sparse.linalg import LinearOperator, gmres

from qsec.ts.parallel import run_chunks

__all__ = ["SecondMomentOperator", "stochastic_lyapunov"]


class _Stein:
    """X = a X a^T + q for a fixed Schur-stable a: bilinear map to a continuous Lyapunov
    equation, one real Schur factorization, then LAPACK ``trsyl`` per right-hand side."""

    def __init__(self, a):
        n = a.shape[0]
        I = np.eye(n)
        self.Ainv = np.linalg.inv(a + I)
        Ac = (a - I) @ self.Ainv
        self.T, self.Z = sla.schur(Ac, output="real")

    def __call__(self, q):
        Qc = -2.0 * self.Ainv @ q @ self.Ainv.T
        F = self.Z.T @ Qc @ self.Z
        Y, scale, info = lapack.dtrsyl(self.T, self.T, F, trana="N", tranb="T", isgn=1)
        if info < 0:
            raise np.linalg.LinAlgError("trsyl failed")
        X = self.Z @ (Y / scale) @ self.Z.T
        return 0.5 * (X + X.T)


class SecondMomentOperator:
    """The second-moment operator of the lifted loop and its regular splitting.

    P - L(P) = S(P) - T'(P) with the Stein map S(P) = P - A-mean^T P A-mean and the positive map
    T'(P) = sum_t p_t D_t^T P D_t + sum_W W^T P W, D_t = A_t - A-mean (exact: sum_t p_t D_t = 0).
    With A-mean Schur the loop is mean-square stable iff rho(S^{-1} T') < 1.

    Examples
    --------
    >>> import numpy as np
    >>> op = SecondMomentOperator(np.array([[[0.5]], [[1.1]]]), np.array([0.5, 0.5]))
    >>> op.is_mean_square_stable()[0], round(op.mean_radius, 3)   # E a^2 = 0.73 < 1
    (True, 0.8)
    """

    def __init__(self, As, probs, Ws=()):
        self.As = np.asarray(As, dtype=float)
        self.probs = np.asarray(probs, dtype=float)
        self.N = self.As.shape[-1]
        Am = np.einsum("t,tij->ij", self.probs, self.As)
        self.mean_radius = float(np.max(np.abs(np.linalg.eigvals(Am))))
        Ds = self.As - Am[None]
        self.rows = np.flatnonzero(np.abs(Ds).max(axis=(0, 2)) > 0)
        self.Gs = [(self.probs[t], Ds[t][self.rows]) for t in range(len(self.probs))
                   if np.any(Ds[t])]
        # the factors of positive_part stacked once: p_t G_t (so that its transposed view is
        # bitwise p_t * G_t^T, the left factor of the serial loop) and G_t
        r = self.rows.size
        self._pG = np.array([p * G for p, G in self.Gs]).reshape(len(self.Gs), r, self.N)
        self._G = np.array([G for _, G in self.Gs]).reshape(len(self.Gs), r, self.N)
        self.Wr = []
        for W in Ws:
            wr = np.flatnonzero(np.abs(W).max(axis=1) > 0)
            self.Wr.append((wr, W[wr]))
        self.stein = None
        if self.mean_radius < 1.0:
            try:
                self.stein = _Stein(Am.T)
            except (np.linalg.LinAlgError, ValueError):   # numerically singular a + I
                self.stein = None

    def positive_part(self, P):
        """T'(P), the mode terms summed in the serial order (bitwise, on any thread count)."""
        out = np.zeros((self.N, self.N))
        Pr = P[np.ix_(self.rows, self.rows)]
        pGT = np.swapaxes(self._pG, 1, 2)       # bitwise p_t * G_t^T, with its strides
        later = {}

        def chunk(lo, hi):
            if lo == 0:
                for t in range(hi):
                    np.add(out, pGT[t] @ Pr @ self._G[t], out=out)
            else:
                later[lo] = np.matmul(np.matmul(pGT[lo:hi], Pr), self._G[lo:hi])

        run_chunks(chunk, len(self.Gs))
        for lo in sorted(later):
            for term in later[lo]:
                out += term
        for wr, Wm in self.Wr:
            out += Wm.T @ P[np.ix_(wr, wr)] @ Wm
        return out

    def solve(self, Q, tol: float = 1e-12, max_iter: int = 400):
        """Solve P = L(P) + Q: (P, relative residual), or (None, inf) if that fails.

        T' sees P only on the rows R the modes and W touch, so GMRES solves for X = P[R, R] in
        X - [S^{-1} T'(X)]_RR = [S^{-1} Q]_RR, then P = S^{-1}(Q + T'(X)).
        """
        if self.stein is None:
            return None, np.inf
        N = self.N
        Q = 0.5 * (Q + Q.T)
        R = np.union1d(self.rows, np.concatenate([wr for wr, _ in self.Wr]) if self.Wr
                       else np.zeros(0, dtype=int)).astype(int)
        m = R.size
        if m == 0:
            P = self.stein(Q)
            return P, self.residual(P, Q)
        ix = np.ix_(R, R)

        def embed(X):
            P = np.zeros((N, N))
            P[ix] = 0.5 * (X + X.T)
            return P

        def matvec(x):
            X = x.reshape(m, m)
            return (X - self.stein(self.positive_part(embed(X)))[ix]).ravel()

        op = LinearOperator((m * m, m * m), matvec=matvec, dtype=float)
        rhs = self.stein(Q)[ix].ravel()
        try:
            x, info = gmres(op, rhs, rtol=tol, atol=0.0, restart=min(200, m * m),
                            maxiter=max_iter)
        except (ValueError, np.linalg.LinAlgError):
            return None, np.inf
        P = self.stein(Q + self.positive_part(embed(x.reshape(m, m))))
        res = self.residual(P, Q)
        if not np.isfinite(res):
            return None, np.inf
        return P, res

    def residual(self, P, Q):
        """|P - L(P) - Q|_F / |P|_F, with L assembled from the modes directly."""
        LP = np.zeros_like(P)
        for p, A in zip(self.probs, self.As):
            LP += p * A.T @ P @ A
        for wr, Wm in self.Wr:
            LP += Wm.T @ P[np.ix_(wr, wr)] @ Wm
        R = P - LP - Q
        return float(np.linalg.norm(R) / max(np.linalg.norm(P), 1e-300))

    def is_mean_square_stable(self, tol: float = 1e-10):
        """(stable, P or None, residual): solve P = L(P) + I and test P > 0 (Cholesky).

        For the positive operator T, (I - T)^{-1} S^{-1}(I) > 0 iff rho(T) < 1 (else the Perron
        eigenvector of the adjoint shows P cannot be >= 0).
        """
        if self.stein is None:
            return False, None, np.inf
        P, res = self.solve(np.eye(self.N), tol=min(tol, 1e-12))
        if P is None or res > tol:
            return False, P, res
        try:
            np.linalg.cholesky(P)
        except np.linalg.LinAlgError:
            return False, P, res
        return True, P, res


def stochastic_lyapunov(As, probs, Q, Ws=(), tol=1e-13, max_iter=300, krylov=True):
    """Solve P = sum_t p_t A_t^T P A_t + sum_W W^T P W + Q (mean-square stable modes).

    The fixed point P_{j+1} = S^{-1}(Q + T'(P_j)) of :class:`SecondMomentOperator`'s splitting;
    if it neither converges nor blows up in ``max_iter`` steps (a slow mode), a Krylov solve and
    :meth:`SecondMomentOperator.is_mean_square_stable` decide (``krylov=True``).

    Parameters
    ----------
    As : ndarray (T, N, N)
    probs : ndarray (T,)
    Q : ndarray (N, N)
    Ws : sequence of ndarray (N, N)
    tol : float
    max_iter : int
    krylov : bool

    Returns
    -------
    P : ndarray or None
        None when the loop is not mean-square stable or the solve does not reach ``tol``.

    Examples
    --------
    >>> import numpy as np
    >>> P = stochastic_lyapunov(np.array([[[0.5]], [[1.1]]]), np.array([0.5, 0.5]), np.eye(1))
    >>> round(float(P[0, 0]), 6)                    # 1 / (1 - 0.73)
    3.703704
    """
    op = SecondMomentOperator(As, probs, Ws)
    if op.stein is None:
        return None
    P = op.stein(Q)
    nrm0 = np.linalg.norm(P)
    for _ in range(max_iter):
        Pn = op.stein(Q + op.positive_part(P))
        diff = np.linalg.norm(Pn - P)
        P = Pn
        if not np.isfinite(diff) or np.linalg.norm(P) > 1e12 * max(nrm0, 1.0):
            return None
        if diff <= tol * np.linalg.norm(P):
            return P
    if not krylov:
        return None
    stable, _, _ = op.is_mean_square_stable()
    if not stable:
        return None
    P, res = op.solve(Q)
    return P if P is not None and res <= max(tol, 1e-11) else None
