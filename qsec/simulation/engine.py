"""Monte Carlo simulation of the networked, attacked, stochastic closed loop.

Per step k, for every Monte Carlo run (one compiled numba kernel, :func:`_closed_loop`,
runs after runs; its compilation is cached on disk next to this module):

1. fuzzy bases h(z-hat(k)) from the observer state (premises z2, phi, phi', theta, theta');
2. controller (34): U(k) = U0 + sum_j h_j (K1_j X-hat + K2_j (X-hat - X-bar_r));
3. downlink (5): U_p(k) = (1 - delta) U(k) + delta U(k - tau_1);
4. sensor (6): Y(k) = C X + n + D f_s, uplink (4): Y_p(k) = (1 - beta) Y(k) + beta Y(k - tau_2);
5. plant (6), Euler-Maruyama: X(k+1) = X + h (f + g (U_p + f_a) + v) + sigma(X) dW;
6. observer (32): X-hat(k+1) = sum_i h_i (A-bar_i X-hat + B-bar_i (U - U0) + L_i (Y_p - C-bar_i X-hat));
7. reference model (13): X_r(k+1) = A_r X_r + (I - A_r) r(k).

The random realization (noise, Wiener increments, torque attacks, Bernoulli draws and
delays) comes from one seeded generator per run (``SeedSequence(seed).spawn(runs)``), so
run r is the same whether it is simulated alone or among 1000. A run diverges when a
state is non-finite or leaves ``divergence_bound``; it is then stopped, flagged in
``diverged``/``divergence_step`` and its samples after divergence are NaN. Each run is
computed from its own draws only, so its numbers are the same bit for bit whatever the
chunking. This module
never imports the LMI machinery.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit

from qsec.model import attacks as attack_signals
from qsec.model import fuzzy
from qsec.simulation import metrics
from qsec.model import quadrotor
from qsec.model import reference
from qsec.model.augmented import augmented_models
from qsec.gains import ObserverBasedDesign
from qsec.model.network import ChannelRealization, draw_channel
from qsec.model.params import Setup

__all__ = ["Realization", "draw_realization", "disturbance", "SimulationResult", "simulate",
           "BlendedOperator", "DEFAULT_DIVERGENCE_BOUND", "initial_states", "scenario_signals"]

DEFAULT_DIVERGENCE_BOUND = np.array([1e3, 1e3, 1e3, 1e3, 1e3, 1e3,
                                     np.pi / 2, 1e3, np.pi / 2, 1e3, 1e3, 1e3])
"""|x| beyond these (positions, velocities 1e3; |phi|, |theta| >= pi/2, where the
model (1) stops being valid) marks a run as diverged."""


@dataclass(frozen=True, eq=False)
class Realization:
    """The random draws of ``runs`` Monte Carlo runs of ``steps`` steps.

    Arrays have shape (runs, steps, ...). ``measurement_noise`` is already scaled by
    ``measurement_noise_std``; ``torque_attack_noise`` is standard normal (scaled by
    ``torque_attack_std`` when f_a is formed).
    """

    seed: int | np.random.SeedSequence
    runs: int
    steps: int
    measurement_noise: np.ndarray
    wiener: np.ndarray
    torque_attack_noise: np.ndarray
    downlink: ChannelRealization
    uplink: ChannelRealization

    def subset(self, runs) -> "Realization":
        """The realization of a slice/array of runs."""
        idx = np.arange(self.runs)[runs]
        return Realization(seed=self.seed, runs=len(idx), steps=self.steps,
                           measurement_noise=self.measurement_noise[idx],
                           wiener=self.wiener[idx],
                           torque_attack_noise=self.torque_attack_noise[idx],
                           downlink=ChannelRealization(self.downlink.delayed[idx],
                                                       self.downlink.delay[idx]),
                           uplink=ChannelRealization(self.uplink.delayed[idx],
                                                     self.uplink.delay[idx]))


def draw_realization(setup: Setup, runs: int = 1, seed: int | np.random.SeedSequence = 0,
                     steps: int | None = None, first_run: int = 0) -> Realization:
    """Draw the random realization of runs ``first_run .. first_run + runs - 1``.

    Run r uses ``numpy.random.default_rng(SeedSequence(seed).spawn(first_run + runs)[r])``
    and draws, in this order: measurement noise (steps, 6), Wiener increments (steps,),
    torque-attack normals (steps, 3), downlink occurrences and delays, uplink occurrences
    and delays.

    Parameters
    ----------
    setup : Setup
    runs : int
    seed : int or numpy.random.SeedSequence
        A SeedSequence (e.g. one child per grid point of a sweep) is used through its
        entropy and spawn key only, so passing the same one twice gives the same draws.
    steps : int, optional
        Default ``setup.horizon.steps``.
    first_run : int
        Index of the first run (lets a large Monte Carlo be drawn in chunks).

    Returns
    -------
    Realization
    """
    if int(runs) != runs or runs < 1:
        raise ValueError(f"runs: must be a positive integer, got {runs}")
    root = _seed_sequence(seed)
    steps = setup.horizon.steps if steps is None else int(steps)
    if steps < 1:
        raise ValueError(f"steps: must be >= 1, got {steps}")
    children = root.spawn(first_run + runs)[first_run:]
    h = setup.h
    std = setup.noise.measurement_noise_std
    net = setup.network
    noise = np.empty((runs, steps, 6))
    wiener = np.empty((runs, steps))
    torque = np.empty((runs, steps, 3))
    dl_on = np.empty((runs, steps), dtype=bool)
    dl_tau = np.empty((runs, steps), dtype=np.int64)
    ul_on = np.empty((runs, steps), dtype=bool)
    ul_tau = np.empty((runs, steps), dtype=np.int64)
    for r, child in enumerate(children):
        rng = np.random.default_rng(child)
        noise[r] = std * rng.standard_normal((steps, 6))
        wiener[r] = np.sqrt(h) * rng.standard_normal(steps)
        torque[r] = rng.standard_normal((steps, 3))
        dl = draw_channel(rng, net.downlink_delay_probability, net.downlink_delay_bounds, steps)
        ul = draw_channel(rng, net.uplink_delay_probability, net.uplink_delay_bounds, steps)
        dl_on[r], dl_tau[r], ul_on[r], ul_tau[r] = dl.delayed, dl.delay, ul.delayed, ul.delay
    return Realization(seed=seed if isinstance(seed, np.random.SeedSequence) else int(seed),
                       runs=runs, steps=steps, measurement_noise=noise,
                       wiener=wiener, torque_attack_noise=torque,
                       downlink=ChannelRealization(dl_on, dl_tau),
                       uplink=ChannelRealization(ul_on, ul_tau))


def _seed_sequence(seed) -> np.random.SeedSequence:
    """A fresh SeedSequence for ``seed`` (spawning is stateful, so a given one is copied)."""
    if isinstance(seed, np.random.SeedSequence):
        return np.random.SeedSequence(seed.entropy, spawn_key=seed.spawn_key,
                                      pool_size=seed.pool_size)
    if int(seed) != seed or seed < 0:
        raise ValueError(f"seed: must be a non-negative integer or a SeedSequence, got {seed}")
    return np.random.SeedSequence(int(seed))


def disturbance(steps: int, setup: Setup) -> np.ndarray:
    """External disturbance v(kh) of Section V, shape (steps, 12).

    v = a [0, sin, 0, sin, 0, sin, 0, c cos, 0, c cos, 0, c cos] with a = 0.01, c = 0.01.
    """
    nz = setup.noise
    t = np.arange(steps) * setup.h
    s, c = np.sin(nz.disturbance_frequency * t), np.cos(nz.disturbance_frequency * t)
    v = np.zeros((steps, 12))
    v[:, [1, 3, 5]] = s[:, None]
    v[:, [7, 9, 11]] = nz.angular_disturbance_factor * c[:, None]
    return nz.disturbance_amplitude * v


def scenario_signals(setup: Setup, steps: int | None = None) -> dict:
    """Deterministic signals of the paper's scenario: r, v, f_a,1, f_s and X_r.

    Returns
    -------
    dict with 'r' (steps, 12), 'v' (steps, 12), 'thrust_attack' (steps,), 'fs' (steps, 1),
    'xr' (steps + 1, 12).
    """
    steps = setup.horizon.steps if steps is None else steps
    r = reference.reference_input(steps, setup)
    return {"r": r, "v": disturbance(steps, setup),
            "thrust_attack": attack_signals.thrust_attack(steps, setup.h, setup.attacks),
            "fs": attack_signals.sensor_attack(steps, setup.h, setup.attacks),
            "xr": reference.reference_trajectory(r, setup)}


def initial_states(setup: Setup, n_observer: int):
    """(X(0), X-hat(0)): printed plant parts, attack states padded with zero (Assumption 2)."""
    x0 = np.array(setup.initial.plant_state)
    xhat0 = np.zeros(n_observer)
    xhat0[:12] = setup.initial.observer_state
    return x0, xhat0


class BlendedOperator:
    """y = sum_i w_i M_i z for a stack M (rules, p, q), packed for the compiled engine.

    M_i = M_0 + Delta_i: M_0 is applied once (dense or as sparse rows), and only the entries
    where some Delta_i is non-zero are blended, as sum_i w_i Delta_i (Delta is taken against
    M_0, not a rounded mean, so entries equal across rules are exact; sum_i w_i = 1 is used),
    skipping the rules with w_i = 0 (most of them: outside the operating points the grades
    saturate at 0 or 1). Identical stacks cost one product.
    """

    def __init__(self, stack):
        S = np.asarray(stack, dtype=float)
        if S.ndim == 2:
            S = S[None]
        self.rules, self.p, self.q = S.shape
        base = S[0]
        # Tall operators (the observer) run fastest dense, column by column (out += z_c M[:, c]
        # vectorizes over the rows); short ones (the controller, 4 rows) as sparse rows. Either
        # way each row sums its terms in ascending column order (the same numbers for finite z).
        dense = self.p >= 8
        rows, cols = np.nonzero(base) if not dense else (np.zeros(0, int), np.zeros(0, int))
        self.indptr = np.searchsorted(rows, np.arange(self.p + 1)).astype(np.int64)
        self.indices = cols.astype(np.int64)
        self.values = np.ascontiguousarray(base[rows, cols])
        self.dense_T = np.ascontiguousarray(base.T if dense else np.zeros((0, self.p)))
        delta = S - base
        # column-major, so that consecutive entries update different rows (no store-to-load
        # chain); each row still adds its entries in ascending column order
        v_cols, v_rows = np.nonzero((delta != 0).any(axis=0).T)
        self.varying = self.rules > 1 and v_rows.size > 0
        self.varying_rows = v_rows.astype(np.int64)
        self.varying_cols = v_cols.astype(np.int64)
        self.varying_values = np.ascontiguousarray(delta[:, v_rows, v_cols])    # (M, entries)

    @property
    def packed(self) -> tuple:
        """The arrays the compiled kernels take, in their argument order."""
        return (self.indptr, self.indices, self.values, self.dense_T, self.varying_rows,
                self.varying_cols, self.varying_values)

    def apply(self, w, z):
        """w: (R, M) fuzzy bases (ignored for a constant stack); z: (R, q). Returns (R, p)."""
        z = np.ascontiguousarray(z, dtype=float)
        w = None if w is None else np.ascontiguousarray(w, dtype=float)
        out = np.empty((z.shape[0], self.p))
        if w is None or self.rules == 1:
            w = np.zeros((z.shape[0], max(self.rules, 1)))
        scratch = np.empty(self.varying_rows.size)
        for r in range(z.shape[0]):
            _blend_apply(*self.packed, w[r], z[r], out[r], scratch)
        return out


@dataclass(eq=False)
class SimulationResult:
    """Arrays of a batched closed-loop simulation.

    Trajectory arrays (present when ``trajectories`` was requested) have shape
    (runs, steps + 1, ...) for states and (runs, steps, ...) for signals; ``t`` has
    steps + 1 samples. Per-step squared errors (runs, steps + 1) are always kept, so
    MISE/MITSE are available for every run.
    """

    setup: Setup
    design_name: str
    t: np.ndarray
    xr: np.ndarray
    fs: np.ndarray
    diverged: np.ndarray
    divergence_step: np.ndarray
    tracking_sq: np.ndarray
    estimation_sq: np.ndarray
    attack_sq: np.ndarray
    weighted_error: np.ndarray
    disturbance_energy: np.ndarray
    reference_energy: np.ndarray
    attack_states: bool
    x: np.ndarray | None = None
    xhat: np.ndarray | None = None
    u: np.ndarray | None = None
    up: np.ndarray | None = None
    y: np.ndarray | None = None
    yp: np.ndarray | None = None
    fa: np.ndarray | None = None
    realization: Realization | None = None
    info: dict = field(default_factory=dict)

    @property
    def runs(self) -> int:
        return self.diverged.shape[0]

    def mise(self, kind: str = "tracking") -> np.ndarray:
        """Running MISE per run, shape (runs, steps + 1); kind in tracking/estimation/attack."""
        return metrics.mise(self._sq(kind))

    def mitse(self, kind: str = "tracking") -> np.ndarray:
        """Running MITSE per run, shape (runs, steps + 1)."""
        return metrics.mitse(self._sq(kind), self.setup.h)

    def _sq(self, kind):
        try:
            return {"tracking": self.tracking_sq, "estimation": self.estimation_sq,
                    "attack": self.attack_sq}[kind]
        except KeyError:
            raise ValueError(f"kind: must be 'tracking', 'estimation' or 'attack', got {kind!r}")

    def require_converged(self):
        """Raise ``RuntimeError`` naming the diverged runs, if any."""
        if self.diverged.any():
            bad = np.flatnonzero(self.diverged)
            raise RuntimeError(f"{self.design_name}: {bad.size} of {self.runs} runs diverged "
                               f"(runs {bad[:10].tolist()}..., first at step "
                               f"{int(self.divergence_step[bad].min())})")

    def summary(self):
        """Per-run table: diverged, divergence step, final MISE/MITSE, energies.

        For a diverged run every sum is NaN (a partial sum up to the divergence would look
        like a result); filter on ``diverged``.
        """
        import pandas as pd
        with np.errstate(invalid="ignore"):
            table = pd.DataFrame({
                "run": np.arange(self.runs), "diverged": self.diverged,
                "divergence_step": self.divergence_step,
                "MISE_T": self.tracking_sq.sum(axis=1),
                "MITSE_T": (self.tracking_sq * self.t).sum(axis=1),
                "MISE_O": self.estimation_sq.sum(axis=1),
                "MITSE_O": (self.estimation_sq * self.t).sum(axis=1),
                "MISE_a": self.attack_sq.sum(axis=1),
                "MITSE_a": (self.attack_sq * self.t).sum(axis=1),
                "weighted_error_energy": self.weighted_error.sum(axis=1),
                "disturbance_energy": self.disturbance_energy.sum(axis=1),
                "reference_energy": self.reference_energy.sum(axis=1),
            })
        table.loc[self.diverged, table.columns[3:]] = np.nan
        return table

    def to_pandas(self, run: int = 0):
        """One run as a DataFrame with named columns (needs trajectories).

        Columns: t; the 12 states; ``<state>_hat``; ``<state>_ref``; U (F, tau_*); U_p
        (``<input>_p``); measured outputs ``y_*`` and received ``yp_*``; attacks f_a1..f_a4,
        f_s and their estimates (with attack states); delta, tau1, beta, tau2.
        Signal columns are NaN at the last sample (they exist for k < steps).
        """
        import pandas as pd
        if self.x is None:
            raise ValueError("to_pandas: this result kept no trajectories (simulate(..., "
                             "trajectories=True))")
        if not 0 <= run < self.runs:
            raise ValueError(f"run: must be in [0, {self.runs}), got {run}")
        n1 = self.t.size
        cols = {"t": self.t}

        def pad(a):
            out = np.full((n1,) + a.shape[1:], np.nan)
            out[:a.shape[0]] = a
            return out

        for i, nm in enumerate(quadrotor.STATE_NAMES):
            cols[nm] = self.x[run, :, i]
        for i, nm in enumerate(quadrotor.STATE_NAMES):
            cols[f"{nm}_hat"] = self.xhat[run, :, i]
        for i, nm in enumerate(quadrotor.STATE_NAMES):
            cols[f"{nm}_ref"] = self.xr[:, i]
        for i, nm in enumerate(quadrotor.INPUT_NAMES):
            cols[nm] = pad(self.u[run, :, i])
        for i, nm in enumerate(quadrotor.INPUT_NAMES):
            cols[f"{nm}_p"] = pad(self.up[run, :, i])
        for i, nm in enumerate(quadrotor.OUTPUT_NAMES):
            cols[f"y_{nm}"] = pad(self.y[run, :, i])
        for i, nm in enumerate(quadrotor.OUTPUT_NAMES):
            cols[f"yp_{nm}"] = pad(self.yp[run, :, i])
        for i in range(4):
            cols[f"f_a{i + 1}"] = pad(self.fa[run, :, i])
        cols["f_s"] = pad(self.fs[:, 0])
        if self.attack_states:
            na = 4 * (self.setup.lag + 1)
            for i in range(4):
                cols[f"f_a{i + 1}_hat"] = self.xhat[run, :, 12 + i]
            cols["f_s_hat"] = self.xhat[run, :, 12 + na]
        if self.realization is not None:
            rz = self.realization
            cols["delta"] = pad(rz.downlink.delayed[run].astype(float))
            cols["tau1"] = pad(rz.downlink.delay[run].astype(float))
            cols["beta"] = pad(rz.uplink.delayed[run].astype(float))
            cols["tau2"] = pad(rz.uplink.delay[run].astype(float))
        return pd.DataFrame(cols)


def simulate(setup: Setup, design: ObserverBasedDesign, runs: int = 1, seed: int = 0,
             realization: Realization | None = None, steps: int | None = None,
             trajectories: bool | None = None, chunk: int = 100,
             divergence_bound=None) -> SimulationResult:
    """Simulate the networked closed loop (6), (32), (34) for ``runs`` Monte Carlo runs.

    Parameters
    ----------
    setup : Setup
    design : ObserverBasedDesign
        Any fuzzy or common gains, with or without attack states.
    runs : int
        Number of Monte Carlo runs (ignored when ``realization`` is given).
    seed : int or numpy.random.SeedSequence
        Seed of the realization (see :func:`draw_realization`).
    realization : Realization, optional
        Reuse given draws (e.g. the same ones for two designs).
    steps : int, optional
        Default ``setup.horizon.steps`` (6000 for the paper).
    trajectories : bool, optional
        Keep full trajectories (default: when runs <= 20).
    chunk : int
        Runs drawn and simulated per kernel call (bounds memory; changes no number).
    divergence_bound : array_like (12,), optional
        Default :data:`DEFAULT_DIVERGENCE_BOUND`.

    Returns
    -------
    SimulationResult
    """
    if design.attack_states and design.lag != setup.lag:
        raise ValueError(f"design.lag: the design was made for d = {design.lag}, the setup has "
                         f"d = {setup.lag}")
    if realization is None:
        steps = setup.horizon.steps if steps is None else int(steps)
        draw = lambda first, count: draw_realization(setup, count, seed, steps, first)  # noqa: E731
        total = int(runs)
        if total < 1:
            raise ValueError(f"runs: must be a positive integer, got {runs}")
    else:
        if steps is not None and steps != realization.steps:
            raise ValueError(f"steps: {steps} differs from the realization's {realization.steps}")
        steps = realization.steps
        total = realization.runs
        draw = lambda first, count: realization.subset(slice(first, first + count))  # noqa: E731
    if trajectories is None:
        trajectories = total <= 20
    bound = DEFAULT_DIVERGENCE_BOUND if divergence_bound is None else np.asarray(divergence_bound)
    if bound.shape != (12,):
        raise ValueError("divergence_bound: must have 12 entries")
    signals = scenario_signals(setup, steps)
    models = augmented_models(setup, attack_states=design.attack_states)
    engine = _Engine(setup, design, models, signals, bound)
    parts, drawn = [], []
    for first in range(0, total, chunk):
        rz = draw(first, min(chunk, total - first))
        if trajectories:
            drawn.append(rz)
        parts.append(engine.run(rz, trajectories))
    # the draws behind kept trajectories stay available (Fig. 10 plots the delays)
    if realization is not None:
        keep_realization = realization
    elif trajectories:
        keep_realization = drawn[0] if len(drawn) == 1 else _concat_realizations(drawn)
    else:
        keep_realization = None
    merged = {k: (np.concatenate([p[k] for p in parts]) if parts[0][k] is not None else None)
              for k in parts[0]}
    t = np.arange(steps + 1) * setup.h
    return SimulationResult(setup=setup, design_name=design.name, t=t, xr=signals["xr"],
                            fs=signals["fs"], attack_states=design.attack_states,
                            realization=keep_realization, **merged)


def _concat_realizations(parts):
    cat = np.concatenate
    return Realization(seed=parts[0].seed, runs=sum(p.runs for p in parts), steps=parts[0].steps,
                       measurement_noise=cat([p.measurement_noise for p in parts]),
                       wiener=cat([p.wiener for p in parts]),
                       torque_attack_noise=cat([p.torque_attack_noise for p in parts]),
                       downlink=ChannelRealization(cat([p.downlink.delayed for p in parts]),
                                                   cat([p.downlink.delay for p in parts])),
                       uplink=ChannelRealization(cat([p.uplink.delayed for p in parts]),
                                                 cat([p.uplink.delay for p in parts])))


def _plant_constants(quad, h: float) -> np.ndarray:
    """Constants of the compiled Euler-Maruyama step :func:`_plant_step`, one float array.

    [h/m, then per axis pair i = 0..5 the diagonal 1 + h a_ii of the velocity/rate row, then
    h/J_phi, h/J_theta, h/J_psi, then h (J_theta - J_psi)/J_phi, h (J_psi - J_phi)/J_theta,
    h (J_phi - J_theta)/J_psi (gyroscopic products), then the Wiener gain].
    """
    m = quad.mass
    jp, jt, js = quad.inertia
    damping = [c / m for c in quad.translational_damping] + [
        quad.rotational_damping[0] / jp, quad.rotational_damping[1] / jt,
        quad.rotational_damping[2] / js]
    return np.array([h / m] + [1.0 - h * c for c in damping] + [h / jp, h / jt, h / js]
                    + [h * ((jt - js) / jp), h * ((js - jp) / jt), h * ((jp - jt) / js)]
                    + [quad.wiener_gain, h])


@njit(cache=True)
def _plant_step(x, u, hv, gdw, c, out):
    """out = X + h (f(X) + g(X) u + v) + sigma(X) dW for one state, eq. (6).

    ``hv`` is h v + [0, .., -h g, .., 0] (gravity folded in), ``gdw`` the Wiener gain times
    dW, ``c`` from :func:`_plant_constants`. The same arithmetic as
    :func:`qsec.quadrotor.euler_maruyama_step` up to rounding (tested).
    """
    h_over_m, h = c[0], c[14]
    for i in range(6):           # kinematics x_{2i} += h x_{2i+1}; damped velocities and rates
        out[2 * i] = x[2 * i] + h * x[2 * i + 1] + hv[2 * i]
        out[2 * i + 1] = c[1 + i] * x[2 * i + 1]
    out[1] += hv[1]
    out[3] += hv[3]
    out[5] += hv[5]
    out[7] = out[7] + c[7] * u[1] + hv[7]
    out[9] = out[9] + c[8] * u[2] + hv[9]
    out[11] = out[11] + c[9] * u[3] + hv[11]
    cf, sf = np.cos(x[6]), np.sin(x[6])
    ct, st = np.cos(x[8]), np.sin(x[8])
    cp, sp = np.cos(x[10]), np.sin(x[10])
    thrust = u[0] * h_over_m
    cfst_t = cf * st * thrust
    sf_t = sf * thrust
    out[1] += cfst_t * cp + sf_t * sp
    out[3] += cfst_t * sp - sf_t * cp
    out[5] += thrust * (cf * ct)
    out[7] += c[10] * x[9] * x[11]
    out[9] += c[11] * x[11] * x[7]
    out[11] += c[12] * x[7] * x[9]
    out[1] += x[1] * gdw
    out[3] += x[3] * gdw
    out[5] += x[5] * gdw


@njit(cache=True)
def _fuzzy_bases(xhat, premises, lower, inverse_span, w):
    """w_i = prod_q G_q(z_q) of :class:`qsec.fuzzy.FuzzyBases` at z = xhat[premises].

    Rule i is the binary number of its grades, first premise most significant
    (:func:`qsec.fuzzy.rule_table`), so w is the Kronecker product of the pairs
    [G^1_q, G^2_q]; built pair by pair, each w_i is still the left-to-right product
    G_1 G_2 ... G_5 (the same rounding as ``FuzzyBases``) at half the multiplications.
    """
    size = 1
    w[0] = 1.0
    for q in range(premises.size):
        g2 = (xhat[premises[q]] - lower[q]) * inverse_span[q]
        if g2 < 0.0:              # written out (not min/max) so that NaN stays NaN, as np.clip
            g2 = 0.0
        elif g2 > 1.0:
            g2 = 1.0
        g1 = 1.0 - g2
        for i in range(size - 1, -1, -1):
            wi = w[i]
            if q == 0:            # the first grade is not multiplied by 1.0 in FuzzyBases
                w[2 * i], w[2 * i + 1] = g1, g2
            else:
                w[2 * i], w[2 * i + 1] = wi * g1, wi * g2
        size *= 2


@njit(cache=True)
def _blend_apply(indptr, indices, values, dense_T, v_rows, v_cols, v_values, w, z, out,
                 scratch):
    """out = M_0 z + sum_e (sum_i w_i Delta_i[e]) z[col e] of a :class:`BlendedOperator`."""
    if dense_T.shape[0] > 0:
        out[:] = 0.0
        for c in range(dense_T.shape[0]):
            zc = z[c]
            for r in range(out.size):           # contiguous: vectorized by LLVM
                out[r] += dense_T[c, r] * zc
    else:
        for r in range(out.size):
            acc = 0.0
            for j in range(indptr[r], indptr[r + 1]):
                acc += values[j] * z[indices[j]]
            out[r] = acc
    n_var = v_rows.size
    if n_var == 0:
        return
    scratch[:] = 0.0
    for i in range(1, v_values.shape[0]):       # Delta_0 = 0
        wi = w[i]
        if wi == 0.0:                           # adds exact zeros: skip
            continue
        for e in range(n_var):                  # contiguous: vectorized by LLVM
            scratch[e] += wi * v_values[i, e]
    for e in range(n_var):
        out[v_rows[e]] += scratch[e] * z[v_cols[e]]


@njit(cache=True)
def _receive(history, k, delayed, delay, received):
    """Eqs. (4)/(5): the packet sent at k - tau if delayed, else the one sent at k.

    ``history`` is a ring of the last d_M + 1 packets (slot k mod (d_M + 1)); slots not
    yet written are zero, the signal before k = 0 (Assumption 2).
    """
    slot = (k - delay) % history.shape[0] if delayed else k % history.shape[0]
    received[:] = history[slot]


@njit(cache=True)
def _closed_loop(x0, xhat0, u0, hv, sensor_offset, xr, feedforward, true_attack_fs,
                 noise, wiener, fa, dl_on, dl_delay, L1, ul_on, ul_delay, L2,
                 o_ptr, o_idx, o_val, o_den, o_vrow, o_vcol, o_vval,
                 c_ptr, c_idx, c_val, c_den, c_vrow, c_vcol, c_vval,
                 y_ptr, y_idx, y_val, y_den, y_vrow, y_vcol, y_vval, controller_reads_reference,
                 need_bases,
                 premises, lower, inverse_span, out_idx, plant, bound, q1, q2, lag,
                 actuator_coefficients, deterministic_energy,
                 keep, X, XH, U_s, UP_s, Y_s, YP_s,
                 tracking, estimation, attack, werr, energy, div_step):
    """The step loop of the closed loop (6), (32), (34), one run after the other.

    Each run is computed from its own draws only, so its numbers do not depend on which
    runs share the call (chunking invariance). Writes trajectories when ``keep``, and always
    the per-sample squared errors; a diverged run gets its step in ``div_step`` and NaN from
    there on.
    """
    R, T = noise.shape[0], noise.shape[1]
    n = xhat0.size
    n_att = n - 12
    na = 4 * (lag + 1)
    w = np.zeros(2 ** premises.size)
    x = np.empty(12)
    xhat = np.empty(n)
    x_new = np.empty(12)
    xhat_new = np.empty(n)
    z_c = np.empty(n + 12 if controller_reads_reference else n)
    z_o = np.empty(n + 10)
    u_dev = np.empty(4)
    up = np.empty(4)
    u_in = np.empty(4)
    yp = np.empty(6)
    yhat = np.empty(6)
    scratch_o = np.empty(o_vrow.size)
    scratch_c = np.empty(c_vrow.size)
    buf_u = np.empty((L1, 4))
    buf_y = np.empty((L2, 6))
    att = np.empty(max(n_att, 1))
    for r in range(R):
        x[:] = x0
        xhat[:] = xhat0
        buf_u[:] = 0.0                 # signals before k = 0 are zero (Assumption 2)
        buf_y[:] = 0.0
        div_step[r] = -1
        # disturbance energy |v|^2 + |delta_s|^2 (given) + |n|^2 + |delta_a|^2, delta_a of (7);
        # zero at k = T - 1 (no f(T)) and k = T; kept for diverged runs too (it is an input)
        for k in range(T + 1):
            if k == T:
                energy[r, k] = 0.0
                break
            e_n = 0.0
            for j in range(6):
                e_n += noise[r, k, j] * noise[r, k, j]
            e_a = 0.0
            if k < T - 1:
                for j in range(4):
                    pred = 0.0
                    for lg in range(lag + 1):
                        pred += actuator_coefficients[lg] * (fa[r, k - lg, j] if k >= lg else 0.0)
                    da = fa[r, k + 1, j] - pred
                    e_a += da * da
            energy[r, k] = (deterministic_energy[k] + e_n) + e_a
        for k in range(T + 1):
            # squared errors of sample k: tracking X - X_r, estimation X - X-hat, attacks
            et, eo, ea, wsum = 0.0, 0.0, 0.0, 0.0
            for i in range(12):
                d_t = x[i] - xr[k, i]
                d_o = x[i] - xhat[i]
                et += d_t * d_t
                eo += d_o * d_o
                wsum += q1[i] * d_o * d_o + q2[i] * d_t * d_t
            if n_att > 0:
                for lg in range(lag + 1):     # F(k) = [f(k); ..; f(k - d)], f(T) := f(T - 1)
                    src = min(k - lg, T - 1)
                    for j in range(4):
                        att[4 * lg + j] = fa[r, src, j] if src >= 0 else 0.0
                    att[na + lg] = true_attack_fs[src] if src >= 0 else 0.0
                for i in range(n_att):
                    d_a = att[i] - xhat[12 + i]
                    ea += d_a * d_a
                    wsum += q1[12 + i] * d_a * d_a
            tracking[r, k] = et
            estimation[r, k] = eo
            attack[r, k] = ea
            werr[r, k] = wsum
            if keep:
                X[r, k] = x
                XH[r, k] = xhat
            if k == T:
                break
            # controller (34) on the fuzzy bases of the observer state
            if need_bases:
                _fuzzy_bases(xhat, premises, lower, inverse_span, w)
            z_c[:n] = xhat
            if controller_reads_reference:
                z_c[n:] = xr[k]
            _blend_apply(c_ptr, c_idx, c_val, c_den, c_vrow, c_vcol, c_vval, w, z_c, u_dev,
                         scratch_c)
            for j in range(4):
                u_dev[j] += feedforward[k, j]
            # downlink (5), then sensor (6) and uplink (4)
            for j in range(4):
                buf_u[k % L1, j] = u0[j] + u_dev[j]
            _receive(buf_u, k, dl_on[r, k], dl_delay[r, k], up)
            for j in range(6):
                buf_y[k % L2, j] = x[out_idx[j]] + (noise[r, k, j] + sensor_offset[k, j])
            _receive(buf_y, k, ul_on[r, k], ul_delay[r, k], yp)
            if keep:
                for j in range(4):
                    U_s[r, k, j] = buf_u[k % L1, j]
                    UP_s[r, k, j] = up[j]
                for j in range(6):
                    Y_s[r, k, j] = buf_y[k % L2, j]
                    YP_s[r, k, j] = yp[j]
            # plant (6), Euler-Maruyama, with the actuator attack on the received input
            for j in range(4):
                u_in[j] = up[j] + fa[r, k, j]
            _plant_step(x, u_in, hv[k], plant[13] * wiener[r, k], plant, x_new)
            # observer (32): sum_i h_i (A_i X-hat + B_i (U - U0) + L_i (Y_p - C X-hat))
            _blend_apply(y_ptr, y_idx, y_val, y_den, y_vrow, y_vcol, y_vval, w, xhat, yhat,
                         scratch_o)
            z_o[:n] = xhat
            z_o[n:n + 4] = u_dev
            for j in range(6):
                z_o[n + 4 + j] = yp[j] - yhat[j]
            _blend_apply(o_ptr, o_idx, o_val, o_den, o_vrow, o_vcol, o_vval, w, z_o, xhat_new,
                         scratch_o)
            # a non-finite X-hat reaches X through U one step later, so checking X suffices
            ok = True
            for i in range(12):
                if not abs(x_new[i]) <= bound[i]:
                    ok = False
            if not ok:
                div_step[r] = k + 1
                for kk in range(k + 1, T + 1):
                    tracking[r, kk] = np.nan
                    estimation[r, kk] = np.nan
                    attack[r, kk] = np.nan
                    werr[r, kk] = np.nan
                    if keep:
                        X[r, kk] = np.nan
                        XH[r, kk] = np.nan
                        if kk < T:
                            U_s[r, kk] = np.nan
                            UP_s[r, kk] = np.nan
                            Y_s[r, kk] = np.nan
                            YP_s[r, kk] = np.nan
                break
            x[:] = x_new
            xhat[:] = xhat_new


class _Engine:
    """Precomputed operators of one (setup, design) pair; ``run`` simulates a chunk of runs.

    The step loop is one compiled kernel (:func:`_closed_loop`, numba, cached on disk):
    per step and run about 1e3 multiply-adds with common gains, where the numpy engine it
    replaced spent its time in about 40 small numpy calls. Set ``NUMBA_DISABLE_JIT=1`` to run
    the same code as plain Python (slow; for debugging).
    """

    def __init__(self, setup, design, models, signals, bound):
        self.setup = setup
        self.signals = signals
        self.bound = np.ascontiguousarray(bound, dtype=float)
        n = models.n_states
        self.n = n
        C = models.C
        if np.any(C != C[0]):
            raise ValueError("augmented models: C-bar_i must not vary with i")
        M = max(models.A.shape[0], design.L.shape[0])
        Mk = design.K1.shape[0]
        if M not in (1, fuzzy.N_RULES) or Mk not in (1, fuzzy.N_RULES):
            raise ValueError(f"design: gains must be common (1) or per rule ({fuzzy.N_RULES})")
        A = np.broadcast_to(models.A, (M,) + models.A.shape[1:])
        B = np.broadcast_to(models.B, (M,) + models.B.shape[1:])
        Lg = np.broadcast_to(design.L, (M,) + design.L.shape[1:])
        # (32) as printed: A_i X-hat + B_i (U - U0) + L_i (Y_p - C X-hat), one operator on
        # [X-hat, U - U0, innovation] (the innovation keeps per-rule L at 6 columns)
        self.observer = BlendedOperator(np.concatenate([A, B, Lg], axis=2))
        self.output_map = BlendedOperator(C[0])
        self.reference_gain = BlendedOperator(-design.K2[:, :, :12])
        self.reference_feedback = -design.K2[0, :, :12]       # used when K2 is common
        if self.reference_gain.varying:     # per-rule K2: one operator on [X-hat, X_r]
            self.controller = BlendedOperator(np.concatenate(
                [design.K_total, -design.K2[:, :, :12]], axis=2))
        else:
            self.controller = BlendedOperator(design.K_total)
        self.u0 = quadrotor.hover_input(setup.quadrotor)
        self.q1 = setup.weights.estimation_diagonal(n)
        self.q2 = setup.weights.tracking_diagonal()
        self.lag = setup.lag
        self.plant = _plant_constants(setup.quadrotor, setup.h)
        bases = fuzzy.FuzzyBases(setup)
        n_premises = len(fuzzy.PREMISE_INDICES)
        kron_layout = fuzzy.rule_table() * n_premises + np.arange(n_premises)
        if not np.array_equal(bases.pick, kron_layout):     # _fuzzy_bases relies on it
            raise ValueError("fuzzy.rule_table: rules must be numbered in binary, first premise "
                             "most significant")
        self.bases = (np.array(fuzzy.PREMISE_INDICES, dtype=np.int64),
                      np.array(bases.lower, dtype=float), np.array(bases.inverse_span, dtype=float))
        # |v|^2 + |delta_s|^2 of the disturbance energy: deterministic, once per setup
        sig = signals
        T = sig["v"].shape[0]
        fs_ext = np.concatenate([sig["fs"], sig["fs"][-1:]])             # (T+1, 1)
        Fs = attack_signals.stack_lags(fs_ext, self.lag)                 # (T+1, d+1)
        cS = np.asarray(setup.attacks.sensor_coefficients)
        delta_s = fs_ext[1:] - sum(cS[i] * Fs[:-1, i:i + 1] for i in range(self.lag + 1))
        delta_s[-1] = 0.0
        self.deterministic_energy = np.sum(sig["v"]**2, axis=1) + np.sum(delta_s**2, axis=1)
        self.actuator_coefficients = np.array(setup.attacks.actuator_coefficients, dtype=float)
        self.reference_energy = np.append(np.sum(sig["r"]**2, axis=1), 0.0)

    def run(self, rz: Realization, trajectories: bool) -> dict:
        setup, n, h = self.setup, self.n, self.setup.h
        R, T = rz.runs, rz.steps
        sig = self.signals
        L1 = setup.network.downlink_delay_bounds[1] + 1
        L2 = setup.network.uplink_delay_bounds[1] + 1
        sensor_offset = np.ascontiguousarray(
            sig["fs"][:T] @ quadrotor.sensor_attack_matrix(setup.attacks).T)
        fa = attack_signals.actuator_attack(T, h, setup.attacks, rz.torque_attack_noise)  # (R,T,4)
        h_gravity = np.zeros(12)
        h_gravity[5] = -h * setup.quadrotor.gravity
        hv = np.ascontiguousarray(h * sig["v"][:T] + h_gravity)        # h v(k) plus gravity h g
        xr = np.ascontiguousarray(sig["xr"][:T + 1])
        ref_gain = self.reference_gain
        if ref_gain.varying:
            feedforward = np.zeros((T, 4))
        else:                    # common K2: the reference feed-forward is precomputed
            feedforward = np.ascontiguousarray(xr[:T] @ self.reference_feedback.T)
        x0, xhat0 = initial_states(setup, n)
        keep_R, keep_T = (R, T) if trajectories else (0, 0)
        X = np.empty((keep_R, keep_T + 1 if trajectories else 0, 12))
        XH = np.empty((keep_R, keep_T + 1 if trajectories else 0, n))
        U_s = np.empty((keep_R, keep_T, 4))
        UP_s = np.empty((keep_R, keep_T, 4))
        Y_s = np.empty((keep_R, keep_T, 6))
        YP_s = np.empty((keep_R, keep_T, 6))
        tracking = np.empty((R, T + 1))
        estimation = np.empty((R, T + 1))
        attack = np.empty((R, T + 1))
        werr = np.empty((R, T + 1))
        energy = np.empty((R, T + 1))
        div_step = np.empty(R, dtype=np.int64)
        f64 = lambda a: np.require(a, np.float64, ["C", "W"])  # noqa: E731 - one compiled signature
        i64 = lambda a: np.require(a, np.int64, ["C", "W"])    # noqa: E731
        premises, lower, inverse_span = self.bases
        need_bases = self.observer.varying or self.controller.varying
        _closed_loop(
            f64(x0), f64(xhat0), f64(self.u0), hv, sensor_offset, xr, feedforward,
            f64(sig["fs"][:T, 0]), f64(rz.measurement_noise), f64(rz.wiener), f64(fa),
            np.require(rz.downlink.delayed, bool, ["C", "W"]), i64(rz.downlink.delay), int(L1),
            np.require(rz.uplink.delayed, bool, ["C", "W"]), i64(rz.uplink.delay), int(L2),
            *self.observer.packed, *self.controller.packed, *self.output_map.packed,
            bool(ref_gain.varying), bool(need_bases), premises, lower, inverse_span,
            np.array(quadrotor.OUTPUT_INDICES, dtype=np.int64), self.plant, self.bound,
            f64(self.q1), f64(self.q2), int(self.lag), self.actuator_coefficients,
            f64(self.deterministic_energy[:T]), bool(trajectories),
            X, XH, U_s, UP_s, Y_s, YP_s, tracking, estimation, attack, werr, energy, div_step)
        res = {
            "diverged": div_step >= 0, "divergence_step": div_step,
            "tracking_sq": tracking, "estimation_sq": estimation, "attack_sq": attack,
            "weighted_error": werr, "disturbance_energy": energy,
            "reference_energy": np.broadcast_to(self.reference_energy[:T + 1], (R, T + 1)).copy(),
            "x": None, "xhat": None, "u": None, "up": None, "y": None, "yp": None, "fa": None,
        }
        if trajectories:
            res.update(x=X, xhat=XH, u=U_s, up=UP_s, y=Y_s, yp=YP_s, fa=fa)
        return res
