"""The paper's secure observer-based tracking loop on any T-S model, lifted with its delays.

A discrete T-S plant x(k+1) = A_i x + B_i (u_p(k) + f_a(k)) + G_v v, y = C x + E_s f_s + n, an
observer of x and of the smoothed attack models (:func:`smoothed_attack`, the paper's
(7)-(10)) on the augmented model (25) (:func:`~qsec.ts.augment.augment_with_attacks`), a
reference model X_r(k+1) = A_r X_r + (I - A_r) r (13) and the controller (33)

    u(k) = -K_j X-hat(k) + K_r,j X_r(k),

with the actuator-attack columns of K cancelling the estimate f-hat_a(k) (they sum to I over
the lags, those of f_s to 0), talk over two links with Bernoulli delays: u_p(k) = u(k - tau_1),
the observer gets y(k - tau_2). The smoothed models have eigenvalue 1 (their coefficients sum
to 1), so the loop is lifted in coordinates without the attack levels::

    xi = [x, X_r, e, Da, Ds, u~(k-1..k-d1M), y~(k-1..k-d2M)],

e = X-bar - X-hat, Da/Ds the last m increments f(k-j) - f(k-j-1) (m = max(d, d1M, d2M, 1)),
u~ = u + f_a and y~ = C x + n the link buffers without the attack levels; the disturbance is
w = [v, n, delta_a, delta_s, r] (delta = f(k+1) - sum_i c_i f(k-i), the extrapolation error)
and the output z = [C_e e; C_t (x - X_r)]. Without smoothed models (a conventional observer of
x alone, no cancellation) the attacks f_a, f_s are inputs of w instead. The result is a
:class:`~qsec.ts.lifted.LiftedLoop`, certified by
:func:`~qsec.ts.certificate.networked_certificate`.
"""

from __future__ import annotations

import control
import numpy as np

from ._validate import as_matrix
from .augment import augment_with_attacks
from .lifted import LiftedLoop, _channel_law, _stack, bernoulli_delay_modes
from .model import TSModel

__all__ = ["smoothed_attack", "cancelling_gain", "secure_tracking_loop"]


def smoothed_attack(coefficients, channels: int, dt) -> control.StateSpace:
    """The smoothed attack model of the paper's eqs. (7)-(10) as a ``control.StateSpace``.

    F(k) = [f(k); ...; f(k-d)] with F(k+1) = A_f F(k) + M_f delta(k), f = C_f F: the first
    block row of A_f is [c_0 I, ..., c_d I] (the extrapolation f(k+1) ~ sum_i c_i f(k-i)), the
    shift I below the diagonal; M_f = [I; 0; ...], C_f = M_f^T.

    Parameters
    ----------
    coefficients : sequence of float, length d + 1
        Extrapolation coefficients c_0..c_d (the paper's a_i or b_i; they sum to 1).
    channels : int
        Number of attack signals (the identity's size).
    dt : float
        Sampling time of the model.

    Returns
    -------
    control.StateSpace
        States channels (d + 1), inputs delta (channels), outputs f (channels), D = 0.

    Raises
    ------
    ValueError
        No or non-finite coefficients, or a bad ``channels``.

    Examples
    --------
    >>> smoothed_attack([0.5, 0.5], 1, 0.01).A.tolist()
    [[0.5, 0.5], [1.0, 0.0]]
    """
    c = np.asarray(coefficients, dtype=float).ravel()
    if c.size < 1 or not np.all(np.isfinite(c)):
        raise ValueError("coefficients: need at least one finite extrapolation coefficient")
    if isinstance(channels, bool) or int(channels) != channels or channels < 1:
        raise ValueError(f"channels: attack dimension must be a positive integer, got {channels}")
    n, d = int(channels), c.size - 1
    A = np.kron(np.eye(d + 1, k=-1), np.eye(n))           # the shift below the diagonal
    A[:n] = np.kron(c, np.eye(n))
    M = np.zeros((n * (d + 1), n))
    M[:n] = np.eye(n)
    return control.ss(A, M, M.T.copy(), np.zeros((n, n)), dt)


