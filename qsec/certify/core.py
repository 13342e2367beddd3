"""Mean-square H-infinity certificate of the networked observer-based loop (ours, not the paper's).

What is certified
-----------------
For fixed common gains (K1, K2, L) and one local model (A-bar_i, B-bar_i) at a time (the
"vertex" i; plant and observer use the same rule), the linear closed loop of the simulator
(see :mod:`qsec.simulate`: controller (34), downlink (5), sensor and uplink (4), plant (6)
linearized, observer (32), reference model (13)) is written in coordinates that exclude the
attack models' marginal modes (eigenvalue 1 of A_fa, A_fs, Remark 5 (ii): sum a_i = sum b_i
= 1)::

    xi = [x, X_r, e, Da, Ds, u~(k-1..k-d1M), y~(k-1..k-d2M)]

* x: plant state (12), X_r: reference-model state (12);
* e = X-bar - X-hat: estimation error of the augmented state (n-bar);
* Da = [f_a(k) - f_a(k-1), ..., f_a(k-m+1) - f_a(k-m)], Ds likewise for f_s (attack
  increments; m = max(d, d_1M, d_2M, 1)). With sum a_i = 1 they obey the stable recursion
  Df(k+1) = -sum_j (sum_{i>j} a_i) Df(k-j) + delta(k);
* u~(k) = u(k) + f_a(k): the controller output without the level of the actuator attack
  (the cancellation -f-hat_a in (33) leaves u~ a function of xi only; this needs the attack
  columns of K-bar = K1 + K2 to sum to -I on f_a's lags and to 0 on f_s's lags);
* y~(k) = C x(k) + n(k): the measurement without the sensor attack's level.

The disturbance is w = [v (12), n (6), delta_a (4), delta_s (1), r (12)] (35 entries) for the
security design; for the conventional design (no attack states, no cancellation) the attacks
themselves are disturbances, w = [v, n, f_a (4), f_s (1), r]. The performance output is
z = [Q1^{1/2} e; Q2^{1/2} (x - X_r)] with Q1, Q2 of :class:`qsec.params.WeightParams`.

With i.i.d. delay modes theta = (tau_1, tau_2) of probabilities p_theta (delay 0 with
probability 1 - delta-bar + delta-bar/(d_M - d_m + 1), each delay in [d_m, d_M] with
delta-bar/(d_M - d_m + 1); likewise for beta-bar), the lifted loop is the Markov-jump-free
stochastic system::

    xi(k+1) = A_theta xi + B_theta w + W xi dW(k),    E dW^2 = h,    z = C_z xi.

The certificate is a P > 0 and rho with, at every vertex i,

    Phi_i(P, rho) = sum_theta p_theta [A_theta B_theta]^T P [A_theta B_theta]
                    + diag(h W^T P W + C_z^T C_z - P, -rho I)  <=  -margin I,        (MS-BRL)

which gives mean-square stability and E sum_k |z(k)|^2 <= rho sum_k |w(k)|^2 from
xi(0) = 0 (V = xi^T P xi, E[V(k+1) - V(k)] + |z|^2 - rho |w|^2 <= 0). It is the mean-square
analogue of the paper's (14)/(18). Since E[A_theta^T P A_theta] is linear in P, there is no
Schur copy per delay mode.

Computation
-----------
* :func:`vertex_optimum`: the smallest rho of one vertex, by policy iteration on the
  stochastic H-infinity Riccati equation (each step one stochastic Lyapunov equation, solved
  by a fixed point around the mean mode) and bisection.
* :func:`first_order_common_P`: one P for all vertices by a first-order search on the
  eigenvalues of the vertex matrices (L-BFGS on a squared hinge), started from the Riccati
  solution of the vertex-averaged loop.
* :func:`check_certificate`: assembles Phi_i at the returned P and rho and takes its largest
  eigenvalue (and a Cholesky factorization of -Phi_i), at every vertex; its margin is relative
  to ||Phi_i||, which rho and ||P|| dominate.
* :func:`verify_certificate`: the judge. A floating-point *proof* that every Phi_i is negative
  definite with a margin relative to the norm of the assembled matrix in well-scaled
  coordinates (T = P^{-1/2} and an exact power-of-two equilibration; Sylvester's law of
  inertia keeps the signs): the rounding of the assembly and of the transformation is bounded
  entrywise (:func:`assembly_error_bound`) and Rump's Cholesky test
  (:func:`verified_positive_definite`) proves the shifted matrix positive definite for every
  perturbation of that size.
* Membership mismatch: the simulator flies the plant on h(X) and the observer on h(X-hat).
  :class:`BlendedLoops` assembles the lifted loop at any pair of memberships (it is affine in
  the plant's and, separately, the observer's local model), and
  :func:`mismatch_grade_vertices` gives the finitely many vertices that enclose every pair
  whose premise grades differ by at most delta_q; :func:`active_set_common_P` searches one P
  for the rules and those vertices.

This module never imports cvxpy or an SDP solver.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

from qsec.model.augmented import AugmentedModels, augmented_models
from qsec.gains import ObserverBasedDesign
from qsec.model.params import Setup
from qsec.model.network import delay_modes
from qsec.model.fuzzy import FuzzyBases
from qsec.model.quadrotor import sensor_attack_matrix

__all__ = ["delay_modes", "LiftedLoop", "lifted_loop", "simulate_lifted", "simulate_direct",
           "vertex_matrix", "check_certificate", "CertificateCheck", "stochastic_lyapunov",
           "riccati_policy_iteration", "vertex_optimum", "mean_system_hinf",
           "first_order_common_P", "INPUT_NAMES_SECURITY", "INPUT_NAMES_CONVENTIONAL",
           "SecondMomentOperator", "perturbation_radius", "relative_perturbation_radius",
           "distinct_rules", "equilibrator", "verified_positive_definite", "assembly_error_bound",
           "VerifiedCheck", "verify_certificate", "verify_blends", "inverse_sqrt",
           "relevant_premises", "mismatch_grade_vertices", "BlendedLoops", "select_vertices",
           "active_set_common_P"]

INPUT_NAMES_SECURITY = (tuple(f"v{i}" for i in range(12)) + tuple(f"n{i}" for i in range(6))
                        + tuple(f"delta_a{i + 1}" for i in range(4)) + ("delta_s",)
                        + tuple(f"r{i}" for i in range(12)))
INPUT_NAMES_CONVENTIONAL = (tuple(f"v{i}" for i in range(12)) + tuple(f"n{i}" for i in range(6))
                            + tuple(f"f_a{i + 1}" for i in range(4)) + ("f_s",)
                            + tuple(f"r{i}" for i in range(12)))
CHANNELS = {"v": slice(0, 12), "n": slice(12, 18), "attack": slice(18, 23), "r": slice(23, 35)}


@dataclass(frozen=True, eq=False)
class LiftedLoop:
    """The lifted linear closed loop at a set of vertices.

    Attributes
    ----------
    A : ndarray (V, T, N, N)
        A_theta at each vertex (V) and delay mode (T).
    B : ndarray (V, T, N, nw)
        B_theta at each vertex (it varies only through B-bar_i f_a in the conventional loop).
    W : ndarray (N, N)
        Wiener term: xi(k+1) gets W xi dW, E dW^2 = h.
    Cz : ndarray (nz, N)
        Performance output z = C_z xi.
    probabilities : ndarray (T,)
    modes : list of (tau_1, tau_2)
    vertices : ndarray (V,)
        Rule indices of the vertices.
    h : float
    slices : dict
        Index ranges of the blocks of xi.
    input_names : tuple
    attack_states : bool
    """

    A: np.ndarray
    B: np.ndarray
    W: np.ndarray
    Cz: np.ndarray
    probabilities: np.ndarray
    modes: list
    vertices: np.ndarray
    h: float
    slices: dict
    input_names: tuple
    attack_states: bool

    @property
    def n_states(self) -> int:
        return self.A.shape[-1]

    @property
    def n_inputs(self) -> int:
        return self.B.shape[-1]

    @property
    def n_outputs(self) -> int:
        return self.Cz.shape[0]

    @property
    def n_vertices(self) -> int:
        return self.A.shape[0]

    def mean_A(self, v: int) -> np.ndarray:
        return np.einsum("t,tij->ij", self.probabilities, self.A[v])

    def mean_B(self, v: int) -> np.ndarray:
        return np.einsum("t,tij->ij", self.probabilities, self.B[v])

    def size(self) -> dict:
        """Problem size: states, inputs, outputs, delay modes, vertices, LMI side, variables."""
        N = self.n_states
        return {"states": N, "inputs": self.n_inputs, "outputs": self.n_outputs,
                "delay_modes": len(self.modes), "vertices": self.n_vertices,
                "lmi_side": N + self.n_inputs, "P_variables": N * (N + 1) // 2}


def _common(design: ObserverBasedDesign, name):
    arr = getattr(design, name)
    if arr.shape[0] != 1:
        raise ValueError(f"design.{name}: the certificate is written for common gains (M = 1), "
                         f"got {arr.shape[0]} rules")
    return arr[0]


def lifted_loop(setup: Setup, design: ObserverBasedDesign, models: AugmentedModels | None = None,
                vertices=None, observer_rules=None) -> LiftedLoop:
    """Assemble the lifted loop (module docstring) for common gains at the given vertices.

    Parameters
    ----------
    setup : Setup
    design : ObserverBasedDesign
        Common gains (M = 1). With attack states, the attack columns of K-bar = K1 + K2
        must sum to -I over the lags of f_a and to 0 over the lags of f_s (the level of the
        actuator attack is cancelled, the sensor attack's level is not fed back).
    models : AugmentedModels, optional
        Default ``augmented_models(setup, design.attack_states, 'fuzzy')``.
    vertices : sequence of int, optional
        Rules to assemble; default all.
    observer_rules : sequence of int, optional
        The rule j of the observer's model at each vertex (default: the plant's rule i).
        With j != i the plant runs on (A_i, B_i) and the observer (32) predicts with
        (A-bar_j, B-bar_j): the estimation error gains the mismatch term
        (A_i - A_j) x + (B_i - B_j)(u_p + f_a) on its plant rows. The pairs (i, j) are the
        vertices of the double sum sum_i sum_j h_i(X) h_j(X-hat): a P that certifies every
        pair covers plant memberships from X and observer memberships from X-hat.

    Returns
    -------
    LiftedLoop

    Raises
    ------
    ValueError
        Per-rule gains, a lag mismatch, or attack columns that do not cancel the level.
    """
    if models is None:
        models = augmented_models(setup, attack_states=design.attack_states, rules="fuzzy")
    if models.attack_states != design.attack_states:
        raise ValueError("models.attack_states: must match design.attack_states")
    if design.attack_states and design.lag != setup.lag:
        raise ValueError(f"design.lag: design has d = {design.lag}, setup has d = {setup.lag}")
    if design.n_states != models.n_states:
        raise ValueError(f"design.L: n = {design.n_states} does not match the models' "
                         f"{models.n_states}")
    Kbar = _common(design, "K1") + _common(design, "K2")
    K2 = _common(design, "K2")
    Lg = _common(design, "L")
    vertices = np.arange(models.n_rules) if vertices is None else np.asarray(vertices, dtype=int)
    if vertices.size == 0 or vertices.min() < 0 or vertices.max() >= models.n_rules:
        raise ValueError(f"vertices: rule indices must lie in [0, {models.n_rules})")
    obs_rules = vertices if observer_rules is None else np.asarray(observer_rules, dtype=int)
    if obs_rules.shape != vertices.shape:
        raise ValueError("observer_rules: must have one rule per vertex")
    if obs_rules.min() < 0 or obs_rules.max() >= models.n_rules:
        raise ValueError(f"observer_rules: rule indices must lie in [0, {models.n_rules})")
    h = setup.h
    d = setup.lag
    dM1 = setup.network.downlink_delay_bounds[1]
    dM2 = setup.network.uplink_delay_bounds[1]
    sec = design.attack_states
    nb = models.n_states
    m = max(d, dM1, dM2, 1) if sec else 0
    sizes = [("x", 12), ("xr", 12), ("e", nb), ("Da", 4 * m), ("Ds", m),
             ("bu", 4 * dM1), ("by", 6 * dM2)]
    sl, o = {}, 0
    for name, s in sizes:
        sl[name] = slice(o, o + s)
        o += s
    N = o
    nw = 35
    wv, wn, wa, ws, wr = slice(0, 12), slice(12, 18), slice(18, 22), slice(22, 23), slice(23, 35)
    Cmat = models.C[0][:, :12]
    Dmat = models.C[0][:, models.sensor_attack][:, :1] if sec else None
    Ar = np.array(setup.reference.reference_model_matrix)
    q1, q2 = _weights(setup, nb)

    def idx(name, j, width):
        s = sl[name]
        return slice(s.start + j * width, s.start + (j + 1) * width)

    # u~(k) = Ku xi : controller output without the level of f_a
    Ku = np.zeros((4, N))
    Kx = Kbar[:, :12]
    Ku[:, sl["x"]] = Kx
    Ku[:, sl["xr"]] = -K2[:, :12]
    Ku[:, sl["e"]] = -Kbar
    if sec:
        na = 4 * (d + 1)
        KFa = Kbar[:, 12:12 + na]
        KFs = Kbar[:, 12 + na:]
        lev_a = sum(KFa[:, 4 * l:4 * (l + 1)] for l in range(d + 1))
        lev_s = KFs.sum(axis=1)
        if not np.allclose(lev_a, -np.eye(4), atol=1e-9):
            raise ValueError("design.K1: the actuator-attack columns of K1 + K2 must sum to -I over "
                             "the lags (cancellation of f-hat_a, form (33)); got sum "
                             f"{np.round(lev_a, 6).tolist()}")
        if not np.allclose(lev_s, 0.0, atol=1e-9):
            raise ValueError("design.K1: the sensor-attack columns of K1 + K2 must sum to 0 over the "
                             "lags (the level of f_s is not fed back)")
        # F_a lag l = f(k) - sum_{j<l} Da_j
        for l in range(d + 1):
            for j in range(l):
                Ku[:, idx("Da", j, 4)] -= KFa[:, 4 * l:4 * (l + 1)]
                Ku[:, idx("Ds", j, 1)] -= KFs[:, l:l + 1]
    # u~(k - tau) as a map from xi
    def u_delayed(tau):
        if tau == 0:
            return Ku
        M = np.zeros((4, N))
        M[:, idx("bu", tau - 1, 4)] = np.eye(4)
        return M

    def y_delayed(tau):
        """y~(k - tau) - y~(k) as maps (xi part, w part)."""
        Mx = np.zeros((6, N))
        Mw = np.zeros((6, nw))
        if tau == 0:
            return Mx, Mw
        Mx[:, idx("by", tau - 1, 6)] = np.eye(6)
        Mx[:, sl["x"]] -= Cmat
        Mw[:, wn] -= np.eye(6)
        if not sec:
            Mw[:, ws] -= sensor_attack_matrix(setup.attacks)
        return Mx, Mw

    def sum_incr(name, tau, width):
        M = np.zeros((width, N))
        for j in range(tau):
            M[:, idx(name, j, width)] += np.eye(width)
        return M

    modes = delay_modes(setup)
    T = len(modes)
    V = vertices.size
    Aout = np.zeros((V, T, N, N))
    Bout = np.zeros((V, T, N, nw))
    probs = np.array([p for _, _, p in modes])
    # attack-increment recursion coefficients
    cA = np.asarray(setup.attacks.actuator_coefficients)
    cS = np.asarray(setup.attacks.sensor_coefficients)
    for t, (t1, t2, _) in enumerate(modes):
        B = np.zeros((N, nw))
        # plant input s(k) = u_p + f_a = u~(k - tau1) + sum_{j<tau1} Da_j   (security)
        #               s(k) = u(k - tau1) + f_a(k)                         (conventional)
        S_x = u_delayed(t1).copy()
        S_w = np.zeros((4, nw))
        if sec:
            S_x += sum_incr("Da", t1, 4)
        else:
            S_w[:, wa] = np.eye(4)
        # u_p - u
        D_x = u_delayed(t1) - Ku
        D_w = np.zeros((4, nw))
        if sec:
            D_x += sum_incr("Da", t1, 4)
        # innovation y_p - C-bar X-hat = y~(k-tau2) - y~(k) + D(f_s(k-tau2) - f_s(k)) + C-bar e + n
        Yx, Yw = y_delayed(t2)
        I_x = Yx.copy()
        I_w = Yw.copy()
        I_x[:, sl["e"]] += models.C[0]
        I_w[:, wn] += np.eye(6)
        if sec:
            I_x -= Dmat @ sum_incr("Ds", t2, 1)
        else:
            Dc = sensor_attack_matrix(setup.attacks)
            # conventional: y~ includes D f_s (f_s is an input), innovation gets D f_s(k)
            I_w[:, ws] += Dc
        B[sl["xr"], wr] = np.eye(12) - Ar
        if sec:
            # attack increments
            B[idx("Da", 0, 4), wa] = np.eye(4)
            B[idx("Ds", 0, 1), ws] = 1.0
        # buffers: u~(k) and y~(k) = C x + n (+ D f_s for the conventional loop)
        if dM2 > 0:
            B[idx("by", 0, 6), wn] = np.eye(6)
            if not sec:
                B[idx("by", 0, 6), ws] = sensor_attack_matrix(setup.attacks)
        for v_i, (rule, orule) in enumerate(zip(vertices, obs_rules)):
            Ad = models.A[rule][:12, :12]
            Bd = models.B[rule][:12]
            Ab = models.A[orule]
            Bb = models.B[orule]
            A = np.zeros((N, N))
            Bv = B.copy()
            A[sl["x"], sl["x"]] += Ad
            A[sl["x"]] += Bd @ S_x
            Bv[sl["x"]] += Bd @ S_w
            Bv[sl["x"], wv] += h * np.eye(12)
            A[sl["xr"], sl["xr"]] = Ar
            # e(k+1) = A-bar e + B-bar (u_p - u) + G-bar w - L innov   (+ B f_a for conventional)
            A[sl["e"], sl["e"]] += Ab
            A[sl["e"]] += Bb @ D_x - Lg @ I_x
            Bv[sl["e"]] += Bb @ D_w - Lg @ I_w
            Bv[sl["e"], wv] += models.G[:, wv]
            if orule != rule:
                # plant on rule i, observer on rule j: (A_i - A_j) x + (B_i - B_j)(u_p + f_a)
                e_x = slice(sl["e"].start, sl["e"].start + 12)
                dB = Bd - models.B[orule][:12]
                A[e_x, sl["x"]] += Ad - models.A[orule][:12, :12]
                A[e_x] += dB @ S_x
                Bv[e_x] += dB @ S_w
            if sec:
                Bv[sl["e"], wa] += models.G[:, wa]
                Bv[sl["e"], ws] += models.G[:, ws]
            else:
                Bv[sl["e"], wa] += Bb
            if sec:
                for j in range(m):
                    if j < d:
                        A[idx("Da", 0, 4), idx("Da", j, 4)] = -cA[j + 1:].sum() * np.eye(4)
                        A[idx("Ds", 0, 1), idx("Ds", j, 1)] = -cS[j + 1:].sum()
                for j in range(1, m):
                    A[idx("Da", j, 4), idx("Da", j - 1, 4)] = np.eye(4)
                    A[idx("Ds", j, 1), idx("Ds", j - 1, 1)] = 1.0
            if dM1 > 0:
                A[idx("bu", 0, 4)] = Ku
                for j in range(1, dM1):
                    A[idx("bu", j, 4), idx("bu", j - 1, 4)] = np.eye(4)
            if dM2 > 0:
                A[idx("by", 0, 6), sl["x"]] = Cmat
                for j in range(1, dM2):
                    A[idx("by", j, 6), idx("by", j - 1, 6)] = np.eye(6)
            Aout[v_i, t] = A
            Bout[v_i, t] = Bv
    Wm = np.zeros((N, N))
    E = models.E[:12, :12]
    Wm[sl["x"], sl["x"]] = E
    Wm[sl["e"].start:sl["e"].start + 12, sl["x"]] = E
    Cz = np.zeros((nb + 12, N))
    Cz[:nb, sl["e"]] = np.diag(np.sqrt(q1))
    Cz[nb:, sl["x"]] = np.diag(np.sqrt(q2))
    Cz[nb:, sl["xr"]] = -np.diag(np.sqrt(q2))
    names = INPUT_NAMES_SECURITY if sec else INPUT_NAMES_CONVENTIONAL
    return LiftedLoop(A=Aout, B=Bout, W=Wm, Cz=Cz, probabilities=probs,
                      modes=[(a, b) for a, b, _ in modes], vertices=vertices, h=h, slices=sl,
                      input_names=names, attack_states=sec)


def _weights(setup: Setup, nb: int):
    """Q1 (n-bar) and Q2 (12) diagonals (:meth:`qsec.params.WeightParams.estimation_diagonal`)."""
    return setup.weights.estimation_diagonal(nb), setup.weights.tracking_diagonal()


# ----------------------------------------------------------------------------- simulation

def simulate_lifted(loop: LiftedLoop, vertex: int, w, modes, dW):
    """Simulate the lifted loop from xi(0) = 0: returns z (steps, nz) and xi (steps+1, N)."""
    steps = w.shape[0]
    xi = np.zeros((steps + 1, loop.n_states))
    for k in range(steps):
        t = modes[k]
        xi[k + 1] = loop.A[vertex, t] @ xi[k] + loop.B[vertex, t] @ w[k] + loop.W @ xi[k] * dW[k]
    return xi @ loop.Cz.T, xi


def simulate_direct(setup: Setup, design: ObserverBasedDesign, models: AugmentedModels, rule: int,
                    w, taus, dW, observer_rule: int | None = None):
    """Direct linear simulation of the delayed, attacked loop in the original coordinates.

    X-bar(k+1) = A-bar X-bar + B-bar u_p + G-bar v-bar + E-bar X-bar dW (attack states driven
    by delta_a, delta_s) -- or, for the conventional design, x(k+1) = A x + B (u_p + f_a) + h v
    and y = C x + n + D f_s -- with u = K-bar X-hat - K2 X_r, u_p = u(k - tau_1),
    y_p = y(k - tau_2) (zero history), observer (32), reference model (13). All from zero.

    Parameters
    ----------
    w : ndarray (steps, 35)
        Disturbance in the loop's input order.
    taus : ndarray (steps, 2) of int
        (tau_1, tau_2) per step.
    dW : ndarray (steps,)
    observer_rule : int, optional
        The observer's model rule (default ``rule``: plant and observer on the same model).

    Returns
    -------
    z : ndarray (steps + 1, nz)
    """
    Kbar = design.K_total[0]
    K2 = design.K2[0]
    L = design.L[0]
    A, B, C, G, E = models.A[rule], models.B[rule], models.C[rule], models.G, models.E
    orule = rule if observer_rule is None else int(observer_rule)
    Ao, Bo = models.A[orule], models.B[orule]
    Ar = np.array(setup.reference.reference_model_matrix)
    sec = design.attack_states
    nb = models.n_states
    q1, q2 = _weights(setup, nb)
    steps = w.shape[0]
    Dm = sensor_attack_matrix(setup.attacks)
    if sec:
        X = np.zeros(nb)
    else:
        X = np.zeros(12)
    Xh = np.zeros(nb)
    xr = np.zeros(12)
    hist_u, hist_y = [], []
    zs = []
    for k in range(steps):
        wk = w[k]
        v, n, fa_or_da, fs_or_ds, r = wk[:12], wk[12:18], wk[18:22], wk[22:23], wk[23:]
        e = X - Xh if sec else X[:12] - Xh
        zs.append(np.concatenate([np.sqrt(q1) * e, np.sqrt(q2) * (X[:12] - xr)]))
        u = Kbar @ Xh - K2[:, :12] @ xr
        hist_u.append(u)
        t1, t2 = taus[k]
        up = hist_u[k - t1] if k - t1 >= 0 else np.zeros(4)
        if sec:
            y = C @ X + n
        else:
            y = C @ X + n + Dm @ fs_or_ds
        hist_y.append(y)
        yp = hist_y[k - t2] if k - t2 >= 0 else np.zeros(6)
        if sec:
            vbar = np.concatenate([v, n, fa_or_da, fs_or_ds])
            Xn = A @ X + B @ up + G @ vbar + (E @ X) * dW[k]
        else:
            Xn = A @ X + B @ (up + fa_or_da) + setup.h * v + (E @ X) * dW[k]
        Xhn = Ao @ Xh + Bo @ u + L @ (yp - C @ Xh)
        xr = Ar @ xr + (np.eye(12) - Ar) @ r
        X, Xh = Xn, Xhn
    e = X - Xh if sec else X[:12] - Xh
    zs.append(np.concatenate([np.sqrt(q1) * e, np.sqrt(q2) * (X[:12] - xr)]))
    return np.array(zs)


# ----------------------------------------------------------------------------- the LMI

def vertex_matrix(loop: LiftedLoop, v: int, P, rho: float) -> np.ndarray:
    """Phi_v(P, rho) of (MS-BRL), side N + nw, assembled explicitly."""
    P = np.asarray(P, dtype=float)
    N, nw = loop.n_states, loop.n_inputs
    Phi = np.zeros((N + nw, N + nw))
    for t, p in enumerate(loop.probabilities):
        AB = np.hstack([loop.A[v, t], loop.B[v, t]]).astype(float, copy=False)
        Phi += p * AB.T @ P @ AB
    Phi[:N, :N] += loop.h * loop.W.T @ P @ loop.W + loop.Cz.T @ loop.Cz - P
    Phi[N:, N:] -= rho * np.eye(nw)
    return 0.5 * (Phi + Phi.T)


@dataclass
class CertificateCheck:
    """Result of the independent eigenvalue re-check of (MS-BRL) at every vertex.

    Attributes
    ----------
    max_eigenvalues : ndarray (V,)
        Largest eigenvalue of Phi_v at the given P, rho.
    relative : ndarray (V,)
        The same divided by max(||P||_2, rho).
    relative_to_norm : ndarray (V,)
        The same divided by ||Phi_v||_2 (the margin relative to the assembled matrix).
    cholesky_ok : ndarray of bool (V,)
        Whether -Phi_v - margin I has a Cholesky factor.
    min_eig_P : float
    margin : float
        Required margin: passed iff max_eigenvalues <= -margin everywhere and P > 0.
    passed : bool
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

    def worst(self) -> float:
        return float(np.max(self.max_eigenvalues))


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
        Margin relative to the assembled matrix: margin_v = max(margin,
        relative_margin * ||Phi_v||_2).

    Returns
    -------
    CertificateCheck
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
            chol[v] = False
    passed = bool(eP[0] > 0 and np.all(lam <= -need) and np.all(chol))
    return CertificateCheck(max_eigenvalues=lam, relative=lam / scale, cholesky_ok=chol,
                            min_eig_P=float(eP[0]), margin=float(margin), passed=passed,
                            rho=float(rho), relative_to_norm=lam / norms,
                            relative_margin=float(relative_margin))


