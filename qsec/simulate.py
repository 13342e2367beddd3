"""Batched simulation of the networked, attacked, stochastic closed loop.

Per step k, for every Monte Carlo run at once:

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
state is non-finite or leaves ``divergence_bound``; it is then frozen, flagged in
``diverged``/``divergence_step`` and its samples after divergence are NaN. This module
never imports the LMI machinery.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import attacks as attack_signals
from . import fuzzy, metrics, quadrotor, reference
from .augmented import augmented_models
from .gains import ObserverBasedDesign
from .network import ChannelRealization, draw_channel
from .params import Setup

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

    seed: int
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


def draw_realization(setup: Setup, runs: int = 1, seed: int = 0, steps: int | None = None,
                     first_run: int = 0) -> Realization:
    """Draw the random realization of runs ``first_run .. first_run + runs - 1``.

    Run r uses ``numpy.random.default_rng(SeedSequence(seed).spawn(first_run + runs)[r])``
    and draws, in this order: measurement noise (steps, 6), Wiener increments (steps,),
    torque-attack normals (steps, 3), downlink occurrences and delays, uplink occurrences
    and delays.

    Parameters
    ----------
    setup : Setup
    runs : int
    seed : int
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
    if int(seed) != seed or seed < 0:
        raise ValueError(f"seed: must be a non-negative integer, got {seed}")
    steps = setup.horizon.steps if steps is None else int(steps)
    if steps < 1:
        raise ValueError(f"steps: must be >= 1, got {steps}")
    children = np.random.SeedSequence(int(seed)).spawn(first_run + runs)[first_run:]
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
    return Realization(seed=int(seed), runs=runs, steps=steps, measurement_noise=noise,
                       wiener=wiener, torque_attack_noise=torque,
                       downlink=ChannelRealization(dl_on, dl_tau),
                       uplink=ChannelRealization(ul_on, ul_tau))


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
    """y = sum_i w_i M_i x for a stack M (rules, p, q), batched over runs.

    Only the entries that differ between rules are blended: M_i = M_0 + Delta_i with
    Delta_i supported on a (rows x cols) sub-block (entries equal across rules give exact
    zeros, since Delta is taken against M_0, not a rounded mean; sum_i w_i = 1 is used);
    identical stacks cost one matmul.
    """

    def __init__(self, stack):
        S = np.asarray(stack, dtype=float)
        if S.ndim == 2:
            S = S[None]
        self.rules, self.p, self.q = S.shape
        self.mean_T = np.ascontiguousarray(S[0].T)
        delta = S - S[0]
        nz = delta != 0
        self.rows = np.flatnonzero(nz.any(axis=(0, 2)))
        self.cols = np.flatnonzero(nz.any(axis=(0, 1)))
        self.varying = self.rules > 1 and self.rows.size > 0
        if self.varying:
            sub = delta[:, self.rows][:, :, self.cols]                 # (M, r, c)
            self.sub_T = np.ascontiguousarray(sub.reshape(-1, self.cols.size).T)  # (c, M r)
            self.nr = self.rows.size
            self.all_rows = self.nr == self.p       # skip the fancy indexing when possible
            self.all_cols = self.cols.size == self.q

    def apply(self, w, x):
        """w: (R, M) fuzzy bases; x: (R, q). Returns (R, p)."""
        y = x @ self.mean_T
        if self.varying:
            xc = x if self.all_cols else x[:, self.cols]
            t = (xc @ self.sub_T).reshape(x.shape[0], self.rules, self.nr)
            if self.all_rows:
                y += np.matmul(w[:, None, :], t)[:, 0]
            else:
                y[:, self.rows] += np.matmul(w[:, None, :], t)[:, 0]
        return y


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
    seed : int
        Seed of the realization (see :func:`draw_realization`).
    realization : Realization, optional
        Reuse given draws (e.g. the same ones for two designs).
    steps : int, optional
        Default ``setup.horizon.steps`` (6000 for the paper).
    trajectories : bool, optional
        Keep full trajectories (default: when runs <= 20).
    chunk : int
        Runs simulated together (bounds memory).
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


