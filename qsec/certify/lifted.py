"""The lifted delayed loop: the closed loop of the simulator as one linear stochastic system.

For fixed gains (K1, K2, L) and one local model (A-bar_i, B-bar_i) at a time (the "vertex" i),
the linear closed loop of :mod:`qsec.simulation` (controller (34), downlink (5), sensor and
uplink (4), plant (6) linearized, observer (32), reference model (13)) is written in
coordinates that exclude the attack models' marginal modes (eigenvalue 1 of A_fa, A_fs,
Remark 5 (ii): sum a_i = sum b_i = 1)::

    xi = [x, X_r, e, Da, Ds, u~(k-1..k-d1M), y~(k-1..k-d2M)]

* x: plant state (12), X_r: reference-model state (12), e = X-bar - X-hat (n-bar);
* Da = [f_a(k) - f_a(k-1), ..., f_a(k-m+1) - f_a(k-m)], Ds likewise for f_s, with
  m = max(d, d_1M, d_2M, 1); they obey Df(k+1) = -sum_j (sum_{i>j} a_i) Df(k-j) + delta(k);
* u~(k) = u(k) + f_a(k): the controller output without the actuator attack's level (the
  cancellation -f-hat_a in (33) needs the attack columns of K-bar = K1 + K2 to sum to -I on
  f_a's lags and to 0 on f_s's lags);
* y~(k) = C x(k) + n(k): the measurement without the sensor attack's level.

The disturbance is w = [v (12), n (6), delta_a (4), delta_s (1), r (12)] for the security
design and w = [v, n, f_a (4), f_s (1), r] for the conventional one (no attack states); the
output is z = [Q1^{1/2} e; Q2^{1/2} (x - X_r)] (:class:`qsec.model.params.WeightParams`).
With i.i.d. delay modes theta = (tau_1, tau_2) of probabilities p_theta
(:func:`qsec.model.network.delay_modes`) the lifted loop is::

    xi(k+1) = A_theta xi + B_theta w + W xi dW(k),    E dW^2 = h,    z = C_z xi.

A certificate is a P > 0 and rho with, at every vertex i,

    Phi_i(P, rho) = sum_theta p_theta [A_theta B_theta]^T P [A_theta B_theta]
                    + diag(h W^T P W + C_z^T C_z - P, -rho I)  <=  -margin I,        (MS-BRL)

which gives mean-square stability and E sum_k |z(k)|^2 <= rho sum_k |w(k)|^2 from xi(0) = 0:
the mean-square analogue of the paper's (14)/(18), linear in P (no Schur copy per mode).
:class:`LiftedLoop` and :func:`vertex_matrix` (Phi_i) are generic, in :mod:`qsec.ts.lifted`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from qsec.gains import ObserverBasedDesign
from qsec.model.augmented import AugmentedModels, augmented_models
from qsec.model.network import delay_modes
from qsec.model.params import Setup
from qsec.model.quadrotor import sensor_attack_matrix
from qsec.ts.lifted import LiftedLoop, vertex_matrix  # noqa: F401 (this module's public names)

__all__ = ["INPUT_NAMES_SECURITY", "INPUT_NAMES_CONVENTIONAL", "CHANNELS", "LiftedLoop",
           "lifted_loop", "vertex_matrix", "certificate_vertices"]

_VN = tuple(f"v{i}" for i in range(12)) + tuple(f"n{i}" for i in range(6))
_R = tuple(f"r{i}" for i in range(12))
INPUT_NAMES_SECURITY = _VN + tuple(f"delta_a{i + 1}" for i in range(4)) + ("delta_s",) + _R
INPUT_NAMES_CONVENTIONAL = _VN + tuple(f"f_a{i + 1}" for i in range(4)) + ("f_s",) + _R
CHANNELS = {"v": slice(0, 12), "n": slice(12, 18), "attack": slice(18, 23), "r": slice(23, 35)}

# the disturbance w (35 entries): v, n, delta_a (f_a), delta_s (f_s), r
_NW = 35
_WV, _WN, _WA, _WS, _WR = (slice(0, 12), slice(12, 18), slice(18, 22), slice(22, 23),
                           slice(23, 35))


def _weights(setup: Setup, nb: int):
    """Q1 (n-bar) and Q2 (12) diagonals of the performance output z."""
    return setup.weights.estimation_diagonal(nb), setup.weights.tracking_diagonal()


def _gains(design: ObserverBasedDesign, name, n_rules):
    """The gains ``name`` of every rule, shape (n_rules, ...): common gains broadcast."""
    arr = getattr(design, name)
    if arr.shape[0] == 1:
        return np.broadcast_to(arr, (n_rules,) + arr.shape[1:])
    if arr.shape[0] != n_rules:
        raise ValueError(f"design.{name}: gains must be common (M = 1) or one per rule "
                         f"({n_rules}), got {arr.shape[0]}")
    return arr


def _per_vertex_rules(models: AugmentedModels, rules, default, name):
    """Step 2: the rule ``name`` gives at each vertex (default ``default``), checked."""
    if rules is None:
        return default
    rules = np.asarray(rules, dtype=int)
    if rules.shape != default.shape:
        raise ValueError(f"{name}: must have one rule per vertex")
    if rules.min() < 0 or rules.max() >= models.n_rules:
        raise ValueError(f"{name}: rule indices must lie in [0, {models.n_rules})")
    return rules


def _check_models(setup: Setup, design: ObserverBasedDesign, models: AugmentedModels):
    """Step 1 of :func:`lifted_loop`: the models, the lag and the gains' size agree."""
    if models.attack_states != design.attack_states:
        raise ValueError("models.attack_states: must match design.attack_states")
    if design.attack_states and design.lag != setup.lag:
        raise ValueError(f"design.lag: design has d = {design.lag}, setup has d = {setup.lag}")
    if design.n_states != models.n_states:
        raise ValueError(f"design.L: n = {design.n_states} does not match the models' "
                         f"{models.n_states}")