def perturbation_radius(loop: LiftedLoop, P, rho: float) -> dict:
    """Largest normwise perturbation of P that a certificate provably survives.

    Phi_v is affine in P: Phi_v(P + D) = Phi_v(P) + L_v(D) with
    ||L_v(D)||_2 <= c_v ||D||_2, c_v = sum_t p_t ||[A_t B_t]||_2^2 + h ||W||_2^2 + 1. So every
    symmetric D with ||D||_2 < r = min(min_v (-lambda_max(Phi_v)) / c_v, lambda_min(P)) keeps
    P + D > 0 and every Phi_v(P + D) < 0 (a sufficient, rigorous bound: r is not the largest
    such radius, only one that is guaranteed).

    Returns
    -------
    dict
        'radius' (absolute, spectral norm), 'relative' (radius / ||P||_2), 'limited_by'
        ('vertex v' or 'P > 0'), 'cond_P'.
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

    In the coordinates xi = P^{-1/2} xi~, w = sqrt(rho) w~ the certificate is P~ = I and
    Phi~_v(I + D) = Phi~_v(I) + L~_v(D) with ||L~_v(D)|| <= c_v ||D||,
    c_v = sum_t p_t ||P^{1/2} [A_t T, B_t / sqrt(rho)]||^2 + h ||P^{1/2} W T||^2 + 1. Every
    symmetric Delta-P with -r P <= Delta-P <= r P keeps every Phi_v negative definite for
    r = min(1, min_v (-lambda_max(Phi~_v) - e_v) / c_v), with e_v = 2 (N + nw) u ||Phi~_v||
    allowing for the rounding of the assembly and the eigensolver (an estimate, not a proof:
    the proof of the certificate itself is :func:`verify_certificate`). The normwise radius in
    the original coordinates, :func:`perturbation_radius`, is tiny when P is ill-conditioned.

    Returns
    -------
    dict
        'relative_to_P' (r), 'limited_by'.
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
    """Indices (into loop.vertices) of the distinct vertex matrices, and the map rule -> index.

    Rules whose lifted matrices are bitwise equal (z2 enters the model only through linear
    drag: 16 distinct of 32) need to be certified once.
    """
    keys, first, mapping = {}, [], []
    for v in range(loop.n_vertices):
        k = loop.A[v].tobytes() + loop.B[v].tobytes()
        if k not in keys:
            keys[k] = len(first)
            first.append(v)
        mapping.append(keys[k])
    return first, mapping


# ----------------------------------------------------------------------------- Riccati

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
        from scipy.linalg import lapack
        Qc = -2.0 * self.Ainv @ q @ self.Ainv.T
        F = self.Z.T @ Qc @ self.Z
        Y, scale, info = lapack.dtrsyl(self.T, self.T, F, trana="N", tranb="T", isgn=1)
        if info < 0:
            raise np.linalg.LinAlgError("trsyl failed")
        X = self.Z @ (Y / scale) @ self.Z.T
        return 0.5 * (X + X.T)


class SecondMomentOperator:
    """The second-moment operator of the lifted loop and its regular splitting.

    L(P) = sum_t p_t A_t^T P A_t + sum_W W^T P W is split around the mean mode A-mean:
    P - L(P) = S(P) - T'(P) with the Stein map S(P) = P - A-mean^T P A-mean and the positive
    map T'(P) = sum_t p_t D_t^T P D_t + sum_W W^T P W (D_t = A_t - A-mean, exact since
    sum_t p_t D_t = 0). With A-mean Schur, T = S^{-1} T' is a positive operator and the loop is
    mean-square stable iff its spectral radius is below 1 (regular splitting).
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
        """T'(P) = sum_t p_t D_t^T P D_t + sum_W W^T P W."""
        out = np.zeros((self.N, self.N))
        Pr = P[np.ix_(self.rows, self.rows)]
        for p, G in self.Gs:
            out += p * G.T @ Pr @ G
        for wr, Wm in self.Wr:
            out += Wm.T @ P[np.ix_(wr, wr)] @ Wm
        return out

    def solve(self, Q, tol: float = 1e-12, max_iter: int = 400):
        """P with P = L(P) + Q by a Krylov solve on the rows the modes and W touch.

        T'(P) depends on P only through its block on the rows R that vary between modes or
        carry W (self.rows and the W rows), so with X = P[R, R] the equation reduces to
        X - [S^{-1} T'(X)]_RR = [S^{-1} Q]_RR (|R|^2 unknowns instead of N^2), solved by
        restarted GMRES; then P = S^{-1}(Q + T'(X)).

        Returns
        -------
        (P, relative_residual) or (None, inf) when the mean mode is not Schur or GMRES fails.
        The residual is that of the original equation, |P - L(P) - Q| / |P|.
        """
        from scipy.sparse.linalg import LinearOperator, gmres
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
        """|P - L(P) - Q|_F / |P|_F, with L assembled directly from the modes (not the splitting)."""
        LP = np.zeros_like(P)
        for p, A in zip(self.probs, self.As):
            LP += p * A.T @ P @ A
        for wr, Wm in self.Wr:
            LP += Wm.T @ P[np.ix_(wr, wr)] @ Wm
        R = P - LP - Q
        return float(np.linalg.norm(R) / max(np.linalg.norm(P), 1e-300))

    def is_mean_square_stable(self, tol: float = 1e-10):
        """Decide mean-square stability: solve P = L(P) + I and test P > 0 (Cholesky).

        For the positive operator T, (I - T)^{-1} S^{-1}(I) is positive definite iff the
        spectral radius of T is below 1 (if it is >= 1, the Perron eigenvector Y >= 0 of the
        adjoint gives <Y, (I - T) P> <= 0 < <Y, S^{-1}(I)>, so P cannot be >= 0).

        Returns
        -------
        (bool, P or None, relative residual)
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

    First the fixed point of the regular splitting around the mean mode (P_{j+1} =
    S^{-1}(Q + T'(P_j)), see :class:`SecondMomentOperator`): cheap, and its convergence
    proves mean-square stability. When it has neither converged nor blown up after
    ``max_iter`` steps (a slow mode: spectral radius of T near 1), a Krylov solve (GMRES)
    and the positive-definiteness test of :meth:`SecondMomentOperator.is_mean_square_stable`
    decide (``krylov=True``); before, such loops were reported 'not stable' wrongly.

    Returns
    -------
    P : ndarray or None
        None when the loop is not mean-square stable (the iterate blows up, or the decision
        says so) or the solve does not reach ``tol``.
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

    A lower bound on any mean-square rho at vertex v (E|z|^2 >= |E z|^2, and E xi follows
    the mean system for deterministic w). A frequency grid gives a valid lower bound.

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
        return {"rho": np.inf, "rho_infeasible": np.inf, "P": None, "lower": lb, "evaluations": 0}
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
            return {"rho": np.inf, "rho_infeasible": lo, "P": None, "lower": lb, "evaluations": n_eval}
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


# ----------------------------------------------------------------------------- common P

# ----------------------------------------------------------------------------- first-order common P

class _ScaledFamily:
    """Vertex matrices Phi_v in coordinates xi = R^{-1} xi~, w = w~ / sqrt(rho) (R = P0^{1/2}).

    Phi~_v(S) = sum_t p_t M_vt^T S M_vt + h W~^T S W~ + C~^T C~ - diag(S, I), with
    M_vt = [R A_vt R^{-1}, R B_vt / sqrt(rho)]; P = R S R and Phi_v(P, rho) = D Phi~_v D with
    D = diag(R, sqrt(rho) I), so the signs of the eigenvalues agree. The vertex spread lives in
    the rows that vary (k of them): M_vt = M_ct + U~ Gamma_vt, which makes an evaluation cheap.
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
        for v in range(self.V):
            Phi = base.copy()
            for t, (p, McSU) in enumerate(cross):
                Gm = self.G[v, t]
                X = McSU @ Gm
                Phi += p * (X + X.T + Gm.T @ USU @ Gm)
            out[v] = 0.5 * (Phi + Phi.T)
        return out

    def adjoint(self, Gs):
        """Gradient of sum_v <G_v, Phi~_v(S)> with respect to S (symmetric G_v)."""
        N = self.N
        Gsum = Gs.sum(axis=0)
        grad = self.W @ Gsum[:N, :N] @ self.W.T - Gsum[:N, :N]
        for t, p in enumerate(self.p):
            Mc = self.Mc[t]
            grad += p * Mc @ Gsum @ Mc.T
            A1 = np.zeros((N + self.nw, self.U.shape[1]))
            A2 = np.zeros((self.U.shape[1], self.U.shape[1]))
            for v in range(self.V):
                Gm = self.G[v, t]
                A1 += Gs[v] @ Gm.T
                A2 += Gm @ Gs[v] @ Gm.T
            X = Mc @ A1 @ self.U.T
            grad += p * (X + X.T + self.U @ A2 @ self.U.T)
        return 0.5 * (grad + grad.T)


