"""Designs that carry Bernoulli network delays in mean square (issue 23).

* :func:`pdc_delayed_dlqr`: PDC state feedback under a Bernoulli input (downlink) delay, an
  LMI (below);
* :func:`pdc_delayed_filter`: observer gains of the whole networked loop (both links) at a
  given controller, by descent on the certificate's level (its docstring).

The plant x+ = sum_i h_i (A_i x + B_i u_a) applies u_a(k) = u(k - tau(k)), tau i.i.d. over k,
independent of the state, with the law of :func:`~qsec.ts.lifted.bernoulli_delay_modes`
(tau = 0 with probability 1 - p (+ p/(d_max+1) if d_min = 0), each tau in [d_min, d_max]
with p / (d_max - d_min + 1)); u(k) = -sum_j h_j K_j x(k) is what the controller computes
(python-control's sign) and the buffer holds, as in :func:`~qsec.ts.lifted.networked_loop`.
Lifted on the past inputs (not the past states: then the grades of one instant enter),
z = [x; u(k-1); ...; u(k-d)], d the largest tau of positive probability, N = n + m d, the
loop in mode tau is z+ = A_tau z, and the applied input u_a = U_tau z, with ::

    A_tau = F_tau + H_tau K C0,   U_tau = S_tau + E_tau K C0,   C0 = [I_n 0]

(F_tau, S_tau: plant, shift and buffer selection; H_tau, E_tau: where u(k) enters). The loop
is mean-square stable iff rho(sum_tau pi_tau A_tau (x) A_tau) < 1, and a P > 0 with ::

    P - sum_tau pi_tau (A_tau^T P A_tau + U_tau^T R U_tau) - C0^T Q C0  >=  0      (GC)

bounds E sum_k x^T Q x + u_a^T R u_a by z0^T P z0 (by x0^T P_11 x0 from a zero input history).
Synthesis (primal form with a slack, de Oliveira, Bernussou & Geromel, Syst. Control Lett.
37, 1999): with X = P^{-1} and G = [[G0, 0], [G10, G1]] (free), the LMI ::

    [ G + G^T - X   sqrt(pi_t) (A_t G)^T ...   G^T C0^T Q^1/2   sqrt(pi_t) (U_t G)^T R^1/2 ... ]
    [      .        X (one block per mode)          0                     0                 ]  >= 0
    [      .                .                       I                     0                 ]
    [      .                .                       .                     I (per mode)      ]

is affine in (X, G, W = K G0), since K C0 G = W C0, and implies (GC) (G + G^T - X <= G^T P G,
then the congruence diag(G^{-1}, I)). For rules, A_t and U_t of rule i with gain j make the
pair matrix M_ij, combined as in :mod:`qsec.ts.statefbk`; P = X^{-1} is common, so (GC) holds
along any (state-dependent) grades. At p = 0 (d = 0) G = X is feasible: it is the LMI of
:func:`~qsec.ts.statefbk.pdc_dlqr` or less conservative, and at one rule the dlqr answer.
"""

from __future__ import annotations

import control
import numpy as np

from ._lmi import LmiError, TIGHT_OPTIONS, as_square_psd, solve_lmi, sym_block
from .lifted import _channel_law, bernoulli_delay_modes, vertex_matrix
from .model import TSModel
from .statefbk import (DLQR_REGULARIZATION, _checked_model, _combine, _conditions, _gain_vars,
                       _scaling, _sqrtm_psd)

__all__ = ["pdc_delayed_dlqr", "delayed_feedback_modes", "pdc_delayed_filter"]


def _law(delay):
    p, lo, hi = _channel_law(delay, "delay")
    modes = bernoulli_delay_modes(p, lo, hi)
    return (p, lo, hi), [t for t, _ in modes], np.array([q for _, q in modes])