def cancelling_gain(K_t, sensor_attacks: int, lags: int = 2) -> np.ndarray:
    """The gain of the controller (33) on the augmented state: K = [K_t, I, 0, ..., 0].

    With u = -K X-hat + K_t X_r this is u = -K_t (x-hat - X_r) - f-hat_a(k): the tracking gain
    on the plant state and the cancellation of the current actuator-attack estimate, nothing
    on the older lags or on the sensor-attack states (X-hat = [x-hat, F-hat_a, F-hat_s] as
    :func:`~qsec.ts.augment.augment_with_attacks` orders it).

    Parameters
    ----------
    K_t : array_like (r, m, n), (1, m, n) or (m, n)
        Tracking gains (python-control's sign, u = -K_t x), e.g. from
        :func:`~qsec.ts.statefbk.pdc_dlqr`.
    sensor_attacks : int
        q, the number of sensor-attack signals (columns of the sensor matrix E_s).
    lags : int
        d + 1, the length of the smoothed models' coefficient sequences.

    Returns
    -------
    ndarray (r, m, n + (m + q) lags)

    Raises
    ------
    ValueError
        Non-finite K_t, a bad shape, q < 0 or lags < 1.

    Examples
    --------
    >>> cancelling_gain([[2.0]], sensor_attacks=1, lags=2).tolist()
    [[[2.0, 1.0, 0.0, 0.0, 0.0]]]
    """
    Kt = np.asarray(K_t, dtype=float)
    Kt = Kt[None] if Kt.ndim == 2 else Kt
    if Kt.ndim != 3 or not np.all(np.isfinite(Kt)):
        raise ValueError("K_t: must be finite, of shape (r, m, n), (1, m, n) or (m, n)")
    for name, value, low in (("sensor_attacks", sensor_attacks, 0), ("lags", lags, 1)):
        if isinstance(value, bool) or int(value) != value or value < low:
            raise ValueError(f"{name}: must be an integer >= {low}, got {value!r}")
    r, m, n = Kt.shape
    K = np.zeros((r, m, n + (m + int(sensor_attacks)) * int(lags)))
    K[:, :, :n] = Kt
    K[:, :, n:n + m] = np.eye(m)
    return K


def _checked_plant(plant):
    """The plant of the secure loop: a discrete TSModel, D = 0, one C for all rules."""
    if not isinstance(plant, TSModel) or not plant.isdtime():
        raise ValueError("plant: must be a discrete-time qsec.ts.TSModel")
    if np.any(plant.D != 0) or np.any(plant.C != plant.C[:1]):
        raise ValueError("plant: D must be zero and C the same for every rule")


def _block(sl, name, j, width):
    s = sl[name]
    return slice(s.start + j * width, s.start + (j + 1) * width)


def _rules(rules, default, r, name):
    """Rule indices per vertex (default ``default``), checked against [0, r)."""
    if rules is None:
        return default
    rules = np.asarray(rules, dtype=int)
    if rules.shape != default.shape:
        raise ValueError(f"{name}: must have one rule per vertex")
    if rules.min() < 0 or rules.max() >= r:
        raise ValueError(f"{name}: rule indices must lie in [0, {r})")
    return rules


