"""Monte Carlo simulation of the networked, attacked, stochastic closed loop (6), (32), (34).

:func:`simulate` draws each chunk of runs (:mod:`.realization`), flies it in the compiled step
loop (:func:`qsec.simulation.kernel.closed_loop`) and gathers the chunks in a
:class:`~qsec.simulation.results.SimulationResult`; :class:`_Engine` holds what is computed
once per (setup, design). The draws depend only on (seed, run) and each run is computed from
its own draws alone, so its numbers are the same bit for bit whatever the chunking and the
threads. A run that leaves ``divergence_bound`` (or is non-finite) is stopped, flagged and NaN
from then on. With ``series=False`` each chunk is reduced to its per-run sums as soon as it is
flown. This module never imports the LMI machinery.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np

from qsec._progress import Progress
from qsec.gains import ObserverBasedDesign
from qsec.model import attacks as attack_signals
from qsec.model import fuzzy
from qsec.model import quadrotor
from qsec.model.augmented import augmented_models
from qsec.model.params import Setup
from qsec.simulation.blend import BlendedOperator
from qsec.simulation.budget import check_simulation_size
from qsec.simulation.kernel import LANES, closed_loop, plant_constants
from qsec.simulation.realization import (Realization, check_draws, concat_realizations,
                                         disturbance, draw_realization, initial_states,
                                         philox_key, philox_parameters, scenario_signals)
from qsec.simulation.results import SERIES, SimulationResult, run_sums

__all__ = ["Realization", "draw_realization", "disturbance", "SimulationResult", "simulate",
           "flight_model_setup", "BlendedOperator", "DEFAULT_DIVERGENCE_BOUND", "initial_states",
           "scenario_signals"]

DEFAULT_DIVERGENCE_BOUND = np.array([1e3, 1e3, 1e3, 1e3, 1e3, 1e3,
                                     np.pi / 2, 1e3, np.pi / 2, 1e3, 1e3, 1e3])
"""|x| beyond these (1e3; |phi|, |theta| >= pi/2, where model (1) fails) marks divergence."""


def simulate(setup: Setup, design: ObserverBasedDesign, runs: int = 1, seed: int = 0,
             realization: Realization | None = None, steps: int | None = None,
             trajectories: bool | None = None, chunk: int = 100,
             divergence_bound=None, threads: int = 1, model_setup=None,
             draws: str | None = None, first_run: int = 0,
             series: bool | None = None) -> SimulationResult:
    """Simulate the networked closed loop (6), (32), (34) for ``runs`` Monte Carlo runs.

    The plant that flies (mass, drag, attacks, noise, channels, initial states, horizon) is
    ``setup``; the observer (32) and controller (34) (augmented models (25), fuzzy bases (24),
    hover feed-forward U0) are built from the model setup (:func:`flight_model_setup`), so
    ``simulate(paper.with_changes(quadrotor__mass=2.4), load_design(path, paper))`` flies a
    heavier plant with the paper's models.

    Parameters
    ----------
    setup : Setup
        The flown plant and scenario.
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
        Keep full trajectories (default: when runs <= 20 and ``series`` is not False).
    chunk : int
        Runs drawn and simulated per kernel call (bounds memory; changes no number).
    divergence_bound : array_like (12,), optional
        Default :data:`DEFAULT_DIVERGENCE_BOUND`.
    threads : int
        Chunks flown at the same time on this many threads (the kernel releases the GIL);
        default 1, as dask workers expect. The chunk is cut to ``ceil(runs / threads)``.
    model_setup : Setup or 'flown', optional
        See :func:`flight_model_setup`.
    draws : {'legacy', 'philox'}, optional
        The generator (see :func:`draw_realization`); default
        :data:`qsec.simulation.realization.DRAWS`. Ignored when ``realization`` is given.
    first_run : int
        Index of the first run, so a large Monte Carlo can be flown in pieces (ignored when
        ``realization`` is given).
    series : bool, optional
        Keep the per-step series (runs, steps + 1) that :meth:`SimulationResult.mise` and
        ``mitse`` need (default None: True). ``False`` keeps only the per-run sums of
        ``summary()`` (``result.run_sums``, the same table bit for bit), no trajectories.

    Returns
    -------
    SimulationResult
        ``result.model_setup`` is the model setup used.

    Raises
    ------
    ValueError
        For an invalid argument, or outputs that would not fit in memory.

    Examples
    --------
    >>> import qsec
    >>> from qsec.design import standin
    >>> s = qsec.paper_setup()
    >>> d = standin.standin_security_design(s)
    >>> full = qsec.simulate(s, d, runs=3, steps=200)
    >>> lean = qsec.simulate(s, d, runs=3, steps=200, series=False)
    >>> lean.tracking_sq is None and lean.summary().equals(full.summary())
    True
    """
    if not isinstance(design, ObserverBasedDesign):
        raise ValueError("design: must be an ObserverBasedDesign (load a stored one with "
                         "qsec.gains.load_design(path, setup)), got "
                         f"{type(design).__name__} {design!r}")
    model = flight_model_setup(setup, design, model_setup)
    draws = check_draws(draws)
    if not _is_int(first_run) or first_run < 0:
        raise ValueError(f"first_run: must be an integer >= 0, got {first_run!r}")
    series = True if series is None else series
    if not isinstance(series, (bool, np.bool_)):
        raise ValueError(f"series: must be True, False or None, got {series!r}")
    series = bool(series)
    if not series and trajectories:
        raise ValueError("series: series=False keeps per-run sums only and no trajectories; "
                         "pass trajectories=False (or None), or series=True")
    draw, total, steps = _draws(setup, runs, seed, realization, steps, draws, int(first_run))
    if trajectories is None:
        trajectories = series and total <= 20
    bound = DEFAULT_DIVERGENCE_BOUND if divergence_bound is None else np.asarray(divergence_bound)
    if bound.shape != (12,):
        raise ValueError("divergence_bound: must have 12 entries")
    if not (np.all(np.isfinite(bound)) and np.all(bound > 0)):
        raise ValueError(f"divergence_bound: entries must be finite and > 0, got {bound.tolist()}")
    signals = scenario_signals(setup, steps)
    models = augmented_models(model, attack_states=design.attack_states)
    # refused before anything is allocated when the outputs would not fit in memory
    check_simulation_size(total, steps, models.n_states, bool(trajectories),
                          chunk if _is_int(chunk) and chunk >= 1 else 1, series=series,
                          threads=threads if _is_int(threads) and threads >= 1 else 1)
    engine = _Engine(setup, design, models, signals, bound, model_setup=model)
    # philox without trajectories: every lane draws its own run inside the compiled loop
    inside = ((int(first_run), philox_key(seed), steps)
              if realization is None and draws == "philox" and not trajectories else None)
    t = np.arange(steps + 1) * setup.h
    parts, drawn = _run_chunks(engine, draw, total, chunk, trajectories, threads, inside,
                               None if series else t)
    # the draws behind kept trajectories stay available (Fig. 10 plots the delays)
    keep_realization = realization
    if realization is None and trajectories:
        keep_realization = drawn[0] if len(drawn) == 1 else concat_realizations(drawn)
    merged = {k: (np.concatenate([p[k] for p in parts]) if parts[0][k] is not None else None)
              for k in parts[0] if k != "run_sums"}
    if not series:
        merged["run_sums"] = {k: np.concatenate([p["run_sums"][k] for p in parts])
                              for k in parts[0]["run_sums"]}
    return SimulationResult(setup=setup, design_name=design.name, t=t, xr=signals["xr"],
                            fs=signals["fs"], attack_states=design.attack_states,
                            realization=keep_realization, model_setup=model, **merged)


def flight_model_setup(setup: Setup, design: ObserverBasedDesign, model_setup=None) -> Setup:
    """The setup :func:`simulate` builds the observer/controller models from.

    Parameters
    ----------
    setup : Setup
        The flown plant.
    design : ObserverBasedDesign
    model_setup : Setup, 'flown' or None
        A Setup is used as is, ``'flown'`` means ``setup``, None means ``design.model_setup``
        (a loaded design carries the setup it was designed on), else ``setup``.

    Returns
    -------
    Setup

    Raises
    ------
    ValueError
        For another ``model_setup`` value, or when the design's attack-model lag differs from
        the model's or the flown setup's.
    """
    if isinstance(model_setup, str) and model_setup == "flown":
        model = setup
    elif model_setup is None:
        model = setup if design.model_setup is None else design.model_setup
    elif isinstance(model_setup, Setup):
        model = model_setup
    else:
        raise ValueError(f"model_setup: must be a Setup, 'flown' or None, got {model_setup!r}")
    if design.attack_states and design.lag != setup.lag:
        raise ValueError(f"design.lag: the design was made for d = {design.lag}, the setup has "
                         f"d = {setup.lag}")
    if model.lag != setup.lag:
        raise ValueError(f"model_setup.attacks: the model has lag d = {model.lag}, the flown "
                         f"setup d = {setup.lag}; they must agree")
    return model


def _run_chunks(engine, draw, total, chunk, trajectories, threads, inside=None, sums_t=None):
    """(kernel outputs, realizations if trajectories) of the chunks of runs, in run order.

    ``inside`` = (first run, Philox key, steps): the kernel draws the runs itself. ``sums_t``
    = the sample times: each chunk's series are reduced at once to their per-run sums.
    """
    if not _is_int(threads) or threads < 1:
        raise ValueError(f"threads: must be an integer >= 1, got {threads!r}")
    if not _is_int(chunk) or chunk < 1:
        raise ValueError(f"chunk: must be an integer >= 1, got {chunk!r}")
    threads = int(threads)
    if threads > 1:                          # give every thread a chunk (changes no number)
        chunk = min(int(chunk), -(-total // threads))
    starts = list(range(0, total, chunk))

    def reduced(out):
        if sums_t is not None:        # keep the per-run sums only: O(runs), not runs x steps
            out["run_sums"] = run_sums({k: out[k] for k in SERIES}, sums_t)
            out.update(dict.fromkeys(SERIES))
        return out

    def one(first):
        count = min(chunk, total - first)
        if inside is not None:
            offset, key, steps = inside
            return reduced(engine.run(None, trajectories, offset + first, count, key,
                                      steps)), None
        rz = draw(first, count)
        return reduced(engine.run(rz, trajectories)), (rz if trajectories else None)

    # a progress line for work past 10 s, on a terminal only (silent in tests and notebooks)
    progress = Progress(total, "simulate", unit="runs", delay=10.0)
    done = []
    if threads == 1 or len(starts) == 1:
        for first in starts:
            done.append(one(first))
            progress.update(min(chunk, total - first))
    else:
        with ThreadPoolExecutor(max_workers=min(threads, len(starts))) as pool:
            for first, d in zip(starts, pool.map(one, starts)):
                done.append(d)
                progress.update(min(chunk, total - first))
    progress.close()
    return [d[0] for d in done], [d[1] for d in done if d[1] is not None]


def _is_int(value) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


def _draws(setup, runs, seed, realization, steps, draws="legacy", first_run=0):
    """(draw(first, count) -> Realization of those runs, number of runs, steps) of simulate."""
    if realization is None:
        if steps is not None and (not _is_int(steps) or steps < 1):
            raise ValueError(f"steps: must be an integer >= 1, got {steps!r}")
        if not _is_int(runs) or runs < 1:
            raise ValueError(f"runs: must be an integer >= 1, got {runs!r}")
        if not isinstance(seed, np.random.SeedSequence) and (not _is_int(seed) or seed < 0):
            raise ValueError(f"seed: must be an integer >= 0 or a SeedSequence, got {seed!r}")
        steps = setup.horizon.steps if steps is None else int(steps)
        total = int(runs)
        return ((lambda first, count: draw_realization(setup, count, seed, steps,
                                                       first_run + first, draws)),
                total, steps)
    if steps is not None and steps != realization.steps:
        raise ValueError(f"steps: {steps} differs from the realization's {realization.steps}")
    return ((lambda first, count: realization.subset(slice(first, first + count))),
            realization.runs, realization.steps)


def _actuator_limits(quad):
    """(limited, low (4,), high (4,)) of the kernel from the quadrotor's actuator limits."""
    low, high = np.full(4, -np.inf), np.full(4, np.inf)
    thrust, torque = quad.thrust_limits, quad.torque_limit
    if thrust is not None:
        low[0], high[0] = thrust
    if torque is not None:
        low[1:], high[1:] = -torque, torque
    return thrust is not None or torque is not None, low, high