def first_order_common_P(loop: LiftedLoop, rho: float, P0, target: float = 1e-4,
                         max_eval: int = 600, progress=None, S0=None):
    """Search one P for all vertices at level rho by a first-order method on the eigenvalues.

    In the scaled coordinates of :class:`_ScaledFamily` (start S = I, i.e. P = P0), minimize
    the squared hinge f(S) = sum_{v, j} max(0, lambda_j(Phi~_v(S)) + target)^2
    + sum_j max(0, target - lambda_j(S))^2 by L-BFGS; f = 0 means every vertex matrix has
    all eigenvalues <= -target and S >= target I. The gradient is the adjoint of the affine map
    S -> Phi~_v(S) applied to sum_j 2 (lambda_j + target)_+ u_j u_j^T.

    Returns
    -------
    dict with 'P' (original coordinates, or None), 'S', 'max_scaled_eigenvalue', 'evaluations'.
    """
    from scipy.optimize import minimize
    fam = _ScaledFamily(loop, rho, P0)
    N = fam.N
    S = np.eye(N) if S0 is None else S0
    n_eval = [0]
    best = {"S": S, "val": np.inf}

    class Done(Exception):
        pass

    def fun(x):
        S = x.reshape(N, N)
        S = 0.5 * (S + S.T)
        n_eval[0] += 1
        Phis = fam.matrices(S)
        lam, vec = np.linalg.eigh(Phis)
        ls, vs = np.linalg.eigh(S)
        if ls[0] > 0 and lam.max() < best["val"]:
            best["val"], best["S"] = float(lam.max()), S.copy()
        if ls[0] >= target and lam.max() <= -target:
            raise Done
        h1 = np.maximum(lam + target, 0.0)
        h2 = np.maximum(target - ls, 0.0)
        f = float(np.sum(h1 ** 2) + np.sum(h2 ** 2))
        # sum_j 2 (lambda_j + target)_+ u_j u_j^T per vertex, as one batched matrix product
        Gs = (vec * (2 * h1)[:, None, :]) @ np.swapaxes(vec, 1, 2)
        grad = fam.adjoint(Gs) - (vs * (2 * h2)) @ vs.T
        return f, grad.ravel()

    try:
        minimize(fun, S.ravel(), jac=True, method="L-BFGS-B",
                 options={"maxiter": max_eval, "maxfun": max_eval, "maxcor": 50,
                          "gtol": 1e-20, "ftol": 1e-20})
    except Done:
        pass
    if progress:
        progress(f"first-order common P at rho={rho:.5g}: max scaled eigenvalue "
                 f"{best['val']:.3e} after {n_eval[0]} evaluations")
    ok = best["val"] <= -0.5 * target
    P = fam.R @ best["S"] @ fam.R if ok else None
    return {"P": None if P is None else 0.5 * (P + P.T), "S": best["S"],
            "max_scaled_eigenvalue": best["val"], "evaluations": n_eval[0]}