class _Loop:
    """The checked data of one lifting: sizes, layout, gains' input maps, the disturbance."""

    def __init__(self, plant, smoothing, sensor_matrix, downlink, uplink):
        self.n, self.m, self.p = plant.n_states, plant.n_inputs, plant.n_outputs
        self.Es = as_matrix(sensor_matrix, "sensor_matrix", (self.p, None))
        self.q = self.Es.shape[1]
        self.sec = smoothing is not None
        if self.sec:
            try:
                cA, cS = (np.asarray(c, dtype=float).ravel() for c in smoothing)
            except (TypeError, ValueError):
                raise ValueError("smoothing: must be (actuator coefficients, sensor "
                                 "coefficients) or None") from None
            if cA.size != cS.size or cA.size < 1:
                raise ValueError("smoothing: both coefficient sequences need the same length "
                                 f"d + 1 >= 1, got {cA.size} and {cS.size}")
            self.cA, self.cS, self.d = cA, cS, cA.size - 1
        else:
            self.d = 0
        self.law1 = _channel_law(downlink, "downlink")
        self.law2 = _channel_law(uplink, "uplink")
        self.dM1, self.dM2 = self.law1[2], self.law2[2]
        n, m, p, q = self.n, self.m, self.p, self.q
        self.mlag = max(self.d, self.dM1, self.dM2, 1) if self.sec else 0
        self.sl, o = {}, 0
        for name, s in (("x", n), ("xr", n), ("e", None), ("Da", m * self.mlag),
                        ("Ds", q * self.mlag), ("bu", m * self.dM1), ("by", p * self.dM2)):
            s = (n + (m + q) * (self.d + 1) if self.sec else n) if s is None else s
            self.sl[name] = slice(o, o + s)
            o += s
        self.N, self.nb = o, self.sl["e"].stop - self.sl["e"].start
        nv = n                      # process noise: one entry per state (G_v may be any n x nv)
        self.w = {}
        o = 0
        for name, s in (("v", nv), ("n", p), ("a", m), ("s", q), ("r", n)):
            self.w[name] = slice(o, o + s)
            o += s
        self.nw = o

    def controller_output(self, K, Kr):
        """u~(k) = Ku xi, the attack columns of K checked against the cancellation of (33)."""
        sl, n, m, q, d = self.sl, self.n, self.m, self.q, self.d
        Ku = np.zeros((m, self.N))
        Ku[:, sl["x"]] = -K[:, :n]
        Ku[:, sl["xr"]] = Kr
        Ku[:, sl["e"]] = K
        if self.sec:
            na = m * (d + 1)
            KFa = -K[:, n:n + na]
            KFs = -K[:, n + na:]
            lev_a = sum(KFa[:, m * l:m * (l + 1)] for l in range(d + 1))
            lev_s = sum(KFs[:, q * l:q * (l + 1)] for l in range(d + 1))
            if not np.allclose(lev_a, -np.eye(m), atol=1e-9):
                raise ValueError("K: the actuator-attack columns must sum to I over the lags "
                                 "(cancellation of f-hat_a, form (33)); got sum "
                                 f"{np.round(-lev_a, 6).tolist()}")
            if not np.allclose(lev_s, 0.0, atol=1e-9):
                raise ValueError("K: the sensor-attack columns must sum to 0 over the lags "
                                 "(the level of f_s is not fed back)")
            # F_a lag l = f(k) - sum_{j<l} Da_j
            for l in range(d + 1):
                for j in range(l):
                    Ku[:, _block(sl, "Da", j, m)] -= KFa[:, m * l:m * (l + 1)]
                    Ku[:, _block(sl, "Ds", j, q)] -= KFs[:, q * l:q * (l + 1)]
        return Ku

    def increment_sum(self, name, tau, width):
        """sum_{j < tau} of the increments ``name`` (Da or Ds) as a map from xi."""
        M = np.zeros((width, self.N))
        for j in range(tau):
            M[:, _block(self.sl, name, j, width)] += np.eye(width)
        return M

    def observer_model(self, plant, Gv):
        """The observer's model (25) as a TSModel (inputs u, delta_a, delta_s; the plant itself
        without smoothed models) and G-bar, the map of w into it (v, delta_a, delta_s columns)."""
        n, m, w = self.n, self.m, self.w
        Gbar = np.zeros((self.nb, self.nw))
        Gbar[:n, w["v"]] = Gv
        if not self.sec:
            return plant, Gbar
        obs = augment_with_attacks(plant, smoothed_attack(self.cA, m, plant.dt),
                                   smoothed_attack(self.cS, self.q, plant.dt), self.Es)
        Gbar[:, w["a"]] = obs.B[0][:, m:m + m]
        Gbar[:, w["s"]] = obs.B[0][:, m + m:]
        return obs, Gbar

    def innovation(self, C, Cbar, t2):
        """The observer's innovation y_p - C-bar X-hat = I_x xi + I_w w in uplink mode t2."""
        sl, w, p, q, N, sec = self.sl, self.w, self.p, self.q, self.N, self.sec
        # y_p - C-bar X-hat = y~(k-t2) - y~(k) + E_s (f_s(k-t2) - f_s(k)) + C-bar e + n
        I_x, I_w = np.zeros((p, N)), np.zeros((p, self.nw))
        if t2 > 0:
            I_x[:, _block(sl, "by", t2 - 1, p)] = np.eye(p)
            I_x[:, sl["x"]] -= C
            I_w[:, w["n"]] -= np.eye(p)
            if not sec:
                I_w[:, w["s"]] -= self.Es
        I_x[:, sl["e"]] += Cbar
        I_w[:, w["n"]] += np.eye(p)
        if sec:
            I_x -= self.Es @ self.increment_sum("Ds", t2, q)
        else:       # conventional: f_s is an input, the innovation gets E_s f_s(k)
            I_w[:, w["s"]] += self.Es
        return I_x, I_w

    def mode_terms(self, Ku, C, Cbar, Ar, t1, t2):
        """Of one delay mode: plant input S = u_p + f_a, input mismatch D = u_p - u, innovation
        I = y_p - C-bar X-hat (xi and w parts), and the vertex-free rows of B_theta."""
        sl, w, m, p, q, N, sec = self.sl, self.w, self.m, self.p, self.q, self.N, self.sec
        B = np.zeros((N, self.nw))
        # plant input s(k) = u_p + f_a = u~(k - tau1) + sum_{j<tau1} Da_j   (smoothed models)
        #               s(k) = u(k - tau1) + f_a(k)                         (conventional)
        if t1 == 0:
            U = Ku
        else:
            U = np.zeros((m, N))
            U[:, _block(sl, "bu", t1 - 1, m)] = np.eye(m)
        S_x, S_w = U.copy(), np.zeros((m, self.nw))
        D_x = U - Ku
        if sec:
            S_x += self.increment_sum("Da", t1, m)
            D_x += self.increment_sum("Da", t1, m)
        else:
            S_w[:, w["a"]] = np.eye(m)
        I_x, I_w = self.innovation(C, Cbar, t2)
        B[sl["xr"], w["r"]] = np.eye(self.n) - Ar
        if sec:     # attack increments
            B[_block(sl, "Da", 0, m), w["a"]] = np.eye(m)
            B[_block(sl, "Ds", 0, q), w["s"]] = np.eye(q)
        # buffers: u~(k) and y~(k) = C x + n (+ E_s f_s for the conventional loop)
        if self.dM2 > 0:
            B[_block(sl, "by", 0, p), w["n"]] = np.eye(p)
            if not sec:
                B[_block(sl, "by", 0, p), w["s"]] = self.Es
        return S_x, S_w, D_x, I_x, I_w, B

    def vertex(self, terms, plant, obs, Gbar, Gv, Lg, Ar, rule, orule):
        """The plant, reference and error rows of (A_theta, B_theta) at one vertex."""
        S_x, S_w, D_x, I_x, I_w, B0 = terms
        sl, w, N, n = self.sl, self.w, self.N, self.n
        Ad, Bd = plant[0][rule], plant[1][rule]
        Ab, Bb = obs[0][orule], obs[1][orule]
        A = np.zeros((N, N))
        Bv = B0.copy()
        A[sl["x"], sl["x"]] += Ad
        A[sl["x"]] += Bd @ S_x
        Bv[sl["x"]] += Bd @ S_w
        Bv[sl["x"], w["v"]] += Gv
        A[sl["xr"], sl["xr"]] = Ar
        # e(k+1) = A-bar e + B-bar (u_p - u) + G-bar w - L innov   (+ B f_a for conventional)
        A[sl["e"], sl["e"]] += Ab
        A[sl["e"]] += Bb @ D_x - Lg @ I_x
        Bv[sl["e"]] -= Lg @ I_w
        Bv[sl["e"], w["v"]] += Gbar[:, w["v"]]
        if orule != rule:
            # plant on rule i, observer on rule j: (A_i - A_j) x + (B_i - B_j)(u_p + f_a)
            e_x = slice(sl["e"].start, sl["e"].start + n)
            dB = Bd - plant[1][orule]
            A[e_x, sl["x"]] += Ad - plant[0][orule]
            A[e_x] += dB @ S_x
            Bv[e_x] += dB @ S_w
        if self.sec:
            Bv[sl["e"], w["a"]] += Gbar[:, w["a"]]
            Bv[sl["e"], w["s"]] += Gbar[:, w["s"]]
        else:
            Bv[sl["e"], w["a"]] += Bb
        return A, Bv

    def memory_rows(self, Ku, C, A):
        """The rows of A_theta of the attack-increment recursion and of the two buffers."""
        sl, m, p, q, d, mlag = self.sl, self.m, self.p, self.q, self.d, self.mlag
        if self.sec:
            for j in range(mlag):
                if j < d:
                    A[_block(sl, "Da", 0, m), _block(sl, "Da", j, m)] = \
                        -self.cA[j + 1:].sum() * np.eye(m)
                    A[_block(sl, "Ds", 0, q), _block(sl, "Ds", j, q)] = \
                        -self.cS[j + 1:].sum() * np.eye(q)
            for j in range(1, mlag):
                A[_block(sl, "Da", j, m), _block(sl, "Da", j - 1, m)] = np.eye(m)
                A[_block(sl, "Ds", j, q), _block(sl, "Ds", j - 1, q)] = np.eye(q)
        if self.dM1 > 0:
            A[_block(sl, "bu", 0, m)] = Ku
            for j in range(1, self.dM1):
                A[_block(sl, "bu", j, m), _block(sl, "bu", j - 1, m)] = np.eye(m)
        if self.dM2 > 0:
            A[_block(sl, "by", 0, p), sl["x"]] = C
            for j in range(1, self.dM2):
                A[_block(sl, "by", j, p), _block(sl, "by", j - 1, p)] = np.eye(p)

    def input_names(self):
        m, q = self.m, self.q
        kind = ("delta_a", "delta_s") if self.sec else ("f_a", "f_s")
        return (tuple(f"v{i}" for i in range(self.n)) + tuple(f"n{i}" for i in range(self.p))
                + tuple(f"{kind[0]}{i + 1}" for i in range(m))
                + ((kind[1],) if q == 1 else tuple(f"{kind[1]}{i + 1}" for i in range(q)))
                + tuple(f"r{i}" for i in range(self.n)))