def _rule_indices(models: AugmentedModels, vertices, observer_rules):
    """Step 2: the plant's and the observer's rule at each vertex, checked."""
    vertices = np.arange(models.n_rules) if vertices is None else np.asarray(vertices, dtype=int)
    if vertices.size == 0 or vertices.min() < 0 or vertices.max() >= models.n_rules:
        raise ValueError(f"vertices: rule indices must lie in [0, {models.n_rules})")
    return vertices, _per_vertex_rules(models, observer_rules, vertices, "observer_rules")


@dataclass(frozen=True, eq=False)
class _Layout:
    """Step 3: the blocks of xi, its size N, the increments' memory m, lag and delay bounds."""

    slices: dict
    N: int
    m: int
    d: int
    dM1: int
    dM2: int
    sec: bool

    def block(self, name, j, width):
        """The j-th sub-block (of ``width`` entries) of the block ``name`` of xi."""
        s = self.slices[name]
        return slice(s.start + j * width, s.start + (j + 1) * width)


def _layout(setup: Setup, sec: bool, nb: int) -> _Layout:
    """Step 3: lay out xi = [x, X_r, e, Da, Ds, u~ buffer, y~ buffer]."""
    d = setup.lag
    dM1 = setup.network.downlink_delay_bounds[1]
    dM2 = setup.network.uplink_delay_bounds[1]
    m = max(d, dM1, dM2, 1) if sec else 0
    sizes = [("x", 12), ("xr", 12), ("e", nb), ("Da", 4 * m), ("Ds", m),
             ("bu", 4 * dM1), ("by", 6 * dM2)]
    sl, o = {}, 0
    for name, s in sizes:
        sl[name] = slice(o, o + s)
        o += s
    return _Layout(slices=sl, N=o, m=m, d=d, dM1=dM1, dM2=dM2, sec=sec)


def _controller_output(lay: _Layout, Kbar, K2) -> np.ndarray:
    """Step 4: u~(k) = Ku xi, with the attack columns of K-bar checked against form (33)."""
    sl, N, d = lay.slices, lay.N, lay.d
    Ku = np.zeros((4, N))
    Ku[:, sl["x"]] = Kbar[:, :12]
    Ku[:, sl["xr"]] = -K2[:, :12]
    Ku[:, sl["e"]] = -Kbar
    if lay.sec:
        na = 4 * (d + 1)
        KFa = Kbar[:, 12:12 + na]
        KFs = Kbar[:, 12 + na:]
        lev_a = sum(KFa[:, 4 * l:4 * (l + 1)] for l in range(d + 1))
        lev_s = KFs.sum(axis=1)
        if not np.allclose(lev_a, -np.eye(4), atol=1e-9):
            raise ValueError("design.K1: the actuator-attack columns of K1 + K2 must sum to -I "
                             "over the lags (cancellation of f-hat_a, form (33)); got sum "
                             f"{np.round(lev_a, 6).tolist()}")
        if not np.allclose(lev_s, 0.0, atol=1e-9):
            raise ValueError("design.K1: the sensor-attack columns of K1 + K2 must sum to 0 over "
                             "the lags (the level of f_s is not fed back)")
        # F_a lag l = f(k) - sum_{j<l} Da_j
        for l in range(d + 1):
            for j in range(l):
                Ku[:, lay.block("Da", j, 4)] -= KFa[:, 4 * l:4 * (l + 1)]
                Ku[:, lay.block("Ds", j, 1)] -= KFs[:, l:l + 1]
    return Ku