# ----------------------------------------------------------------------------- verified re-check

_UNIT_ROUNDOFF = 2.0 ** -53


def _gamma(k: int) -> float:
    """gamma_k = k u / (1 - k u) of floating-point error analysis (Higham, 'Accuracy and
    Stability of Numerical Algorithms', Sec. 3.1)."""
    ku = k * _UNIT_ROUNDOFF
    return ku / (1.0 - ku)


def equilibrator(A) -> np.ndarray:
    """Power-of-two diagonal d with d_k^2 |A_kk| in [1/4, 1) (van der Sluis scaling).

    Scaling by powers of two is exact in binary floating point, so diag(d) A diag(d) is
    the same matrix up to a congruence (Sylvester: the same inertia) with no rounding.
    """
    a = np.abs(np.diag(np.asarray(A, dtype=float)))
    d = np.ones_like(a)
    pos = a > 0
    d[pos] = 2.0 ** (-np.ceil(0.5 * np.log2(a[pos])))
    return d


def verified_positive_definite(A, radius: float = 0.0) -> bool:
    """Proof that every symmetric A + E with ||E||_2 <= radius is positive definite.

    The fast floating-point test of Rump ('Verification of positive definiteness', BIT 46
    (2006) 433-452; INTLAB's ``isspd``): after the exact power-of-two scaling of
    :func:`equilibrator`, a floating-point Cholesky factorization of A - c I that runs to
    completion proves A + E > 0 when c >= sum_i (t_i + 3) u a_ii + radius (t_i: entries left of
    the diagonal in row i, dense here). The shift is computed in round-to-nearest, so it is
    enlarged by a relative 1e-6 and by 4 u max a_ii (the rounding of the shifted diagonal).

    Parameters
    ----------
    A : ndarray (n, n)
        Symmetric (checked exactly).
    radius : float
        Spectral-norm bound of the uncertainty E, in the *scaled* coordinates when A was
        scaled by the caller (this function scales A itself, so pass the bound for A and
        it is scaled by max d_k^2 here, a valid bound for the scaled E).

    Returns
    -------
    bool
        True: proven positive definite. False: not proven (it may still be).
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

    Phi_v = sum_t p_t M_t^T P M_t + diag(h W^T P W + C_z^T C_z - P, -rho I), M_t = [A_t B_t]:
    each entry is a sum of products of length at most 2 (N + nw) plus the sums over modes
    and terms, so |error| <= gamma_k S with S = sum_t p_t |M_t|^T |P| |M_t| + h |W|^T |P| |W|
    + |C_z|^T |C_z| + |P| + rho I and k = 2 (N + nw) + T + 8 (Higham, Sec. 3.5). With ``dA``,
    ``dB`` (entrywise bounds on the error of the vertex data themselves, e.g. from blending
    vertex matrices) the first-order and second-order terms sum_t p_t (|dM|^T |P| |M| +
    |M|^T |P| |dM| + |dM|^T |P| |dM|) are added. S is computed in floating point with
    nonnegative terms and is enlarged by a relative 1e-10 for its own rounding. ``extended``:
    the bound of an assembly in numpy's longdouble (gamma_k with u = 2^-64; the terms of
    ``dA``, ``dB`` are not rounding of the assembly and stay whole).

    Returns
    -------
    ndarray (N + nw, N + nw)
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
        P > 0 proven and Phi_v(P, rho) <= -relative_margin ||D Phi_v D||_2 D^-2 proven at every
        vertex (D: the power-of-two equilibrator of Phi_v; the signs of Phi_v are those of
        D Phi_v D).
    verified : ndarray of bool (V,)
    equilibrated_max_eigenvalue : ndarray (V,)
        lambda_max(D Phi_v D), informative (the proof is the Cholesky test).
    equilibrated_relative : ndarray (V,)
        The same divided by ||D Phi_v D||_2: the margin relative to the norm of the
        equilibrated assembled matrix.
    error_bound_relative : ndarray (V,)
        ||D E_v D||_F / ||D Phi_v D||_2, E_v the assembly error bound; NaN where the computed
        eigenvalue already exceeds the margin (no proof possible, bound not computed).
    P_verified : bool
    relative_margin : float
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
    """P^{-1/2} of a symmetric positive definite P (eigendecomposition), as a float matrix.

    Used as a congruence: any nonsingular T serves, so its own rounding needs no bound.
    """
    P = 0.5 * (np.asarray(P, dtype=float) + np.asarray(P, dtype=float).T)
    ev, Q = np.linalg.eigh(P)
    if ev[0] <= 0:
        raise ValueError("P: must be positive definite")
    return (Q / np.sqrt(ev)) @ Q.T


_LD = np.longdouble
_UNIT_ROUNDOFF_LD = float(np.finfo(np.longdouble).epsneg)   # 2^-64 on x86 (80-bit extended)


def _gamma_ld(k: int) -> float:
    ku = k * _UNIT_ROUNDOFF_LD
    return ku / (1.0 - ku)


def _vertex_matrix_ld(loop: LiftedLoop, v: int, Pl, rho: float):
    """Phi_v assembled in numpy's extended precision (same formula as :func:`vertex_matrix`)."""
    N, nw = loop.n_states, loop.n_inputs
    Phi = np.zeros((N + nw, N + nw), dtype=_LD)
    for t, p in enumerate(loop.probabilities):
        M = np.hstack([loop.A[v, t], loop.B[v, t]]).astype(_LD)
        Phi += _LD(p) * ((M.T @ Pl) @ M)
    W, Cz = loop.W.astype(_LD), loop.Cz.astype(_LD)
    Phi[:N, :N] += _LD(loop.h) * ((W.T @ Pl) @ W) + Cz.T @ Cz - Pl
    Phi[N:, N:] -= _LD(rho) * np.eye(nw, dtype=_LD)
    return (Phi + Phi.T) / 2


