"""The lifted networked loop: an observer-based T-S loop with Bernoulli delays as one system.

A discrete T-S plant x(k+1) = A_i x + B_i u_a(k) + B_w w, y = C_i x + D_w w, an observer
x-hat(k+1) = A_i x-hat + B_i u(k) + L_i (y_r(k) - C_i x-hat) and the PDC law u(k) = -K_j x-hat
talk over two links with i.i.d. Bernoulli delays (:func:`bernoulli_delay_modes`):
u_a(k) = u(k - tau_1(k)) (downlink), y_r(k) = y(k - tau_2(k)) (uplink). In the coordinates
xi = [x, e = x - x-hat, u(k-1..k-d1M), y(k-1..k-d2M)] the loop at a vertex is ::

    xi(k+1) = A_theta xi + B_theta w + W xi dW(k),    E dW^2 = h,    z = C_z xi,

one (A_theta, B_theta) per delay mode theta = (tau_1, tau_2) of probability p_theta
(:func:`networked_loop`). A certificate is a P > 0 and a level rho with, at every vertex v, ::

    Phi_v(P, rho) = sum_theta p_theta [A_theta B_theta]^T P [A_theta B_theta]
                    + diag(h W^T P W + C_z^T C_z - P, -rho I)  <=  0,          (MS-BRL)

which gives mean-square stability and E sum_k |z(k)|^2 <= rho sum_k |w(k)|^2 from xi(0) = 0.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from qsec.ts._validate import as_matrix

__all__ = ["LiftedLoop", "vertex_matrix", "bernoulli_delay_modes", "networked_loop"]


@dataclass(frozen=True, eq=False)
class LiftedLoop:
    """The lifted linear closed loop at a set of vertices (any lifting fills it).

    Attributes
    ----------
    A : ndarray (V, T, N, N)
        A_theta at each vertex (V) and delay mode (T).
    B : ndarray (V, T, N, nw)
        B_theta at each vertex.
    W : ndarray (N, N)
        Wiener term: xi(k+1) gets W xi dW, E dW^2 = h.
    Cz : ndarray (nz, N)
        Performance output z = C_z xi.
    probabilities : ndarray (T,)
    modes : list of (tau_1, tau_2)
    vertices : ndarray (V,) or (V, k)
        Labels of the vertices (rule indices, or rows of rule indices).
    h : float
    slices : dict
        Index ranges of the blocks of xi.
    input_names : tuple
    attack_states : bool
        True: attack increments are states of xi.

    Examples
    --------
    >>> loop = LiftedLoop(A=np.full((1, 1, 1, 1), 0.5), B=np.ones((1, 1, 1, 1)),
    ...                   W=np.zeros((1, 1)), Cz=np.ones((1, 1)), probabilities=np.ones(1),
    ...                   modes=[(0, 0)], vertices=np.zeros(1, dtype=int), h=1.0)
    >>> loop.size()["lmi_side"]
    2
    """

    A: np.ndarray
    B: np.ndarray
    W: np.ndarray
    Cz: np.ndarray
    probabilities: np.ndarray
    modes: list
    vertices: np.ndarray
    h: float
    slices: dict = field(default_factory=dict)
    input_names: tuple = ()
    attack_states: bool = False

    n_states = property(lambda self: self.A.shape[-1], doc="Side N of xi.")
    n_inputs = property(lambda self: self.B.shape[-1], doc="Number nw of inputs w.")
    n_outputs = property(lambda self: self.Cz.shape[0], doc="Number nz of outputs z.")
    n_vertices = property(lambda self: self.A.shape[0], doc="Number V of vertices.")

    def mean_A(self, v: int) -> np.ndarray:
        """sum_theta p_theta A_theta at vertex v."""
        return np.einsum("t,tij->ij", self.probabilities, self.A[v])

    def mean_B(self, v: int) -> np.ndarray:
        """sum_theta p_theta B_theta at vertex v."""
        return np.einsum("t,tij->ij", self.probabilities, self.B[v])

    def size(self) -> dict:
        """Problem size: states, inputs, outputs, delay modes, vertices, LMI side, variables."""
        N = self.n_states
        return {"states": N, "inputs": self.n_inputs, "outputs": self.n_outputs,
                "delay_modes": len(self.modes), "vertices": self.n_vertices,
                "lmi_side": N + self.n_inputs, "P_variables": N * (N + 1) // 2}


def vertex_matrix(loop: LiftedLoop, v: int, P, rho: float) -> np.ndarray:
    """Phi_v(P, rho) of (MS-BRL), side N + nw, assembled explicitly.

    Parameters
    ----------
    loop : LiftedLoop
    v : int
        Vertex index.
    P : array_like (N, N)
    rho : float

    Returns
    -------
    ndarray (N + nw, N + nw)

    Examples
    --------
    >>> loop = LiftedLoop(A=np.full((1, 1, 1, 1), 0.5), B=np.ones((1, 1, 1, 1)),
    ...                   W=np.zeros((1, 1)), Cz=np.ones((1, 1)), probabilities=np.ones(1),
    ...                   modes=[(0, 0)], vertices=np.zeros(1, dtype=int), h=1.0)
    >>> vertex_matrix(loop, 0, np.eye(1), 4.0).tolist()
    [[0.25, 0.5], [0.5, -3.0]]
    """
    P = np.asarray(P, dtype=float)
    N, nw = loop.n_states, loop.n_inputs
    Phi = np.zeros((N + nw, N + nw))
    for t, p in enumerate(loop.probabilities):
        AB = np.hstack([loop.A[v, t], loop.B[v, t]]).astype(float, copy=False)
        Phi += p * AB.T @ P @ AB
    Phi[:N, :N] += loop.h * loop.W.T @ P @ loop.W + loop.Cz.T @ loop.Cz - P
    Phi[N:, N:] -= rho * np.eye(nw)
    return 0.5 * (Phi + Phi.T)


# ----------------------------------------------------------------------------- delay law

def _channel_law(law, name):
    """(p, d_min, d_max) of one link, checked."""
    try:
        p, lo, hi = law
    except (TypeError, ValueError):
        raise ValueError(f"{name}: must be (p, d_min, d_max), got {law!r}") from None
    if not (np.isfinite(p) and 0.0 <= p <= 1.0):
        raise ValueError(f"{name}: the delay probability p must lie in [0, 1], got {p!r}")
    if not all(isinstance(d, (int, np.integer)) and not isinstance(d, bool) for d in (lo, hi)) \
            or not 0 <= lo <= hi:
        raise ValueError(f"{name}: the delays must be integers 0 <= d_min <= d_max, "
                         f"got ({lo!r}, {hi!r})")
    return float(p), int(lo), int(hi)


def bernoulli_delay_modes(p, d_min, d_max) -> list:
    """The delay law of one Bernoulli network link: [(tau, probability), ...].

    With probability 1 - p the sample arrives at once (tau = 0), with probability p it is delayed
    by tau uniform in [d_min, d_max] (the paper's eqs. (4)-(5), Assumption 1); taus of
    probability 0 are dropped, sorted by tau.

    Parameters
    ----------
    p : float
        Delay probability in [0, 1].
    d_min, d_max : int
        Delay bounds in samples, 0 <= d_min <= d_max.

    Returns
    -------
    list of (int, float)

    Raises
    ------
    ValueError
        A bad probability or bounds.

    Examples
    --------
    >>> [(t, round(q, 4)) for t, q in bernoulli_delay_modes(0.3, 1, 2)]
    [(0, 0.7), (1, 0.15), (2, 0.15)]
    """
    p, lo, hi = _channel_law((p, d_min, d_max), "p, d_min, d_max")
    out = {}
    # the same float operations, in the same order, as the simulator's law
    for tau in range(lo, hi + 1):
        out[tau] = out.get(tau, 0.0) + p / (hi - lo + 1)
    out[0] = out.get(0, 0.0) + (1.0 - p)
    return [(t, q) for t, q in sorted(out.items()) if q > 0]


# ----------------------------------------------------------------------------- networked_loop

def _stack(M, name, r, rows, cols):
    """Gains ``M`` as (r, rows, cols): one per rule, or common (1 or 2-D) broadcast."""
    M = np.asarray(M, dtype=float)
    if M.ndim == 2:
        M = M[None]
    if M.ndim != 3 or M.shape[0] not in (1, r) or M.shape[1:] != (rows, cols):
        raise ValueError(f"{name}: must have shape ({r}, {rows}, {cols}) or (1, {rows}, {cols}), "
                         f"got {np.shape(M)}")
    if not np.all(np.isfinite(M)):
        raise ValueError(f"{name}: must be finite")
    return np.broadcast_to(M, (r, rows, cols))


def _layout(n, m, p, nz, d1, d2, out_state):
    """Index ranges of xi = [x, e, u lags, y lags (, z(k-1) for a feedthrough Dz)]."""
    sl, o = {}, 0
    for name, s in (("x", n), ("e", n), ("bu", m * d1), ("by", p * d2),
                    ("z", nz if out_state else 0)):
        sl[name] = slice(o, o + s)
        o += s
    return sl, o


def _block(sl, name, j, width):
    s = sl[name]
    return slice(s.start + j * width, s.start + (j + 1) * width)


def _vertex(mats, sl, N, modes, Bw, Dw, Czx, Dz):
    """(A_theta, B_theta) of every mode at one vertex, mats = (Ap, Bp, Cp, Ao, Bo, Co, L, K)."""
    Ap, Bp, Cp, Ao, Bo, Co, L, K = mats
    n, m, p, nw = Ap.shape[0], Bp.shape[1], Cp.shape[0], Bw.shape[1]
    x, e = sl["x"], sl["e"]
    d1, d2 = (sl["bu"].stop - sl["bu"].start) // m, (sl["by"].stop - sl["by"].start) // p
    Ku = np.zeros((m, N))                   # u(k) = -K x-hat = -K (x - e)
    Ku[:, x], Ku[:, e] = -K, K
    As, Bs = [], []
    for t1, t2 in modes:
        A, B = np.zeros((N, N)), np.zeros((N, nw))
        Ua = Ku if t1 == 0 else np.zeros((m, N))
        if t1 > 0:
            Ua[:, _block(sl, "bu", t1 - 1, m)] = np.eye(m)
        Yx, Yw = np.zeros((p, N)), np.zeros((p, nw))      # y_r(k) = y(k - tau_2)
        if t2 == 0:
            Yx[:, x], Yw = Cp, Dw
        else:
            Yx[:, _block(sl, "by", t2 - 1, p)] = np.eye(p)
        Ix = Yx.copy()                     # innovation y_r - C_o x-hat = y_r - C_o (x - e)
        Ix[:, x] -= Co
        Ix[:, e] += Co
        A[x, x] = Ap
        A[x] += Bp @ Ua
        B[x] = Bw
        # e(k+1) = (A_p x - A_o x-hat) + (B_p u_a - B_o u) + B_w w - L innovation
        A[e, x] += Ap - Ao
        A[e, e] += Ao
        A[e] += Bp @ Ua - Bo @ Ku - L @ Ix
        B[e] = Bw - L @ Yw
        if d1:
            A[_block(sl, "bu", 0, m)] = Ku
            for j in range(1, d1):
                A[_block(sl, "bu", j, m), _block(sl, "bu", j - 1, m)] = np.eye(m)
        if d2:
            A[_block(sl, "by", 0, p), x] = Cp
            B[_block(sl, "by", 0, p)] = Dw
            for j in range(1, d2):
                A[_block(sl, "by", j, p), _block(sl, "by", j - 1, p)] = np.eye(p)
        if Dz is not None:                 # z(k) stored: the output of the loop is z(k - 1)
            A[sl["z"], :Czx.shape[1]] = Czx
            B[sl["z"]] = Dz
        As.append(A)
        Bs.append(B)
    return np.array(As), np.array(Bs)


def networked_loop(model, K, L, *, Bw, Dw, Cz, Dz=None, downlink=(0.0, 0, 0),
                   uplink=(0.0, 0, 0), noise=None, h=None, observer_rules=None) -> LiftedLoop:
    """Lift an observer-based PDC loop of a discrete T-S model with Bernoulli delays (module doc).

    With plant, observer and controller on the same grades the loop is sum_ij h_i h_j M_ij, M_ij
    the frozen loop with (A_i, B_i, L_i) and (K_j, C_j). The vertices are the Tanaka-Wang pair
    averages M_ii and (M_ij + M_ji) / 2, i < j: every blended loop is a convex combination of them
    and (MS-BRL) is convex in the loop matrices, so a P that holds at every vertex holds at every
    (also time-varying) h. With K common and the C_i equal, M_ij = M_ii: r vertices.

    Parameters
    ----------
    model : qsec.ts.TSModel
        Discrete-time, with D = 0 (n states, m inputs, p outputs, r rules).
    K : array_like (r, m, n) or (1, m, n)
        Controller gains, u = -sum_j h_j K_j x-hat.
    L : array_like (r, n, p) or (1, n, p)
        Observer gains.
    Bw : array_like (n, nw)
        Disturbance input of the plant.
    Dw : array_like (p, nw)
        Disturbance feedthrough to y (measurement noise).
    Cz : array_like (nz, n) or (nz, 2 n)
        Performance output z = Cz x, or Cz [x; e] (e = x - x-hat).
    Dz : array_like (nz, nw), optional
        Feedthrough z += Dz w, realized as a state z(k - 1) (same energy sum).
    downlink, uplink : (p, d_min, d_max)
        Delay law of each link (:func:`bernoulli_delay_modes`).
    noise : array_like (n, n), optional
        Multiplicative (Wiener) noise: x(k+1) gets noise x dW, E dW^2 = h; default none.
    h : float, optional
        Variance of dW (default the model's dt).
    observer_rules : array_like (V, 2) of int, optional
        Frozen pairs (plant rule i, observer and controller rule o) instead of the cover above:
        a check of frozen mismatches, not a cover of blended grades.

    Returns
    -------
    LiftedLoop
        ``vertices`` rows (i, j) of the pair average, or the rows of ``observer_rules``.

    Raises
    ------
    ValueError
        A continuous-time model, a nonzero D, a wrong shape, a non-finite entry or a bad delay
        law, naming the argument.

    Examples
    --------
    >>> import control
    >>> from qsec.ts import TSModel
    >>> model = TSModel([control.ss([[0.9]], [[1.0]], [[1.0]], [[0.0]], 1.0)])
    >>> loop = networked_loop(model, [[[0.5]]], [[[0.4]]], Bw=[[1.0, 0.0]], Dw=[[0.0, 1.0]],
    ...                       Cz=[[1.0]], downlink=(0.2, 1, 2), uplink=(0.1, 1, 1))
    >>> loop.size()["states"], loop.size()["delay_modes"], loop.probabilities.round(3).tolist()
    (5, 6, [0.72, 0.08, 0.09, 0.01, 0.09, 0.01])
    """
    dt = getattr(model, "dt", None)
    if not (dt is True or (isinstance(dt, (int, float)) and not isinstance(dt, bool) and dt > 0)):
        raise ValueError("model: must be a discrete-time TSModel (use model.sample(dt))")
    A_, B_, C_, D_ = (np.asarray(getattr(model, k), dtype=float) for k in "ABCD")
    r, n, m, p = A_.shape[0], A_.shape[1], B_.shape[2], C_.shape[1]
    if np.any(D_ != 0):
        raise ValueError("model: D must be zero (no feedthrough from u to y)")
    K = _stack(K, "K", r, m, n)
    L = _stack(L, "L", r, n, p)
    Bw = as_matrix(Bw, "Bw", (n, None))
    nw = Bw.shape[1]
    Dw = as_matrix(Dw, "Dw", (p, nw))
    Cz = np.asarray(Cz, dtype=float)
    if Cz.ndim != 2 or Cz.shape[1] not in (n, 2 * n) or not np.all(np.isfinite(Cz)):
        raise ValueError(f"Cz: must be a finite matrix with {n} or {2 * n} columns, "
                         f"got {np.shape(Cz)}")
    nz = Cz.shape[0]
    Dz = None if Dz is None else as_matrix(Dz, "Dz", (nz, nw))
    Dz = None if Dz is not None and not np.any(Dz) else Dz
    p1, lo1, d1 = _channel_law(downlink, "downlink")
    p2, lo2, d2 = _channel_law(uplink, "uplink")
    h = (1.0 if dt is True else float(dt)) if h is None else float(h)
    if not (np.isfinite(h) and h > 0):
        raise ValueError(f"h: must be finite and > 0, got {h!r}")
    E = np.zeros((n, n)) if noise is None else as_matrix(noise, "noise", (n, n))
    modes1 = bernoulli_delay_modes(p1, lo1, d1)
    modes2 = bernoulli_delay_modes(p2, lo2, d2)
    modes = [(t1, t2) for t1, _ in modes1 for t2, _ in modes2]
    probs = np.array([q1 * q2 for _, q1 in modes1 for _, q2 in modes2])
    sl, N = _layout(n, m, p, nz, d1, d2, Dz is not None)

    def frozen(i, o, j):
        # plant on i, observer on o, controller and the products' C on j
        return (A_[i], B_[i], C_[j if i == o else i], A_[o], B_[o], C_[j], L[o], K[j])

    if observer_rules is None:
        pairs_needed = not (np.all(K == K[:1]) and np.all(C_ == C_[:1]))
        labels = [(i, j) for i in range(r) for j in range(i, r) if pairs_needed or i == j]
        AB = []
        for i, j in labels:
            Ai, Bi = _vertex(frozen(i, i, j), sl, N, modes, Bw, Dw, Cz, Dz)
            if i != j:
                Aj, Bj = _vertex(frozen(j, j, i), sl, N, modes, Bw, Dw, Cz, Dz)
                Ai, Bi = 0.5 * (Ai + Aj), 0.5 * (Bi + Bj)
            AB.append((Ai, Bi))
    else:
        labels = np.asarray(observer_rules)
        if labels.ndim != 2 or labels.shape[1] != 2 or labels.size == 0 \
                or not np.issubdtype(labels.dtype, np.integer) or labels.min() < 0 \
                or labels.max() >= r:
            raise ValueError(f"observer_rules: must be (V, 2) integer pairs of rules in [0, {r})")
        labels = [tuple(int(a) for a in row) for row in labels]
        AB = [_vertex(frozen(i, o, o), sl, N, modes, Bw, Dw, Cz, Dz) for i, o in labels]
    Wm = np.zeros((N, N))
    Wm[sl["x"], sl["x"]] = E
    Wm[sl["e"], sl["x"]] = E               # the observer sees no noise: e = x - x-hat gets it too
    Czl = np.zeros((nz, N))
    if Dz is None:
        Czl[:, :Cz.shape[1]] = Cz
    else:
        Czl[:, sl["z"]] = np.eye(nz)
    return LiftedLoop(A=np.array([a for a, _ in AB]), B=np.array([b for _, b in AB]), W=Wm,
                      Cz=Czl, probabilities=probs, modes=modes, vertices=np.array(labels),
                      h=h, slices=sl, input_names=tuple(f"w{k}" for k in range(nw)))