def secure_tracking_loop(plant: TSModel, K, Kr, L, *, sensor_matrix, reference_matrix,
                         process_gain, Ce, Ct, smoothing=None, noise=None,
                         downlink=(0.0, 0, 0), uplink=(0.0, 0, 0), vertices=None,
                         observer_rules=None, controller_rules=None) -> LiftedLoop:
    """Lift the paper's secure observer-based tracking loop of a T-S plant (module doc).

    Parameters
    ----------
    plant : TSModel
        Discrete-time, D = 0, one output matrix C for all rules (n states, m inputs, p
        outputs, r rules).
    K : array_like (r, m, n-bar) or (1, m, n-bar)
        Gain on the observer state X-hat (n-bar = n + (m + q)(d + 1) with smoothed models,
        else n); u = -K_j X-hat + K_r,j X_r. For tracking with cancellation
        K = [K_t, I, 0, ..., 0] (I on f_a's current lag; :func:`cancelling_gain`).
    Kr : array_like (r, m, n) or (1, m, n)
        Gain on the reference state (K_t for u = -K_t (x-hat - X_r) - f-hat_a).
    L : array_like (r, n-bar, p) or (1, n-bar, p)
        Observer gains.
    sensor_matrix : array_like (p, q)
        E_s: the sensor attack f_s (q signals) enters y as E_s f_s.
    reference_matrix : array_like (n, n)
        A_r of the reference model (13).
    process_gain : array_like (n, n)
        G_v: the process noise v enters x(k+1) as G_v v.
    Ce, Ct : array_like (ze, n-bar), (zt, n)
        Performance output z = [C_e e; C_t (x - X_r)].
    smoothing : (sequence, sequence), optional
        Coefficients (a_0..a_d), (b_0..b_d) of the smoothed actuator and sensor attack models
        (:func:`smoothed_attack`): the observer estimates them and K cancels f-hat_a. None:
        the observer has no attack states, f_a and f_s are inputs of w.
    noise : array_like (n, n), optional
        Wiener term: x(k+1) gets noise x dW, E dW^2 = dt (default none).
    downlink, uplink : (p, d_min, d_max)
        Delay law of each link (:func:`~qsec.ts.lifted.bernoulli_delay_modes`).
    vertices : sequence of int, optional
        Plant rules to assemble (default all).
    observer_rules, controller_rules : sequence of int, optional
        The observer's rule (of A-bar, B-bar and L; default the plant's) and the controller's
        rule (of K, K_r; default the observer's) at each vertex: with rule-dependent gains the
        triples (i, j, k) are the vertices of the blended loop.

    Returns
    -------
    LiftedLoop
        ``slices`` of xi (x, xr, e, Da, Ds, bu, by), ``input_names`` of w.

    Raises
    ------
    ValueError
        A wrong shape, model or delay law, or attack columns of K that do not cancel the
        level of f_a, naming the argument.

    Examples
    --------
    A scalar plant under a smoothed (d = 1) actuator and sensor attack, half the
    measurements one sample late:

    >>> import control
    >>> plant = TSModel([control.ss([[0.9]], [[0.1]], [[1.0]], [[0.0]], 0.01)])
    >>> loop = secure_tracking_loop(
    ...     plant, [[[2.0, 1.0, 0.0, 0.0, 0.0]]], [[[2.0]]], [[[0.5], [0.1], [0.0], [0.2], [0.0]]],
    ...     sensor_matrix=[[1.0]], reference_matrix=[[0.5]], process_gain=[[0.01]],
    ...     Ce=np.eye(5), Ct=[[1.0]], smoothing=([1.5, -0.5], [1.5, -0.5]), uplink=(0.5, 1, 1))
    >>> loop.size()["states"], loop.input_names
    (10, ('v0', 'n0', 'delta_a1', 'delta_s', 'r0'))
    """
    _checked_plant(plant)
    Cs = plant.C
    lp = _Loop(plant, smoothing, sensor_matrix, downlink, uplink)
    n, m, p, r, nb, h = lp.n, lp.m, lp.p, plant.n_rules, lp.nb, float(plant.dt)
    K = _stack(K, "K", r, m, nb)
    Kr = _stack(Kr, "Kr", r, m, n)
    L = _stack(L, "L", r, nb, p)
    Ar = as_matrix(reference_matrix, "reference_matrix", (n, n))
    Gv = as_matrix(process_gain, "process_gain", (n, n))
    Ce = as_matrix(Ce, "Ce", (None, nb))
    Ct = as_matrix(Ct, "Ct", (None, n))
    E = np.zeros((n, n)) if noise is None else as_matrix(noise, "noise", (n, n))
    vertices = np.arange(r) if vertices is None else np.asarray(vertices, dtype=int)
    if vertices.ndim != 1 or vertices.size == 0 or vertices.min() < 0 or vertices.max() >= r:
        raise ValueError(f"vertices: rule indices must lie in [0, {r})")
    orules = _rules(observer_rules, vertices, r, "observer_rules")
    crules = _rules(controller_rules, orules, r, "controller_rules")
    obs, Gbar = lp.observer_model(plant, Gv)
    obs_AB, Cbar = (obs.A, np.ascontiguousarray(obs.B[:, :, :m])), obs.C[0]
    C = Cs[0]
    plant_AB = (plant.A, plant.B)
    # one controller output map per distinct controller rule (common gains: the same map)
    Ku = {int(k): lp.controller_output(K[k], Kr[k]) for k in np.unique(crules)}
    modes1 = bernoulli_delay_modes(*lp.law1)
    modes2 = bernoulli_delay_modes(*lp.law2)
    modes = [(t1, t2, q1 * q2) for t1, q1 in modes1 for t2, q2 in modes2]
    Aout = np.zeros((vertices.size, len(modes), lp.N, lp.N))
    Bout = np.zeros((vertices.size, len(modes), lp.N, lp.nw))
    for t, (t1, t2, _) in enumerate(modes):
        terms = {k: lp.mode_terms(Kk, C, Cbar, Ar, t1, t2) for k, Kk in Ku.items()}
        for v_i, (rule, orule, crule) in enumerate(zip(vertices, orules, crules)):
            A, Bv = lp.vertex(terms[int(crule)], plant_AB, obs_AB, Gbar, Gv, L[orule], Ar,
                              rule, orule)
            lp.memory_rows(Ku[int(crule)], C, A)
            Aout[v_i, t] = A
            Bout[v_i, t] = Bv
    Wm = np.zeros((lp.N, lp.N))
    Wm[lp.sl["x"], lp.sl["x"]] = E
    Wm[lp.sl["e"].start:lp.sl["e"].start + n, lp.sl["x"]] = E
    ze = Ce.shape[0]
    Cz = np.zeros((ze + Ct.shape[0], lp.N))
    Cz[:ze, lp.sl["e"]] = Ce
    Cz[ze:, lp.sl["x"]] = Ct
    Cz[ze:, lp.sl["xr"]] = -Ct
    return LiftedLoop(A=Aout, B=Bout, W=Wm, Cz=Cz, probabilities=np.array([q for *_, q in modes]),
                      modes=[(a, b) for a, b, _ in modes], vertices=vertices, h=h,
                      slices=lp.sl, input_names=lp.input_names(), attack_states=lp.sec)