def verify_certificate(loop: LiftedLoop, P, rho: float, relative_margin: float = 1e-10,
                       dA=None, dB=None, congruence=None,
                       precision: str = "double") -> VerifiedCheck:
    """Floating-point proof of (MS-BRL) at every vertex, with a margin relative to the norm.

    For each vertex: assemble Phi_v (:func:`vertex_matrix`), bound its assembly error E_v
    entrywise (:func:`assembly_error_bound`), scale by the exact power-of-two equilibrator D
    of Phi_v, and prove -D Phi_v D - m I > 0 for every perturbation of norm ||D E_v D||_F with
    m = relative_margin ||D Phi_v D||_2 (:func:`verified_positive_definite`). P > 0 is proven
    the same way. Unlike :func:`check_certificate`, whose margin is relative to ||Phi_v||
    (dominated by rho and ||P||, so an ill-conditioned P can never pass it), the margin here is
    relative to the equilibrated matrix, where the eigensolver's backward error (about
    n u ||D Phi_v D||) is meaningful.

    Parameters
    ----------
    loop : LiftedLoop
    P : ndarray (N, N)
    rho : float
    relative_margin : float
    dA, dB : ndarray, optional
        Entrywise error bounds of loop.A, loop.B (same shapes), e.g. of blended vertices.
    congruence : ndarray (N, N) or 'P', optional
        A state transformation T applied before the test ('P': T = P^{-1/2},
        :func:`inverse_sqrt`, recomputable from P alone): the proof is then about
        T-hat^T Phi_v T-hat with T-hat = diag(T, I) (its rounding bounded by
        gamma_2n |T-hat|^T |Phi_v| |T-hat|, the assembly error by |T-hat|^T E_v |T-hat|). A
        negative definite T-hat^T Phi_v T-hat proves T-hat nonsingular and hence Phi_v < 0
        (Sylvester). A good T (e.g. P^{-1/2}) makes the margin meaningful where a diagonal
        scaling cannot; the equilibration by powers of two follows as without T.
    precision : {'double', 'extended'}
        'extended': assemble and transform Phi_v in numpy's longdouble (64-bit significand on
        x86) and round the result to double for the test; the error bounds then shrink by
        about 2^11 (u = 2^-64 in place of 2^-53), plus the final rounding u_double |Phi|. About
        0.1 s per vertex.

    Returns
    -------
    VerifiedCheck
    """
    P = np.asarray(P, dtype=float)
    if P.shape != (loop.n_states, loop.n_states) or not np.all(np.isfinite(P)):
        raise ValueError(f"P: must be a finite {loop.n_states}x{loop.n_states} matrix")
    if not (np.isfinite(rho) and rho > 0):
        raise ValueError(f"rho: must be finite and > 0, got {rho}")
    if not (np.isfinite(relative_margin) and relative_margin >= 0):
        raise ValueError(f"relative_margin: must be finite and >= 0, got {relative_margin}")
    P = 0.5 * (P + P.T)
    V = loop.n_vertices
    ok = np.zeros(V, dtype=bool)
    lam = np.empty(V)
    rel = np.empty(V)
    err = np.empty(V)
    if isinstance(congruence, str):
        if congruence != "P":
            raise ValueError(f"congruence: a matrix or 'P' (for P^(-1/2)), got {congruence!r}")
        congruence = inverse_sqrt(P)
    if congruence is not None:
        T = np.asarray(congruence, dtype=float)
        if T.shape != (loop.n_states, loop.n_states) or not np.all(np.isfinite(T)):
            raise ValueError(f"congruence: must be a finite {loop.n_states}x{loop.n_states} "
                             "matrix")
        n = loop.n_states + loop.n_inputs
        That = np.eye(n)
        That[:loop.n_states, :loop.n_states] = T
        aT = np.abs(That)
    if precision not in ("double", "extended"):
        raise ValueError(f"precision: 'double' or 'extended', got {precision!r}")
    ext = precision == "extended"
    if ext:
        Pl = P.astype(_LD)
        if congruence is not None:
            Tl = That.astype(_LD)
    for v in range(V):
        if not ext:
            Phi0 = vertex_matrix(loop, v, P, rho)
            Phi = Phi0
            if congruence is not None:
                Phi = That.T @ Phi0 @ That
                Phi = 0.5 * (Phi + Phi.T)
        else:
            Phl0 = _vertex_matrix_ld(loop, v, Pl, rho)
            Phl = Phl0
            if congruence is not None:
                Phl = (Tl.T @ Phl0) @ Tl
                Phl = (Phl + Phl.T) / 2
            Phi = Phl.astype(float)
        d = equilibrator(Phi)
        Ps = Phi * d[:, None] * d[None, :]
        ev = np.linalg.eigvalsh(Ps)
        nrm = max(abs(ev[0]), abs(ev[-1]))
        lam[v], rel[v] = ev[-1], ev[-1] / nrm
        if ev[-1] >= -relative_margin * nrm:
            # a computed eigenvalue above the required margin: no proof can succeed, so the
            # error bound is not computed (reported as NaN)
            err[v] = np.nan
            continue
        if not ext:
            E = assembly_error_bound(loop, v, P, rho, dA, dB)
            if congruence is not None:
                E = (_gamma(2 * n + 2) * aT.T @ np.abs(Phi0) @ aT + aT.T @ E @ aT) * (1 + 1e-10)
                E = E + _UNIT_ROUNDOFF * np.abs(Phi)          # the symmetrization
        else:
            E = assembly_error_bound(loop, v, P, rho, dA, dB, extended=True)
            if congruence is not None:
                aPhi = np.abs(Phl0.astype(float))
                E = (_gamma_ld(2 * n + 2) * aT.T @ aPhi @ aT + aT.T @ E @ aT) * (1 + 1e-6)
                E = E + 2 * _UNIT_ROUNDOFF_LD * np.abs(Phi)
            E = E + 1.001 * _UNIT_ROUNDOFF * np.abs(Phi)      # the rounding to double
        eb = float(np.linalg.norm(E * d[:, None] * d[None, :]))
        err[v] = eb / nrm
        # the scaled matrix is passed unscaled to the prover: -Ps - m I, radius eb
        # (verified_positive_definite rescales by powers of two near 1 only)
        A = -Ps - relative_margin * nrm * np.eye(Ps.shape[0])
        # + the rounding of that subtraction on the diagonal
        eb += 2 * _UNIT_ROUNDOFF * (float(np.abs(np.diag(Ps)).max()) + relative_margin * nrm)
        ok[v] = verified_positive_definite(0.5 * (A + A.T), eb)
    Pok = verified_positive_definite(P, 0.0)
    return VerifiedCheck(passed=bool(Pok and ok.all()), verified=ok,
                         equilibrated_max_eigenvalue=lam, equilibrated_relative=rel,
                         error_bound_relative=err, P_verified=bool(Pok),
                         relative_margin=float(relative_margin), rho=float(rho))