class _Engine:
    """Precomputed operators of one (setup, design) pair; ``run`` simulates a chunk of runs."""

    def __init__(self, setup, design, models, signals, bound, model_setup=None):
        # observer, controller, U0 and fuzzy bases from the model setup; the rest flown
        model = setup if model_setup is None else model_setup
        self.setup = setup
        self.signals = signals
        self.bound = np.ascontiguousarray(bound, dtype=float)
        self.n = models.n_states
        self._operators(design, models, fuzzy.n_rules(model))
        self.u0 = quadrotor.hover_input(model.quadrotor)
        self.q1 = setup.weights.estimation_diagonal(self.n)
        self.q2 = setup.weights.tracking_diagonal()
        self.lag = setup.lag
        self.plant = plant_constants(setup.quadrotor, setup.h)
        bases = fuzzy.FuzzyBases(model)     # checks the binary rule numbering bases_at needs
        self.bases = (np.array(bases.premises, dtype=np.int64),
                      np.array(bases.lower, dtype=float), np.array(bases.inverse_span, dtype=float))
        self._energy_terms(setup, signals)

    def _operators(self, design, models, n_rules):
        """The blended operators of the observer (32), the output map and the controller (34)."""
        C = models.C
        if np.any(C != C[0]):
            raise ValueError("augmented models: C-bar_i must not vary with i")
        M = max(models.A.shape[0], design.L.shape[0])
        Mk = design.K1.shape[0]
        if design.L.shape[0] not in (1, n_rules) or Mk not in (1, n_rules):
            raise ValueError(f"design: gains must be common (1) or per rule ({n_rules} rules of "
                             f"the model setup), got {design.L.shape[0]} and {Mk}")
        A = np.broadcast_to(models.A, (M,) + models.A.shape[1:])
        B = np.broadcast_to(models.B, (M,) + models.B.shape[1:])
        Lg = np.broadcast_to(design.L, (M,) + design.L.shape[1:])
        # rule-dependent gains may take the low-rank blend (rounding changes); common gains
        # keep the exact blend of the models, bit for bit the stored numbers
        per_rule = design.L.shape[0] > 1 or Mk > 1
        # (32) as printed: A_i X-hat + B_i (U - U0) + L_i (Y_p - C X-hat), one operator on
        # [X-hat, U - U0, innovation] (the innovation keeps per-rule L at 6 columns)
        self.observer = BlendedOperator(np.concatenate([A, B, Lg], axis=2), compress=per_rule)
        self.output_map = BlendedOperator(C[0])
        self.reference_gain = BlendedOperator(-design.K2[:, :, :12])
        self.reference_feedback = -design.K2[0, :, :12]       # used when K2 is common
        if self.reference_gain.varying:     # per-rule K2: one operator on [X-hat, X_r]
            self.controller = BlendedOperator(np.concatenate(
                [design.K_total, -design.K2[:, :, :12]], axis=2), compress=per_rule)
        else:
            self.controller = BlendedOperator(design.K_total, compress=per_rule)

    def _energy_terms(self, setup, signals):
        """|v|^2 + |delta_s|^2 of the disturbance energy (deterministic, once per setup),
        the coefficients of delta_a (7) and the reference energy |r|^2."""
        fs_ext = np.concatenate([signals["fs"], signals["fs"][-1:]])     # (T+1, 1)
        Fs = attack_signals.stack_lags(fs_ext, self.lag)                 # (T+1, d+1)
        cS = np.asarray(setup.attacks.sensor_coefficients)
        delta_s = fs_ext[1:] - sum(cS[i] * Fs[:-1, i:i + 1] for i in range(self.lag + 1))
        delta_s[-1] = 0.0
        self.deterministic_energy = (np.sum(signals["v"]**2, axis=1)
                                     + np.sum(delta_s**2, axis=1))
        self.actuator_coefficients = np.array(setup.attacks.actuator_coefficients, dtype=float)
        self.reference_energy = np.append(np.sum(signals["r"]**2, axis=1), 0.0)

    def _inputs(self, T: int) -> dict:
        """The per-step inputs of the kernel for ``T`` steps."""
        setup, h, sig = self.setup, self.setup.h, self.signals
        sensor_offset = np.ascontiguousarray(
            sig["fs"][:T] @ quadrotor.sensor_attack_matrix(setup.attacks).T)
        # f_a of (7) is formed in the kernel from these (attack_signals.actuator_attack's product)
        attacks = setup.attacks
        thrust = np.ascontiguousarray(sig["thrust_attack"][:T])
        torque_std = np.asarray(attacks.torque_attack_std, dtype=float) * np.ones(3)
        if not attacks.actuator_attack_enabled:
            torque_std = np.zeros(3)
        h_gravity = np.zeros(12)
        h_gravity[5] = -h * setup.quadrotor.gravity
        hv = np.ascontiguousarray(h * sig["v"][:T] + h_gravity)        # h v(k) and -h g
        xr = np.ascontiguousarray(sig["xr"][:T + 1])
        if self.reference_gain.varying:
            feedforward = np.zeros((T, 4))
        else:                    # common K2: the reference feed-forward is precomputed
            feedforward = np.ascontiguousarray(xr[:T] @ self.reference_feedback.T)
        return {"sensor_offset": sensor_offset, "thrust": thrust, "torque_std": torque_std,
                "hv": hv, "xr": xr, "feedforward": feedforward}

    def _outputs(self, R: int, T: int, trajectories: bool) -> dict:
        """Empty output arrays of the kernel (trajectories of 0 runs when not kept)."""
        keep_R, keep_T = (R, T) if trajectories else (0, 0)
        keep_T1 = T + 1 if trajectories else 0
        out = {"x": np.empty((keep_R, keep_T1, 12)), "xhat": np.empty((keep_R, keep_T1, self.n)),
               "u": np.empty((keep_R, keep_T, 4)), "up": np.empty((keep_R, keep_T, 4)),
               "y": np.empty((keep_R, keep_T, 6)), "yp": np.empty((keep_R, keep_T, 6))}
        for key in SERIES[:5]:
            out[key] = np.empty((R, T + 1))
        out["divergence_step"] = np.empty(R, dtype=np.int64)
        return out

    def run(self, rz: Realization | None, trajectories: bool, first_run: int = 0,
            runs: int = 0, key=None, steps: int = 0) -> dict:
        """Simulate the runs of ``rz``: the fields of a :class:`SimulationResult`.

        ``rz`` None: runs ``first_run .. first_run + runs - 1`` of ``steps`` steps, drawn by
        the kernel with Philox under ``key`` (no trajectories).
        """
        setup, sig = self.setup, self.signals
        inside = rz is None
        if inside:
            R, T = runs, steps
            key0, key1 = key
            draws = (np.empty((0, 0, 6)), np.empty((0, 0)), np.empty((0, 0, 3)),
                     np.empty((0, 0), bool), np.empty((0, 0), np.int64),
                     np.empty((0, 0), bool), np.empty((0, 0), np.int64))
        else:
            R, T = rz.runs, rz.steps
            key0 = key1 = np.uint64(0)
            draws = rz.arrays
        f64 = lambda a: np.require(a, np.float64, ["C", "W"])  # noqa: E731 - one compiled signature
        i64 = lambda a: np.require(a, np.int64, ["C", "W"])    # noqa: E731
        b8 = lambda a: np.require(a, bool, ["C", "W"])         # noqa: E731
        noise, wiener, torque, dl_on, dl_tau, ul_on, ul_tau = draws
        L1 = setup.network.downlink_delay_bounds[1] + 1
        L2 = setup.network.uplink_delay_bounds[1] + 1
        inp = self._inputs(T)
        out = self._outputs(R, T, trajectories)
        x0, xhat0 = initial_states(setup, self.n)
        premises, lower, inverse_span = self.bases
        need_bases = self.observer.varying or self.controller.varying
        limited, u_low, u_high = _actuator_limits(setup.quadrotor)
        closed_loop(
            f64(x0), f64(xhat0), f64(self.u0), inp["hv"], inp["sensor_offset"], inp["xr"],
            inp["feedforward"], f64(sig["fs"][:T, 0]), f64(noise),
            f64(wiener), f64(inp["thrust"]), f64(torque),
            f64(inp["torque_std"]),
            b8(dl_on), i64(dl_tau), int(L1), b8(ul_on), i64(ul_tau), int(L2),
            *self.observer.packed, *self.controller.packed, *self.output_map.packed,
            bool(self.reference_gain.varying), bool(need_bases), limited, u_low, u_high,
            premises, lower, inverse_span,
            np.array(quadrotor.OUTPUT_INDICES, dtype=np.int64), self.plant, self.bound,
            f64(self.q1), f64(self.q2), int(self.lag), self.actuator_coefficients,
            f64(self.deterministic_energy[:T]), bool(trajectories),
            *(out[k] for k in ("x", "xhat", "u", "up", "y", "yp", "tracking_sq", "estimation_sq",
                               "attack_sq", "weighted_error", "disturbance_energy",
                               "divergence_step")), int(min(LANES, R)),
            inside, np.uint64(key0), np.uint64(key1), int(first_run), philox_parameters(setup))
        out["diverged"] = out["divergence_step"] >= 0
        out["reference_energy"] = np.broadcast_to(self.reference_energy[:T + 1], (R, T + 1)).copy()
        if trajectories:
            out["fa"] = attack_signals.actuator_attack(T, setup.h, setup.attacks,
                                                       rz.torque_attack_noise)
        else:
            out.update(x=None, xhat=None, u=None, up=None, y=None, yp=None, fa=None)
        return out