def _delayed_input(lay: _Layout, Ku, tau):
    """u~(k - tau) as a map from xi."""
    if tau == 0:
        return Ku
    M = np.zeros((4, lay.N))
    M[:, lay.block("bu", tau - 1, 4)] = np.eye(4)
    return M


def _delayed_output_change(setup: Setup, lay: _Layout, Cmat, tau):
    """y~(k - tau) - y~(k) as maps (xi part, w part)."""
    Mx = np.zeros((6, lay.N))
    Mw = np.zeros((6, _NW))
    if tau == 0:
        return Mx, Mw
    Mx[:, lay.block("by", tau - 1, 6)] = np.eye(6)
    Mx[:, lay.slices["x"]] -= Cmat
    Mw[:, _WN] -= np.eye(6)
    if not lay.sec:
        Mw[:, _WS] -= sensor_attack_matrix(setup.attacks)
    return Mx, Mw


def _increment_sum(lay: _Layout, name, tau, width):
    """sum_{j < tau} of the increments ``name`` (Da or Ds) as a map from xi."""
    M = np.zeros((width, lay.N))
    for j in range(tau):
        M[:, lay.block(name, j, width)] += np.eye(width)
    return M


@dataclass(frozen=True, eq=False)
class _ModeTerms:
    """Step 5: of one delay mode, S = u_p + f_a, D = u_p - u, I = y_p - C-bar X-hat (xi and w
    parts) and the vertex-free rows B of B_theta."""

    S_x: np.ndarray
    S_w: np.ndarray
    D_x: np.ndarray
    D_w: np.ndarray
    I_x: np.ndarray
    I_w: np.ndarray
    B: np.ndarray


def _mode_terms(setup: Setup, models: AugmentedModels, lay: _Layout, Ku, Cmat, Dmat, Ar,
                t1, t2) -> _ModeTerms:
    """Step 5: plant input, input mismatch, innovation and the vertex-free rows of B_theta."""
    sl, N, sec = lay.slices, lay.N, lay.sec
    B = np.zeros((N, _NW))
    # plant input s(k) = u_p + f_a = u~(k - tau1) + sum_{j<tau1} Da_j   (security)
    #               s(k) = u(k - tau1) + f_a(k)                         (conventional)
    U = _delayed_input(lay, Ku, t1)
    S_x = U.copy()
    S_w = np.zeros((4, _NW))
    D_x = U - Ku        # u_p - u (its w part is zero)
    if sec:
        S_x += _increment_sum(lay, "Da", t1, 4)
        D_x += _increment_sum(lay, "Da", t1, 4)
    else:
        S_w[:, _WA] = np.eye(4)
    # innovation y_p - C-bar X-hat = y~(k-tau2) - y~(k) + D(f_s(k-tau2) - f_s(k)) + C-bar e + n
    I_x, I_w = _delayed_output_change(setup, lay, Cmat, t2)
    I_x[:, sl["e"]] += models.C[0]
    I_w[:, _WN] += np.eye(6)
    if sec:
        I_x -= Dmat @ _increment_sum(lay, "Ds", t2, 1)
    else:       # conventional: f_s is an input, the innovation gets D f_s(k)
        I_w[:, _WS] += sensor_attack_matrix(setup.attacks)
    B[sl["xr"], _WR] = np.eye(12) - Ar
    if sec:     # attack increments
        B[lay.block("Da", 0, 4), _WA] = np.eye(4)
        B[lay.block("Ds", 0, 1), _WS] = 1.0
    # buffers: u~(k) and y~(k) = C x + n (+ D f_s for the conventional loop)
    if lay.dM2 > 0:
        B[lay.block("by", 0, 6), _WN] = np.eye(6)
        if not sec:
            B[lay.block("by", 0, 6), _WS] = sensor_attack_matrix(setup.attacks)
    return _ModeTerms(S_x=S_x, S_w=S_w, D_x=D_x, D_w=np.zeros((4, _NW)), I_x=I_x, I_w=I_w, B=B)