class _Engine:
    """Precomputed operators of one (setup, design) pair; ``run`` simulates a chunk.

    Per step the engine does about 40 small numpy calls: the observer update is one
    blended operator on [X-hat, U - U0, Y_p - C-bar X-hat] and the controller one on
    [X-hat, X_r]; errors and energies are computed after the loop, vectorized.
    """

    def __init__(self, setup, design, models, signals, bound):
        self.setup = setup
        self.signals, self.bound = signals, bound
        n = models.n_states
        self.n = n
        C = models.C
        if np.any(C != C[0]):
            raise ValueError("augmented models: C-bar_i must not vary with i")
        M = max(models.A.shape[0], design.L.shape[0])
        A = np.broadcast_to(models.A, (M,) + models.A.shape[1:])
        B = np.broadcast_to(models.B, (M,) + models.B.shape[1:])
        Lg = np.broadcast_to(design.L, (M,) + design.L.shape[1:])
        # A_i X-hat + B_i u + L_i (Y_p - C X-hat) = (A_i - L_i C) X-hat + B_i u + L_i Y_p
        self.observer = BlendedOperator(np.concatenate([A - Lg @ C[0], B, Lg], axis=2))
        Mk = design.K1.shape[0]
        self.reference_gain = BlendedOperator(-design.K2[:, :, :12])
        if self.reference_gain.varying:     # per-rule K2: one operator on [X-hat, X_r]
            self.controller = BlendedOperator(np.concatenate(
                [design.K_total, -design.K2[:, :, :12]], axis=2))
        else:
            self.controller = BlendedOperator(design.K_total)
        if M not in (1, fuzzy.N_RULES) or Mk not in (1, fuzzy.N_RULES):
            raise ValueError(f"design: gains must be common (1) or per rule ({fuzzy.N_RULES})")
        self.u0 = quadrotor.hover_input(setup.quadrotor)
        self.q1 = setup.weights.estimation_diagonal(n)
        self.q2 = setup.weights.tracking_diagonal()
        self.lag = setup.lag
        self.step = quadrotor.FastEulerMaruyama(setup.quadrotor, setup.h)

    def run(self, rz: Realization, trajectories: bool) -> dict:
        setup, n, h = self.setup, self.n, self.setup.h
        R, T = rz.runs, rz.steps
        sig = self.signals
        L1 = setup.network.downlink_delay_bounds[1] + 1
        L2 = setup.network.uplink_delay_bounds[1] + 1
        d = self.lag
        # time-major draws for contiguous per-step slices
        kk = np.arange(T)[:, None]
        meas_offset = (rz.measurement_noise.transpose(1, 0, 2)
                       + (sig["fs"] @ quadrotor.sensor_attack_matrix(setup.attacks).T)[:, None, :])
        dw = np.ascontiguousarray(rz.wiener.T)
        fa = attack_signals.actuator_attack(T, h, setup.attacks, rz.torque_attack_noise)  # (R,T,4)
        fa_t = np.ascontiguousarray(fa.transpose(1, 0, 2))
        hv = setup.h * sig["v"] + self.step.h_gravity          # h v(k) plus gravity h g
        gdw = self.step.wiener_scale(dw)                          # (T, R, 1)
        xr = sig["xr"]
        dl_on = rz.downlink.delayed.T[:, :, None]
        ul_on = rz.uplink.delayed.T[:, :, None]
        dl_any = rz.downlink.delayed.any(axis=0)       # steps at which some run is delayed
        ul_any = rz.uplink.delayed.any(axis=0)
        dl_slot = (kk - rz.downlink.effective_delay().T) % L1
        ul_slot = (kk - rz.uplink.effective_delay().T) % L2

        x0, xhat0 = initial_states(setup, n)
        X = np.empty((T + 1, R, 12))
        XH = np.empty((T + 1, R, n))
        U_s = np.empty((T, R, 4))
        UP_s = np.empty((T, R, 4))
        Y_s = np.empty((T, R, 6))
        YP_s = np.empty((T, R, 6))
        X[0] = x0
        XH[0] = xhat0
        bufU = np.zeros((L1, R, 4))
        bufY = np.zeros((L2, R, 6))
        ar = np.arange(R)
        alive = np.ones(R, dtype=bool)
        div_step = np.full(R, -1, dtype=np.int64)
        prem = np.array(fuzzy.PREMISE_INDICES)
        bases = fuzzy.FuzzyBases(setup)
        out_idx = np.array(quadrotor.OUTPUT_INDICES)
        bound = self.bound
        u0 = self.u0
        obs, ctrl, step = self.observer, self.controller, self.step
        ref_gain = self.reference_gain
        blended = obs.varying or ctrl.varying or ref_gain.varying
        if not ref_gain.varying:          # common K2: the reference feed-forward is precomputed
            feedforward = xr[:T] @ ref_gain.mean_T
        w = None
        for k in range(T):
            x, xhat = X[k], XH[k]
            if blended:
                w = bases(xhat[:, prem])
            if ref_gain.varying:
                u_dev = ctrl.apply(w, np.concatenate([xhat, np.broadcast_to(xr[k], (R, 12))], axis=1))
            else:
                u_dev = ctrl.apply(w, xhat) + feedforward[k]
            U = u0 + u_dev
            bufU[k % L1] = U
            Up = np.where(dl_on[k], bufU[dl_slot[k], ar], U) if dl_any[k] else U
            Y = x[:, out_idx] + meas_offset[k]
            bufY[k % L2] = Y
            Yp = np.where(ul_on[k], bufY[ul_slot[k], ar], Y) if ul_any[k] else Y
            U_s[k], UP_s[k], Y_s[k], YP_s[k] = U, Up, Y, Yp
            x_new = step.step_scaled(x, Up + fa_t[k], hv[k], gdw[k])
            xhat_new = obs.apply(w, np.concatenate([xhat, u_dev, Yp], axis=1))
            # a non-finite X-hat reaches X through U one step later, so checking X suffices
            if not (np.abs(x_new) <= bound).all():
                bad = ~(np.abs(x_new) <= bound).all(axis=1) | ~np.isfinite(xhat_new).all(axis=1)
                newly = bad & alive
                div_step[newly] = k + 1
                alive &= ~bad
                x_new[bad] = x[bad]
                xhat_new[bad] = xhat[bad]
            X[k + 1], XH[k + 1] = x_new, xhat_new
        return self._finish(X, XH, U_s, UP_s, Y_s, YP_s, fa, rz, alive, div_step, trajectories)

    def _finish(self, X, XH, U_s, UP_s, Y_s, YP_s, fa, rz, alive, div_step, trajectories):
        setup, n, d = self.setup, self.n, self.lag
        sig = self.signals
        T, R = U_s.shape[0], U_s.shape[1]
        xr = sig["xr"]
        e_t = X - xr[:, None, :]
        e_o = X - XH[:, :, :12]
        tracking = np.einsum("kri,kri->kr", e_t, e_t)
        estimation = np.einsum("kri,kri->kr", e_o, e_o)
        werr = (np.einsum("kri,kri,i->kr", e_o, e_o, self.q1[:12])
                + np.einsum("kri,kri,i->kr", e_t, e_t, self.q2))
        # true lagged attacks F_a(k), F_s(k), k = 0..T (f(T) := f(T-1) for the last sample)
        fa_ext = np.concatenate([fa, fa[:, -1:]], axis=1)               # (R, T+1, 4)
        fs_ext = np.concatenate([sig["fs"], sig["fs"][-1:]])             # (T+1, 1)
        Fa = attack_signals.stack_lags(fa_ext, d)                        # (R, T+1, 4(d+1))
        Fs = attack_signals.stack_lags(fs_ext, d)                        # (T+1, d+1)
        if n > 12:
            true_att = np.concatenate([Fa.transpose(1, 0, 2),
                                       np.broadcast_to(Fs[:, None, :], (T + 1, R, d + 1))], axis=2)
            e_a = true_att - XH[:, :, 12:]
            attack = np.einsum("kri,kri->kr", e_a, e_a)
            werr = werr + np.einsum("kri,kri,i->kr", e_a, e_a, self.q1[12:])
        else:
            attack = np.zeros((T + 1, R))
        # disturbance energy |v|^2 + |n|^2 + |delta_a|^2 + |delta_s|^2 per step (zero at k = T)
        cA = np.asarray(setup.attacks.actuator_coefficients)
        cS = np.asarray(setup.attacks.sensor_coefficients)
        delta_a = fa_ext[:, 1:] - sum(cA[i] * Fa[:, :-1, 4 * i:4 * (i + 1)] for i in range(d + 1))
        delta_s = fs_ext[1:] - sum(cS[i] * Fs[:-1, i:i + 1] for i in range(d + 1))
        delta_a[:, -1] = 0.0
        delta_s[-1] = 0.0
        dist = ((np.sum(sig["v"]**2, axis=1) + np.sum(delta_s**2, axis=1))[None, :]
                + np.sum(rz.measurement_noise**2, axis=2) + np.sum(delta_a**2, axis=2))  # (R, T)
        ref_e = np.append(np.sum(sig["r"]**2, axis=1), 0.0)
        dead = ~alive
        res = {
            "diverged": dead, "divergence_step": div_step,
            "tracking_sq": tracking.T.copy(), "estimation_sq": estimation.T.copy(),
            "attack_sq": attack.T.copy(), "weighted_error": werr.T.copy(),
            "disturbance_energy": np.hstack([dist, np.zeros((R, 1))]),
            "reference_energy": np.broadcast_to(ref_e, (R, T + 1)).copy(),
            "x": None, "xhat": None, "u": None, "up": None, "y": None, "yp": None, "fa": None,
        }
        if trajectories:
            res.update(x=X.transpose(1, 0, 2).copy(), xhat=XH.transpose(1, 0, 2).copy(),
                       u=U_s.transpose(1, 0, 2).copy(), up=UP_s.transpose(1, 0, 2).copy(),
                       y=Y_s.transpose(1, 0, 2).copy(), yp=YP_s.transpose(1, 0, 2).copy(),
                       fa=fa.copy())
        for r in np.flatnonzero(dead):
            s = div_step[r]
            for key in ("tracking_sq", "estimation_sq", "attack_sq", "weighted_error"):
                res[key][r, s:] = np.nan
            if trajectories:
                for key in ("x", "xhat"):
                    res[key][r, s:] = np.nan
                for key in ("u", "up", "y", "yp"):
                    res[key][r, s:] = np.nan
        return res