# ----------------------------------------------------------------------------- membership mismatch

def relevant_premises(models: AugmentedModels) -> list:
    """Premises q whose two operating points give different local models somewhere.

    A premise on which no (A-bar_i, B-bar_i) depends (z2 here: it enters only through the
    linear drag) needs no mismatch vertices: any grade gives the same matrices.
    """
    from qsec.model.fuzzy import rule_table
    rt = rule_table()
    out = []
    for q in range(rt.shape[1]):
        flip = rt.copy()
        flip[:, q] ^= 1
        j = [int(np.flatnonzero((rt == r).all(axis=1))[0]) for r in flip]
        if any(not (np.array_equal(models.A[i], models.A[j[i]]) and
                    np.array_equal(models.B[i], models.B[j[i]])) for i in range(len(rt))):
            out.append(q)
    return out


def mismatch_grade_vertices(delta, relevant) -> tuple:
    """Vertices of the set of premise grades (plant g, observer g-hat) with |g_q - g-hat_q| <= delta_q.

    Per premise q the pair (g_q, g-hat_q) ranges over the hexagon {(a, b) in [0, 1]^2 :
    |a - b| <= delta_q} with vertices (0, 0), (delta, 0), (1, 1 - delta), (1, 1),
    (1 - delta, 1), (0, delta) (a square for delta >= 1, the diagonal's two ends for
    delta = 0). The lifted matrices are affine in the plant model and affine in the observer
    model (:func:`blended_loop`), and a product membership is affine in each grade, so with all
    other grades fixed they are affine in (a, b) jointly (no a b term: a enters only the plant,
    b only the observer); hence over the product of the hexagons every flown matrix is a
    convex combination of the matrices at the product of their vertices.

    Parameters
    ----------
    delta : sequence of float (5,)
        Bound on the grade mismatch per premise (order of :data:`qsec.fuzzy.PREMISE_NAMES`).
    relevant : sequence of int
        Premises with vertices (:func:`relevant_premises`); the others are set to 0.

    Returns
    -------
    (plant_grades, observer_grades) : ndarrays (V, 5)
    """
    delta = np.asarray(delta, dtype=float)
    if delta.shape != (5,) or not np.all(np.isfinite(delta)) or np.any(delta < 0):
        raise ValueError(f"delta: must be 5 finite values >= 0, got {delta}")
    per = []
    for q in range(5):
        if q not in relevant:
            per.append([(0.0, 0.0)])
            continue
        dq = float(delta[q])
        if dq == 0:
            per.append([(0.0, 0.0), (1.0, 1.0)])
        elif dq >= 1:
            per.append([(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)])
        else:
            per.append([(0.0, 0.0), (dq, 0.0), (1.0, 1.0 - dq), (1.0, 1.0), (1.0 - dq, 1.0),
                        (0.0, dq)])
    import itertools
    combos = list(itertools.product(*per))
    g = np.array([[c[q][0] for q in range(5)] for c in combos])
    gh = np.array([[c[q][1] for q in range(5)] for c in combos])
    return g, gh