def _mode(A, B, tau, d):
    """(F, H, S, E) of the module docstring for one rule and one delay tau."""
    n, m = B.shape
    N = n + m * d
    F, H, S, E = np.zeros((N, N)), np.zeros((N, m)), np.zeros((m, N)), np.zeros((m, m))
    F[:n, :n] = A

    def slot(k):
        return slice(n + (k - 1) * m, n + k * m)
    if tau == 0:
        H[:n], E[:] = -B, -np.eye(m)
    else:
        F[:n, slot(tau)], S[:, slot(tau)] = B, np.eye(m)
    if d:
        H[slot(1)] = -np.eye(m)
    for k in range(1, d):
        F[slot(k + 1), slot(k)] = np.eye(m)
    return F, H, S, E


def delayed_feedback_modes(A, B, K, delay):
    """The lifted loop z+ = A_tau z of u = -K x under a Bernoulli input delay (module doc).

    Parameters
    ----------
    A : array_like (n, n)
    B : array_like (n, m)
    K : array_like (m, n)
    delay : (p, d_min, d_max)
        The law of :func:`~qsec.ts.lifted.bernoulli_delay_modes`.

    Returns
    -------
    As : ndarray (M, N, N)
        A_tau for every tau of positive probability, z = [x; u(k-1); ...; u(k-d)].
    probabilities : ndarray (M,)

    Examples
    --------
    Mean-square stability is rho(sum_t pi_t A_t (x) A_t) < 1; the delay-free LQR gain of
    x+ = 1.2 x + u loses it when half the inputs arrive 1 or 2 samples late:

    >>> import control, numpy as np
    >>> K = control.dlqr(1.2, 1.0, 10.0, 1.0)[0]
    >>> As, pi = delayed_feedback_modes([[1.2]], [[1.0]], K, (0.5, 1, 2))
    >>> As.shape, pi.round(3).tolist()
    ((3, 3, 3), [0.5, 0.25, 0.25])
    >>> S = sum(p * np.kron(a, a) for p, a in zip(pi, As))
    >>> round(float(max(abs(np.linalg.eigvals(S)))), 3)
    1.021
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    n = A.shape[0]
    B = np.asarray(B, dtype=float).reshape(n, -1)
    K = np.asarray(K, dtype=float).reshape(B.shape[1], n)
    _, taus, pi = _law(delay)
    d = max(taus)
    C0 = np.eye(n, n + B.shape[1] * d)
    As = []
    for tau in taus:
        F, H, _, _ = _mode(A, B, tau, d)
        As.append(F + H @ K @ C0)
    return np.array(As), pi


def pdc_delayed_dlqr(model: TSModel, Q, R, delay, *, common: bool = False,
                     relaxation: str = "tanaka-wang", scaling=None):
    """Guaranteed-cost PDC state feedback under a Bernoulli input delay (like ``control.dlqr``).

    Poses the slack LMI of the module docstring over the rules and the delay modes of
    ``delay``, in coordinates x = Ps^{-1/2} x~, u = R^{-1/2} u~ (Ps: ``scaling``, default the
    delay-free ``control.dlqr`` solution of the mean rule), and minimizes
    trace(Ps^{-1} P_11) + 1e-3 sum_{i<j} ||K~_i G0~ - K~_j G0~||_F^2 (the spread term of
    :func:`~qsec.ts.statefbk.pdc_dlqr`, zero at one rule or with ``common``): the bound on
    E sum_k x^T Q x + u_a^T R u_a (state and APPLIED input) averaged over x0 with
    E x0 x0^T = Ps^{-1}, from a zero input history. With Q > 0 the loop is mean-square stable
    for every (also state-dependent) blend of the rules. Solved to
    :data:`~qsec.ts._lmi.TIGHT_OPTIONS`.

    Parameters
    ----------
    model : TSModel
        Discrete-time.
    Q : array_like (n, n)
        State weight, PSD.
    R : array_like (m, m)
        Weight of the applied input, PD.
    delay : (p, d_min, d_max)
        Input (downlink) delay law, as ``networked_loop``'s ``downlink``.
    common : bool
        One gain for all rules.
    relaxation : {'tanaka-wang', 'tuan', 'none'}
    scaling : array_like (n, n), optional
        Positive definite Ps.

    Returns
    -------
    K : ndarray (r, m, n) or (1, m, n)
        u = -sum_j h_j K_j x.
    P : ndarray (N, N)
        Cost matrix of z = [x; u(k-1); ...; u(k-d)] (N = n at p = 0).
    info : LmiInfo

    Raises
    ------
    ValueError
        Continuous-time ``model``, bad Q, R or ``delay``.
    LmiError
        If the delay-aware LMI is infeasible or inaccurate (named, with the law).

    Examples
    --------
    >>> import control, numpy as np
    >>> from qsec.ts import TSModel
    >>> m = TSModel([control.ss([[1.1]], [[1.0]], [[1.0]], [[0.0]], 1.0)])
    >>> K0, _, _ = pdc_delayed_dlqr(m, [[1.0]], [[1.0]], (0.0, 0, 2))
    >>> bool(np.allclose(K0[0], control.dlqr(1.1, 1.0, 1.0, 1.0)[0], rtol=1e-6))
    True
    >>> K, P, info = pdc_delayed_dlqr(m, [[1.0]], [[1.0]], (0.3, 1, 2))
    >>> P.shape, bool(K[0, 0, 0] < K0[0, 0, 0])
    ((3, 3), True)
    """
    import cvxpy as cp
    _checked_model(model, discrete=True)
    n, m, r = model.n_states, model.n_inputs, model.n_rules
    Q = as_square_psd(Q, "Q", n)
    R = as_square_psd(R, "R", m, definite=True)
    (p, lo, hi), taus, pi = _law(delay)
    conds = _conditions(r, relaxation, common)
    A, B = model.A, model.B
    T, Ti = _scaling(scaling, n, lambda: control.dlqr(A.mean(0), B.mean(0), Q, R)[1])
    Rs = _sqrtm_psd(R)
    Rsi = np.linalg.inv(Rs)
    d, M = max(taus), len(taus)
    N = n + m * d
    modes = [[_mode(Ti @ A[i] @ T, Ti @ B[i] @ Rsi, t, d) for t in taus] for i in range(r)]
    Qh = _sqrtm_psd(T @ Q @ T)
    C0 = np.eye(n, N)
    sq = np.sqrt(pi)
    X = cp.Variable((N, N), symmetric=True)
    G0 = cp.Variable((n, n))
    Gl = cp.Variable((N - n, N)) if d else None
    Wb = cp.Variable((n, n), symmetric=True)
    Wg, Wfree = _gain_vars(cp, r, m, n, common)
    sizes = [N] * (M + 1) + [n] + [m] * M

    def slack(G0v, Glv, cvx):
        if not d:
            return G0v
        top = [G0v, np.zeros((n, N - n))]
        return cp.vstack([cp.hstack(top), Glv]) if cvx else np.vstack([np.hstack(top), Glv])

    def pair_at(Xv, Gv, Wv):
        def pair(i, j):
            KG = Wv[j] @ C0                                   # K C0 G = W C0
            blocks = {(0, 0): Gv + Gv.T - Xv, (0, M + 1): (C0 @ Gv).T @ Qh,
                      (M + 1, M + 1): np.eye(n)}
            for t, (F, H, S, E) in enumerate(modes[i]):
                blocks[(0, 1 + t)] = sq[t] * (F @ Gv + H @ KG).T
                blocks[(1 + t, 1 + t)] = Xv
                blocks[(0, M + 2 + t)] = sq[t] * (S @ Gv + E @ KG).T
                blocks[(M + 2 + t, M + 2 + t)] = np.eye(m)
            return sym_block(blocks, sizes)
        return pair

    def bound(Wbv, Xv):           # Wb >= C0 X^{-1} C0^T = P~_11
        return sym_block({(0, 0): Wbv, (0, 1): C0, (1, 1): Xv}, [n, N])

    pair = pair_at(X, slack(G0, Gl, True), Wg)
    cons = [_combine(pair, c) >> 0 for c in conds] + [bound(Wb, X) >> 0]
    Wbar = sum(Wfree) / len(Wfree)
    reg = DLQR_REGULARIZATION * len(Wfree) * sum(cp.sum_squares(w - Wbar) for w in Wfree)
    prob = cp.Problem(cp.Minimize(cp.trace(Wb) + reg), cons)

    def recheck():
        pv = pair_at(X.value, slack(G0.value, None if Gl is None else Gl.value, False),
                     [w.value for w in Wg])
        return [_combine(pv, c) for c in conds] + [bound(Wb.value, X.value)]

    kind = "common-gain" if common else f"PDC ({relaxation})"
    name = (f"{kind} delay-aware guaranteed-cost LMI ({r} rules, {len(conds)} conditions, "
            f"input delay p={p:g} in [{lo}, {hi}]: {M} modes, lifted side {N})")
    info = solve_lmi(prob, name, recheck, cone_sides=[sum(sizes)] * len(conds) + [n + N],
                     variables=N * (N + 1) // 2 + n * n + (N - n) * N + n * (n + 1) // 2
                     + m * n * len(Wfree), options=TIGHT_OPTIONS)
    Xv = 0.5 * (X.value + X.value.T)
    if np.linalg.eigvalsh(Xv)[0] <= 0:
        raise LmiError(f"{name}: X is not positive definite at the solution", info)
    K = np.stack([Rsi @ np.linalg.solve(G0.value.T, w.value.T).T @ Ti for w in Wfree])
    Dz = np.zeros((N, N))                  # z~ = Dz z: x~ = T^{-1} x, u~ = R^{1/2} u
    Dz[:n, :n] = Ti
    for k in range(d):
        Dz[n + k * m:n + (k + 1) * m, n + k * m:n + (k + 1) * m] = Rs
    P = Dz.T @ np.linalg.inv(Xv) @ Dz
    return K, 0.5 * (P + P.T), info


# ----------------------------------------------------------------------------- observer

def _innovation(sl, N, nw, C, Dw, tau2):
    """(Ix, Yw) with innovation y_r - C x-hat = Ix xi + Yw w in uplink mode tau2 (common C)."""
    p, n = C.shape
    Ix, Yw = np.zeros((p, N)), np.zeros((p, nw))
    Ix[:, sl["e"]] = C                      # -C x-hat = C e - C x
    if tau2 == 0:
        Yw[:] = Dw                          # y(k) - C x-hat = C e + Dw w
    else:
        Ix[:, sl["x"]] = -C
        Ix[:, sl["by"].start + (tau2 - 1) * p:sl["by"].start + tau2 * p] = np.eye(p)
    return Ix, Yw


def _innovations(loop, C, Dw):
    """Vertex labels (i, j) of ``loop`` and [Ix_theta, Yw_theta] of every delay mode."""
    labels = [tuple(int(a) for a in np.atleast_1d(v)) for v in loop.vertices]
    IW = [np.hstack(_innovation(loop.slices, loop.n_states, loop.n_inputs, C, Dw, t2))
          for _, t2 in loop.modes]
    return [(v[0], v[-1]) for v in labels], IW


def _level_and_gradient(loop, IW, labels, common, r, name):
    """The common-P level LMI of ``loop`` and the gradient of its optimum in the gains.

    The optimum rho*(L) of min rho s.t. Phi_v(P, rho; L) <= 0 has, where it is
    differentiable, d rho* = sum_v <Lambda_v, d Phi_v> at the optimal duals Lambda_v
    (sensitivity of a convex program); with M_theta = M0_theta - E_e L-bar_v IW_theta,
    d <Lambda, M^T P M> = -2 <E_e^T P M Lambda IW^T, d L-bar>.
    """
    import cvxpy as cp
    from dataclasses import replace
    from .certificate import _P_of, _phi, _sym_basis
    from .lyapunov import stochastic_lyapunov
    N, nw = loop.n_states, loop.n_inputs
    # coordinates xi = T xi~ with T = P0^-1/2, P0 the stochastic Lyapunov solution of the
    # vertex-mean loop (rho is invariant; in the given coordinates a loop whose states span
    # decades ends in a Clarabel error), identity where the mean loop is not mean-square stable
    Ws = [np.sqrt(loop.h) * loop.W] if np.any(loop.W) else []
    P0 = stochastic_lyapunov(loop.A.mean(axis=0), loop.probabilities,
                             np.eye(N) + loop.Cz.T @ loop.Cz, Ws)
    T, Ti = np.eye(N), np.eye(N)
    if P0 is not None:
        ev, V = np.linalg.eigh(0.5 * (P0 + P0.T))
        if ev[0] > 0:
            T, Ti = (V / np.sqrt(ev)) @ V.T, (V * np.sqrt(ev)) @ V.T
    full = loop
    loop = replace(full, A=Ti @ full.A @ T, B=Ti @ full.B, W=Ti @ full.W @ T, Cz=full.Cz @ T)
    D = _sym_basis(N)
    x, rho = cp.Variable(D.shape[1]), cp.Variable()
    P = cp.reshape(D @ x, (N, N), order="F")
    cons = [_phi(loop, v, x, rho, D) << 0 for v in range(loop.n_vertices)]
    prob = cp.Problem(cp.Minimize(rho), cons + [0.5 * (P + P.T) >> 0])

    def recheck():
        Pv = _P_of(x.value, N, D)
        return [-vertex_matrix(loop, v, Pv, float(rho.value))
                for v in range(loop.n_vertices)] + [Pv]

    info = solve_lmi(prob, name, recheck, cone_sides=(N + nw,) * loop.n_vertices + (N,),
                     variables=D.shape[1] + 1)
    Pv = Ti.T @ _P_of(x.value, N, D) @ Ti                # P = T^-T P~ T^-1
    Dc = np.eye(N + nw)                  # Phi~ = Dc^T Phi Dc, so Lambda = Dc Lambda~ Dc^T
    Dc[:N, :N] = T
    loop = full
    e = loop.slices["e"]
    grad = np.zeros((1 if common else r,) + (e.stop - e.start, IW[0].shape[0]))
    for v, (i, j) in enumerate(labels):
        Lam = Dc @ (0.5 * (cons[v].dual_value + cons[v].dual_value.T)) @ Dc.T
        g = np.zeros(grad.shape[1:])
        for k, q in enumerate(loop.probabilities):
            M = np.hstack([loop.A[v, k], loop.B[v, k]])
            g -= 2 * q * (Pv @ M @ Lam @ IW[k].T)[e]
        for o in ((0,) if common else (i, j)):
            grad[o] += g if common or i == j else 0.5 * g
    return float(rho.value), Pv, grad, info


def _scaled(law, s):
    p, lo, hi = _channel_law(law, "law")
    return (s * p, lo, hi)


def _descend_observer(loop_at, innovations, L, name, common, r, downlink, uplink, max_steps,
                     rtol):
    """Gradient descent of the common-P level in the observer gains, with continuation.

    The engine of :func:`pdc_delayed_filter` on any lifting whose error rows get
    ``-L-bar_v (Ix_theta xi + Yw_theta w)``: ``loop_at(L, downlink, uplink)`` lifts the loop,
    ``innovations(loop)`` returns the vertex labels (i, j) (L-bar_v the mean of L_i and L_j)
    and [Ix_theta, Yw_theta] per delay mode. Returns (L, gamma, P, infos) as
    :func:`pdc_delayed_filter`.
    """
    infos = []

    def descend(L, s, steps):
        """Gradient descent on rho*(L) at the laws scaled by s: (L, rho, P) of the best."""
        down, up = _scaled(downlink, s), _scaled(uplink, s)
        labels, IW = innovations(loop_at(L, down, up))
        label = f"{name}, s = {s:g}"

        def level(Lt, k):
            out = _level_and_gradient(loop_at(Lt, down, up), IW, labels, common, r,
                                      f"{label}, step {k}")
            infos.append(out[3])
            return out

        rho, P, g, _ = level(L, 0)               # raises when L does not stabilize at s
        step = 0.1 * max(np.linalg.norm(L), 1.0) / max(np.linalg.norm(g), 1e-300)
        for k in range(1, steps + 1):
            for _ in range(12):                  # backtracking (Armijo) along -g
                Lt = L - step * g
                try:
                    rt, Pt, gt, _ = level(Lt, k)
                except LmiError:
                    rt = np.inf
                if rt <= rho - 1e-4 * step * float(np.sum(g * g)):
                    break
                step *= 0.5
            else:
                break
            done = rt >= rho * (1 - rtol)
            L, rho, P, g, step = Lt, rt, Pt, gt, 2 * step
            if done:
                break
        return L, rho, P

    s_ok, s = 0.0, 1.0
    while True:
        try:
            best = descend(L, s, max_steps if s == 1.0 else 3)
        except LmiError as exc:             # not mean-square stable at s: a smaller step
            if s - s_ok < 1.0 / 256:
                raise LmiError(f"{name}: continuation stalled at s = {s_ok:g} (no gain that "
                               f"keeps the loop mean-square stable beyond it)", exc.info)
            s = 0.5 * (s_ok + s)
            continue
        L = best[0]
        if s == 1.0:
            break
        s_ok, s = s, 1.0
    L, rho, P = best
    return L, float(np.sqrt(rho)), P, tuple(infos)


def pdc_delayed_filter(model: TSModel, K, *, Bw, Dw, Cz, downlink=(0.0, 0, 0),
                       uplink=(0.0, 0, 0), noise=None, h=None, common: bool = False, L0=None,
                       max_steps: int = 20, rtol: float = 1e-4):
    """Observer gains for the networked loop with Bernoulli delays on both links (mean square).

    For the observer-based loop of :func:`~qsec.ts.lifted.networked_loop` (plant, predictor
    ``x-hat(k+1) = sum_i h_i [A_i x-hat + B_i u + L_i (y_r - C x-hat)]`` on the received,
    possibly stale, measurement y_r, PDC controller ``u = -sum_j h_j K_j x-hat`` with ``K``
    given, delays on the downlink and the uplink) the gains L_i that lower the mean-square
    H-infinity level rho of (MS-BRL) from w to z with one P for every vertex and delay mode:
    the level :func:`~qsec.ts.certificate.networked_certificate` certifies. With a stale
    measurement the innovation ``y(k - tau) - C x-hat`` is driven by the state increments, so
    the estimation error is not closed in itself: a delay-free filter does not see what its
    gain does to the loop, and can make it mean-square unstable (example below).

    The lifted loop ``xi(k+1) = A_theta(L) xi + B_theta(L) w`` is affine in L (L enters the
    rows of e through the innovation ``Ix_theta xi + Yw_theta w``), so (MS-BRL) is bilinear
    in (P, L). Its optimum rho*(L) (the certificate's common-P level LMI at fixed L, an SDP)
    is lowered by gradient descent with Armijo backtracking; the gradient comes from the
    SDP's optimal duals Lambda_v (the sensitivity of a convex program's optimum,
    d rho* = sum_v <Lambda_v, d Phi_v>), so each step costs one SDP of the certificate's
    size. (Alternating P- and L-steps, each an LMI, stalls here: at the P of a P-step no gain
    lowers rho; a block-diagonal P, which makes the problem convex, was infeasible on the
    examples of the tests where a stabilizing gain exists.) It stops when a step lowers rho
    by less than ``rtol`` (relative) or after ``max_steps`` steps. The start is ``L0``
    (default: the delay-free H-infinity filter :func:`~qsec.ts.stochsys.pdc_hinf_filter`
    from w to e). Where the loop with the start is not mean-square stable at the given laws,
    both delay probabilities are scaled by s, raised from 0 to 1 (continuation: at each s
    the gains of the last s are the start, three steps; s halved toward the last good one
    where they do not stabilize). A local method: a lower level may exist; the answer is a
    gain and the LMI level of its loop, not a proof (``networked_certificate`` proves one).

    Parameters
    ----------
    model : TSModel
        Discrete-time, D = 0, one output matrix C for all rules.
    K : array_like (r, m, n) or (1, m, n)
        Controller gains (u = -sum_j h_j K_j x-hat), e.g. of :func:`pdc_delayed_dlqr`.
    Bw, Dw, Cz : array_like
        Disturbance input (n, nw), its feedthrough to y (p, nw), and the performance output
        (nz, n) or (nz, 2 n), as :func:`~qsec.ts.lifted.networked_loop`.
    downlink, uplink : (p, d_min, d_max)
        Delay laws of the two links.
    noise, h : optional
        Multiplicative noise of the plant and its variance, as ``networked_loop``.
    common : bool
        One gain for all rules (returned with shape (1, n, p)).
    L0 : array_like (r, n, p) or (1, n, p), optional
        The start (default the delay-free H-infinity filter).
    max_steps : int
        Largest number of descent steps at the given laws.
    rtol : float
        Stop when a step lowers rho by less than this fraction.

    Returns
    -------
    L : ndarray (r, n, p) or (1, n, p)
        Observer gains.
    gamma : float
        sqrt(rho*(L)): the common-P LMI level of the loop with L at the given laws
        (``networked_certificate`` proves a level).
    P : ndarray (N, N)
        Its Lyapunov matrix of the lifted state xi (``networked_loop``'s layout).
    info : tuple of LmiInfo
        Every level SDP solved, in order (line-search trials included; names say s and the
        step).

    Raises
    ------
    ValueError
        Bad arguments (naming the argument), rule-dependent C.
    LmiError
        If the continuation stalls (no gain found that keeps the loop mean-square stable
        as the delay probabilities grow), naming the LMI, both laws and the last s.

    Examples
    --------
    x+ = 1.5 x + u + w, y = x + v with half the measurements 1 or 2 samples late: the
    Kalman predictor gain (1.49) leaves the loop mean-square unstable, the delay-aware gain
    does not:

    >>> import control, numpy as np
    >>> from qsec.ts import TSModel, networked_loop
    >>> m = TSModel([control.ss([[1.5]], [[1.0]], [[1.0]], [[0.0]], 1.0)])
    >>> K = control.dlqr(1.5, 1.0, 1.0, 1.0)[0][None]
    >>> L0 = control.dlqe(1.5, 1.0, 1.0, 1.0, 0.01)[0][None]
    >>> net = dict(Bw=[[1.0, 0.0]], Dw=[[0.0, 0.1]], Cz=[[1.0]], uplink=(0.5, 1, 2))
    >>> def radius(L):
    ...     lp = networked_loop(m, K, L, **net)
    ...     S = sum(q * np.kron(a, a) for q, a in zip(lp.probabilities, lp.A[0]))
    ...     return round(float(max(abs(np.linalg.eigvals(S)))), 3)
    >>> radius(L0)
    1.196
    >>> L, gamma, P, info = pdc_delayed_filter(m, K, **net)
    >>> bool(radius(L) < 1), all(i.ok for i in info)
    (True, True)
    """
    from .lifted import _stack, networked_loop
    from .stochsys import pdc_hinf_filter
    _checked_model(model, discrete=True)
    n, p, r = model.n_states, model.n_outputs, model.n_rules
    if np.any(model.C != model.C[:1]):
        raise ValueError("model: the delay-aware observer LMI needs one output matrix C for "
                         "all rules (the C_i differ)")
    if not (isinstance(max_steps, (int, np.integer)) and max_steps >= 1):
        raise ValueError(f"max_steps: an integer >= 1, got {max_steps!r}")
    if not (np.isfinite(rtol) and rtol >= 0):
        raise ValueError(f"rtol: finite and >= 0, got {rtol!r}")
    net = dict(Bw=Bw, Dw=Dw, Cz=Cz, downlink=downlink, uplink=uplink, noise=noise, h=h)
    loop0 = networked_loop(model, K, np.zeros((1, n, p)), **net)     # validates every argument
    C, Dw = np.asarray(model.C[0], dtype=float), np.asarray(Dw, dtype=float).reshape(p, -1)
    name = (f"delay-aware observer LMI ({r} rule{'s' if r > 1 else ''}, "
            f"{'common gain' if common else 'PDC'}, downlink {tuple(downlink)}, uplink "
            f"{tuple(uplink)}: {len(loop0.modes)} modes, lifted side {loop0.n_states})")
    if L0 is None:
        L = pdc_hinf_filter(model, Bw, Dw, np.eye(n), common=common)[0]
    else:
        L = np.array(_stack(L0, "L0", 1 if common else r, n, p))

    def loop_at(Lt, down, up):
        return networked_loop(model, K, Lt, **dict(net, downlink=down, uplink=up))

    return _descend_observer(loop_at, lambda lp: _innovations(lp, C, Dw), L, name, common, r,
                             downlink, uplink, max_steps, rtol)