def _vertex_blocks(setup: Setup, models: AugmentedModels, lay: _Layout, mt: _ModeTerms, Lg, Ar,
                   rule, orule):
    """Step 6: the plant, reference and error rows of (A_theta, B_theta) at one vertex."""
    sl, N, sec, h = lay.slices, lay.N, lay.sec, setup.h
    Ad = models.A[rule][:12, :12]
    Bd = models.B[rule][:12]
    Ab = models.A[orule]
    Bb = models.B[orule]
    A = np.zeros((N, N))
    Bv = mt.B.copy()
    A[sl["x"], sl["x"]] += Ad
    A[sl["x"]] += Bd @ mt.S_x
    Bv[sl["x"]] += Bd @ mt.S_w
    Bv[sl["x"], _WV] += h * np.eye(12)
    A[sl["xr"], sl["xr"]] = Ar
    # e(k+1) = A-bar e + B-bar (u_p - u) + G-bar w - L innov   (+ B f_a for conventional)
    A[sl["e"], sl["e"]] += Ab
    A[sl["e"]] += Bb @ mt.D_x - Lg @ mt.I_x
    Bv[sl["e"]] += Bb @ mt.D_w - Lg @ mt.I_w
    Bv[sl["e"], _WV] += models.G[:, _WV]
    if orule != rule:
        # plant on rule i, observer on rule j: (A_i - A_j) x + (B_i - B_j)(u_p + f_a)
        e_x = slice(sl["e"].start, sl["e"].start + 12)
        dB = Bd - models.B[orule][:12]
        A[e_x, sl["x"]] += Ad - models.A[orule][:12, :12]
        A[e_x] += dB @ mt.S_x
        Bv[e_x] += dB @ mt.S_w
    if sec:
        Bv[sl["e"], _WA] += models.G[:, _WA]
        Bv[sl["e"], _WS] += models.G[:, _WS]
    else:
        Bv[sl["e"], _WA] += Bb
    return A, Bv


def _memory_rows(setup: Setup, lay: _Layout, Ku, Cmat, A):
    """Step 7: the rows of A_theta of the attack-increment recursion and of the two buffers."""
    cA = np.asarray(setup.attacks.actuator_coefficients)
    cS = np.asarray(setup.attacks.sensor_coefficients)
    d, m, dM1, dM2 = lay.d, lay.m, lay.dM1, lay.dM2
    if lay.sec:
        for j in range(m):
            if j < d:
                A[lay.block("Da", 0, 4), lay.block("Da", j, 4)] = -cA[j + 1:].sum() * np.eye(4)
                A[lay.block("Ds", 0, 1), lay.block("Ds", j, 1)] = -cS[j + 1:].sum()
        for j in range(1, m):
            A[lay.block("Da", j, 4), lay.block("Da", j - 1, 4)] = np.eye(4)
            A[lay.block("Ds", j, 1), lay.block("Ds", j - 1, 1)] = 1.0
    if dM1 > 0:
        A[lay.block("bu", 0, 4)] = Ku
        for j in range(1, dM1):
            A[lay.block("bu", j, 4), lay.block("bu", j - 1, 4)] = np.eye(4)
    if dM2 > 0:
        A[lay.block("by", 0, 6), lay.slices["x"]] = Cmat
        for j in range(1, dM2):
            A[lay.block("by", j, 6), lay.block("by", j - 1, 6)] = np.eye(6)


def _noise_and_output(setup: Setup, models: AugmentedModels, lay: _Layout):
    """Step 8: the Wiener term W and the performance output C_z."""
    sl, N, nb = lay.slices, lay.N, models.n_states
    q1, q2 = _weights(setup, nb)
    Wm = np.zeros((N, N))
    E = models.E[:12, :12]
    Wm[sl["x"], sl["x"]] = E
    Wm[sl["e"].start:sl["e"].start + 12, sl["x"]] = E
    Cz = np.zeros((nb + 12, N))
    Cz[:nb, sl["e"]] = np.diag(np.sqrt(q1))
    Cz[nb:, sl["x"]] = np.diag(np.sqrt(q2))
    Cz[nb:, sl["xr"]] = -np.diag(np.sqrt(q2))
    return Wm, Cz