class BlendedLoops:
    """Lifted loops at blended memberships: plant h(X), observer h-hat(X-hat), any mix.

    The lifted matrices are affine in the plant's local model and, separately, in the
    observer's (one step never multiplies the two): M(i, j) = F + G_i + H_j. Hence for
    memberships h, h-hat (each summing to 1)
    M(h, h-hat) = sum_i h_i M(i, j0) + sum_j h-hat_j M(i0, j) - M(i0, j0), assembled from
    the 32 + 32 + 1 lifted loops of :func:`lifted_loop` (i0 = j0 = 0). Blending costs
    rounding; :meth:`loop` returns entrywise bounds on it for :func:`verify_certificate`.
    """

    def __init__(self, setup: Setup, design: ObserverBasedDesign,
                 models: AugmentedModels | None = None):
        if models is None:
            models = augmented_models(setup, attack_states=design.attack_states, rules="fuzzy")
        self.models = models
        n = models.n_rules
        self.plant = lifted_loop(setup, design, models, vertices=np.arange(n),
                                 observer_rules=np.zeros(n, dtype=int))
        self.observer = lifted_loop(setup, design, models, vertices=np.zeros(n, dtype=int),
                                    observer_rules=np.arange(n))
        self.relevant = relevant_premises(models)
        self.bases = FuzzyBases(setup)
        self._abs = tuple(np.abs(x) for x in (self.plant.A, self.observer.A,
                                               self.plant.B, self.observer.B))

    def loop(self, plant_grades, observer_grades, precision: str = "double") -> tuple:
        """LiftedLoop at the given grade vertices and the entrywise bounds (dA, dB) of blending.

        ``vertices`` of the returned loop is -1 (blends, not rules). With ``precision``
        'extended' the blend is computed (and returned) in numpy's longdouble, for
        :func:`verify_certificate` with the same precision.
        """
        if precision not in ("double", "extended"):
            raise ValueError(f"precision: 'double' or 'extended', got {precision!r}")
        dt = _LD if precision == "extended" else float
        h = self.bases.from_grades(np.asarray(plant_grades, dtype=dt))
        hh = self.bases.from_grades(np.asarray(observer_grades, dtype=dt))
        P, O = self.plant, self.observer
        PA, PB, OA, OB = (x.astype(dt) for x in (P.A, P.B, O.A, O.B))

        def mix(w, X):          # sum_i w[v, i] X[i] as one matrix product (BLAS for double)
            return np.tensordot(w, X, axes=(1, 0))

        A = mix(h, PA) + mix(hh, OA) - PA[0][None]
        B = mix(h, PB) + mix(hh, OB) - PB[0][None]
        h, hh = h.astype(float), hh.astype(float)
        k = 2 * h.shape[1] + 8
        g = _gamma(k) if precision == "double" else _gamma_ld(k)
        aPA, aOA, aPB, aOB = self._abs
        dA = g * (mix(h, aPA) + mix(hh, aOA) + aPA[0][None])
        dB = g * (mix(h, aPB) + mix(hh, aOB) + aPB[0][None])
        import dataclasses
        out = dataclasses.replace(P, A=A, B=B, vertices=-np.ones(A.shape[0], dtype=int))
        return out, dA, dB


def select_vertices(loop: LiftedLoop, index, other: LiftedLoop | None = None,
                    other_index=None) -> LiftedLoop:
    """A LiftedLoop of some vertices of ``loop`` (and, appended, some of ``other``)."""
    import dataclasses
    index = np.asarray(index, dtype=int)
    A, B, verts = loop.A[index], loop.B[index], np.asarray(loop.vertices)[index]
    if other is not None and other_index is not None and len(other_index):
        oi = np.asarray(other_index, dtype=int)
        A = np.concatenate([A, other.A[oi]])
        B = np.concatenate([B, other.B[oi]])
        verts = np.concatenate([verts, np.asarray(other.vertices)[oi]])
    return dataclasses.replace(loop, A=A, B=B, vertices=verts)


def active_set_common_P(loop: LiftedLoop, blend: "BlendedLoops", plant_grades, observer_grades,
                        rho: float, P0, relative_margin: float = 1e-10, max_eval: int = 1500,
                        rounds: int = 6, add_per_round: int = 24, progress=None,
                        S0=None) -> dict:
    """One P for the vertices of ``loop`` and the blended (mismatch) vertices of ``blend``.

    The first-order search (:func:`first_order_common_P`) runs on ``loop`` plus an active set
    of the blended vertices; after each search every blended vertex is judged by
    :func:`verify_certificate` (double precision, coordinates P^{-1/2}, in chunks so that the
    blends are never all in memory) and the ``add_per_round`` worst failures join the active set
    (the search restarts from its last S). Stops when every blended vertex is proven, after
    ``rounds``, or when a search fails.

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


def verify_blends(blend: "BlendedLoops", plant_grades, observer_grades, P, rho: float,
                  relative_margin: float = 1e-10, chunk: int = 64,
                  precision: str = "extended") -> VerifiedCheck:
    """:func:`verify_certificate` at blended vertices (coordinates P^{-1/2}), in chunks.

    With ``precision`` 'extended' the blends, their bounds and the vertex matrices are
    computed in longdouble (about 0.1 s per vertex); 'double' is about 10 times faster and its
    error bounds about 2^11 times larger. A chunk of 64 vertices holds about 100 MB.
    """
    g = np.asarray(plant_grades, dtype=float)
    gh = np.asarray(observer_grades, dtype=float)
    parts = []
    for a in range(0, g.shape[0], chunk):
        loop, dA, dB = blend.loop(g[a:a + chunk], gh[a:a + chunk], precision=precision)
        parts.append(verify_certificate(loop, P, rho, relative_margin, dA, dB, congruence="P",
                                        precision=precision))

    def cat(name):
        return np.concatenate([getattr(c, name) for c in parts])

    ok = cat("verified")
    return VerifiedCheck(passed=bool(parts[0].P_verified and ok.all()), verified=ok,
                         equilibrated_max_eigenvalue=cat("equilibrated_max_eigenvalue"),
                         equilibrated_relative=cat("equilibrated_relative"),
                         error_bound_relative=cat("error_bound_relative"),
                         P_verified=parts[0].P_verified, relative_margin=float(relative_margin),
                         rho=float(rho))