def lifted_loop(setup: Setup, design: ObserverBasedDesign, models: AugmentedModels | None = None,
                vertices=None, observer_rules=None, controller_rules=None) -> LiftedLoop:
    """Assemble the lifted loop (module docstring) for frozen gains at the given vertices.

    Parameters
    ----------
    setup : Setup
    design : ObserverBasedDesign
        Common (M = 1) or PDC gains (one per rule); with attack states the attack columns
        of K-bar = K1 + K2 sum to -I over the lags of f_a and to 0 over those of f_s.
    models : AugmentedModels, optional
        Default ``augmented_models(setup, design.attack_states, 'fuzzy')``.
    vertices : sequence of int, optional
        Rules to assemble; default all.
    observer_rules : sequence of int, optional
        The rule j of the observer's model (and of L) at each vertex (default: the plant's
        rule i). With j != i the error gains (A_i - A_j) x + (B_i - B_j)(u_p + f_a): the pairs
        (i, j) are the vertices of sum_i sum_j h_i(X) h_j(X-hat).
    controller_rules : sequence of int, optional
        The rule k of K1_k, K2_k at each vertex (default: the observer's rule j); with PDC
        gains the loop is sum_i sum_k h_i h_k of the loops at (i, i, k).

    Returns
    -------
    LiftedLoop

    Raises
    ------
    ValueError
        Gains neither common nor one per rule, a lag mismatch, or attack columns that do not
        cancel the level.
    """
    if models is None:
        models = augmented_models(setup, attack_states=design.attack_states, rules="fuzzy")
    _check_models(setup, design, models)
    vertices, obs_rules = _rule_indices(models, vertices, observer_rules)
    ctl_rules = _per_vertex_rules(models, controller_rules, obs_rules, "controller_rules")
    sec = design.attack_states
    lay = _layout(setup, sec, models.n_states)
    Cmat = models.C[0][:, :12]
    Dmat = models.C[0][:, models.sensor_attack][:, :1] if sec else None
    Ar = np.array(setup.reference.reference_model_matrix)
    K1, K2, Lg = (_gains(design, name, models.n_rules) for name in ("K1", "K2", "L"))
    # one controller output map per distinct controller rule (common gains: the same map)
    Ku = {int(k): _controller_output(lay, K1[k] + K2[k], K2[k]) for k in np.unique(ctl_rules)}
    modes = delay_modes(setup)
    Aout = np.zeros((vertices.size, len(modes), lay.N, lay.N))
    Bout = np.zeros((vertices.size, len(modes), lay.N, _NW))
    probs = np.array([p for _, _, p in modes])
    for t, (t1, t2, _) in enumerate(modes):
        mt = {k: _mode_terms(setup, models, lay, Kk, Cmat, Dmat, Ar, t1, t2)
              for k, Kk in Ku.items()}
        for v_i, (rule, orule, crule) in enumerate(zip(vertices, obs_rules, ctl_rules)):
            A, Bv = _vertex_blocks(setup, models, lay, mt[int(crule)], Lg[orule], Ar, rule,
                                   orule)
            _memory_rows(setup, lay, Ku[int(crule)], Cmat, A)
            Aout[v_i, t] = A
            Bout[v_i, t] = Bv
    Wm, Cz = _noise_and_output(setup, models, lay)
    names = INPUT_NAMES_SECURITY if sec else INPUT_NAMES_CONVENTIONAL
    return LiftedLoop(A=Aout, B=Bout, W=Wm, Cz=Cz, probabilities=probs,
                      modes=[(a, b) for a, b, _ in modes], vertices=vertices, h=setup.h,
                      slices=lay.slices, input_names=names, attack_states=sec)


def certificate_vertices(design: ObserverBasedDesign, n_rules: int, vertices=None) -> tuple:
    """The vertices a certificate of ``design`` must hold at: (plant rules, controller rules).

    Common gains: the rules (controller rules None). PDC gains: every (rule i, controller
    rule k) pair, k over the distinct controller gains; (MS-BRL) is convex in the loop
    matrices, so a P that holds at every pair holds for every grade h.

    Parameters
    ----------
    design : ObserverBasedDesign
    n_rules : int
    vertices : sequence of int, optional
        Restrict the plant rules (default all).

    Returns
    -------
    (ndarray, ndarray or None)
    """
    rules = np.arange(n_rules) if vertices is None else np.asarray(vertices, dtype=int)
    if design.K1.shape[0] == 1:
        return rules, None
    Kbar = design.K1 + design.K2
    ks = [k for k in range(Kbar.shape[0])
          if not any(np.array_equal(Kbar[k], Kbar[j]) and np.array_equal(design.K2[k], design.K2[j])
                     for j in range(k))]
    return np.repeat(rules, len(ks)), np.tile(np.array(ks, dtype=int), rules.size)
