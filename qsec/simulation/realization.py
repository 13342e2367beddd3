"""The inputs of a Monte Carlo of the closed loop: the seeded draws and the scenario signals.

A :class:`Realization` holds, per run, the draws that enter the plant (6) and the channels
(4)-(5): measurement noise n(k), Wiener increments dW(k), the torque-attack normals of f_a,2..4,
the Bernoulli occurrences and delays of both channels. Run r is the same drawn alone, in chunks
(``first_run``) or among 1000. Two generators (:data:`DRAWS`): ``'legacy'``, one numpy generator
per run (``SeedSequence(seed).spawn(runs)[r]``); ``'philox'``, Philox4x32-10 (Salmon et al.,
SC11 2011) keyed by :func:`philox_key` with (step, block, run) in the counter
(:mod:`qsec.simulation.philox`), which the compiled step loop also draws itself.
:func:`scenario_signals` gives the deterministic signals of Section V (r(k), X_r of (13), v(k),
f_a,1, f_s), :func:`initial_states` X(0) and X-hat(0) (Assumption 2).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from qsec.model import attacks as attack_signals
from qsec.model import reference
from qsec.model.network import ChannelRealization, draw_channel
from qsec.model.params import Setup

__all__ = ["Realization", "draw_realization", "concat_realizations", "disturbance",
           "scenario_signals", "initial_states", "DRAWS", "DRAW_MODES", "check_draws",
           "philox_key", "philox_parameters"]

DRAWS = "philox"
"""The generator of :func:`draw_realization` and :func:`qsec.simulate` when ``draws`` is not
given: ``'legacy'`` (numpy, per-run SeedSequence) or ``'philox'`` (Philox4x32-10, drawn in the
compiled loop). The one line to change when the stored numbers are regenerated."""

DRAW_MODES = ("legacy", "philox")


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

    @property
    def arrays(self) -> tuple:
        """(noise, wiener, torque, downlink delayed, delay, uplink delayed, delay): kernel order."""
        return (self.measurement_noise, self.wiener, self.torque_attack_noise,
                self.downlink.delayed, self.downlink.delay, self.uplink.delayed, self.uplink.delay)

    def subset(self, runs) -> "Realization":
        """The realization of a slice/array of runs."""
        idx = np.arange(self.runs)[runs]
        return _from_arrays(self.seed, self.steps, [a[idx] for a in self.arrays])


def _from_arrays(seed, steps: int, arrays) -> Realization:
    """The Realization of the seven arrays in :attr:`Realization.arrays` order."""
    noise, wiener, torque, dl_on, dl_tau, ul_on, ul_tau = arrays
    return Realization(seed=seed if isinstance(seed, np.random.SeedSequence) else int(seed),
                       runs=noise.shape[0], steps=steps, measurement_noise=noise,
                       wiener=wiener, torque_attack_noise=torque,
                       downlink=ChannelRealization(dl_on, dl_tau),
                       uplink=ChannelRealization(ul_on, ul_tau))


def _empty_arrays(runs: int, steps: int) -> tuple:
    """Uninitialized arrays of :attr:`Realization.arrays` for ``runs`` runs of ``steps``."""
    return (np.empty((runs, steps, 6)), np.empty((runs, steps)), np.empty((runs, steps, 3)),
            np.empty((runs, steps), dtype=bool), np.empty((runs, steps), dtype=np.int64),
            np.empty((runs, steps), dtype=bool), np.empty((runs, steps), dtype=np.int64))


def draw_realization(setup: Setup, runs: int = 1, seed: int | np.random.SeedSequence = 0,
                     steps: int | None = None, first_run: int = 0,
                     draws: str | None = None) -> Realization:
    """Draw the random realization of runs ``first_run .. first_run + runs - 1``.

    With ``draws='legacy'``, run r uses ``numpy.random.default_rng(SeedSequence(seed).spawn(
    first_run + runs)[r])`` and draws, in this order: measurement noise (steps, 6), Wiener
    increments (steps,), torque-attack normals (steps, 3), downlink occurrences and delays,
    uplink occurrences and delays. With ``draws='philox'``, run r is
    :func:`qsec.simulation.philox.philox_run` under :func:`philox_key` of ``seed``. With
    ``pre_flight_history == 'first_packet'`` the delays are clipped to k.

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
    draws : {'legacy', 'philox'}, optional
        The generator; default :data:`DRAWS`.

    Returns
    -------
    Realization

    Examples
    --------
    >>> import qsec
    >>> rz = draw_realization(qsec.paper_setup(), runs=2, seed=0, steps=5, draws="philox")
    >>> rz.wiener.shape, round(float(rz.wiener[1, 0] / 0.01 ** 0.5), 6)
    ((2, 5), -0.0614)
    """
    draws = check_draws(draws)
    if int(runs) != runs or runs < 1:
        raise ValueError(f"runs: must be a positive integer, got {runs}")
    root = _seed_sequence(seed)
    steps = setup.horizon.steps if steps is None else int(steps)
    if steps < 1:
        raise ValueError(f"steps: must be >= 1, got {steps}")
    if draws == "philox":
        return _philox_realization(setup, runs, seed, steps, int(first_run))
    std = setup.noise.measurement_noise_std
    net = setup.network
    arrays = _empty_arrays(runs, steps)
    noise, wiener, torque, dl_on, dl_tau, ul_on, ul_tau = arrays
    sqrt_h = np.sqrt(setup.h)
    for r, child in enumerate(_children(root, first_run, runs)):
        rng = np.random.default_rng(child)
        # drawn in place, then scaled in place: the numbers of std * draw, without temporaries
        rng.standard_normal(out=noise[r])
        noise[r] *= std
        rng.standard_normal(out=wiener[r])
        wiener[r] *= sqrt_h
        rng.standard_normal(out=torque[r])
        dl = draw_channel(rng, net.downlink_delay_probability, net.downlink_delay_bounds, steps)
        ul = draw_channel(rng, net.uplink_delay_probability, net.uplink_delay_bounds, steps)
        dl_on[r], dl_tau[r], ul_on[r], ul_tau[r] = dl.delayed, dl.delay, ul.delayed, ul.delay
    if net.pre_flight_history == "first_packet":
        # start-up hold: a delay back to before the flight delivers the packet of k = 0
        k = np.arange(steps)
        np.minimum(dl_tau, k, out=dl_tau)
        np.minimum(ul_tau, k, out=ul_tau)
    return _from_arrays(seed, steps, arrays)


def check_draws(draws) -> str:
    """``draws`` checked, None meaning :data:`DRAWS`.

    Examples
    --------
    >>> check_draws(None) in DRAW_MODES, check_draws("philox")
    (True, 'philox')
    """
    draws = DRAWS if draws is None else draws
    if not isinstance(draws, str) or draws not in DRAW_MODES:
        raise ValueError(f"draws: must be one of {DRAW_MODES}, got {draws!r}")
    return draws


def philox_key(seed) -> tuple:
    """The Philox4x32-10 key (k0, k1) of ``seed``: ``SeedSequence(seed).generate_state(2)``.

    A SeedSequence is hashed with its spawn key, so children give different keys.

    Examples
    --------
    >>> [int(k) for k in philox_key(0)]
    [2968811710, 3677149159]
    """
    state = _seed_sequence(seed).generate_state(2, np.uint32)
    return np.uint64(state[0]), np.uint64(state[1])


def philox_parameters(setup: Setup) -> np.ndarray:
    """The ``params`` of :func:`qsec.simulation.philox.philox_run` for ``setup``.

    [noise std, sqrt h, downlink probability, d_m, d_M, uplink probability, d_m, d_M,
    1.0 if ``pre_flight_history == 'first_packet'`` (delays clipped to k) else 0.0].

    Examples
    --------
    >>> import qsec
    >>> philox_parameters(qsec.paper_setup())[2:8].tolist()
    [0.05, 0.0, 2.0, 0.05, 0.0, 2.0]
    """
    net = setup.network
    return np.array([setup.noise.measurement_noise_std, np.sqrt(setup.h),
                     net.downlink_delay_probability, *net.downlink_delay_bounds,
                     net.uplink_delay_probability, *net.uplink_delay_bounds,
                     1.0 if net.pre_flight_history == "first_packet" else 0.0], dtype=float)


def _philox_realization(setup: Setup, runs: int, seed, steps: int, first_run: int) -> Realization:
    """The ``draws='philox'`` realization: :func:`~qsec.simulation.philox.philox_runs`."""
    from qsec.simulation.philox import philox_runs      # numba: loaded when first needed
    if first_run < 0:
        raise ValueError(f"first_run: must be >= 0, got {first_run}")
    arrays = _empty_arrays(runs, steps)
    philox_runs(*philox_key(seed), first_run, philox_parameters(setup), *arrays)
    return _from_arrays(seed, steps, arrays)


def _children(root: np.random.SeedSequence, first: int, count: int) -> list:
    """``root.spawn(first + count)[first:]``, built directly (a chunk costs its own runs only)."""
    return [np.random.SeedSequence(root.entropy, spawn_key=root.spawn_key + (i,),
                                   pool_size=root.pool_size)
            for i in range(first, first + count)]


def _seed_sequence(seed) -> np.random.SeedSequence:
    """A fresh SeedSequence for ``seed`` (spawning is stateful, so a given one is copied)."""
    if isinstance(seed, np.random.SeedSequence):
        return np.random.SeedSequence(seed.entropy, spawn_key=seed.spawn_key,
                                      pool_size=seed.pool_size)
    if int(seed) != seed or seed < 0:
        raise ValueError(f"seed: must be a non-negative integer or a SeedSequence, got {seed}")
    return np.random.SeedSequence(int(seed))


def concat_realizations(parts) -> Realization:
    """The realizations ``parts`` (same seed and steps) as one, runs in order."""
    return _from_arrays(parts[0].seed, parts[0].steps,
                        [np.concatenate(a) for a in zip(*(p.arrays for p in parts))])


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
    key = (setup.hash(), int(steps))
    if key not in _SIGNALS:         # computed once per setup; each caller gets its own copies
        if len(_SIGNALS) >= _SIGNALS_KEPT:
            _SIGNALS.pop(next(iter(_SIGNALS)))
        _SIGNALS[key] = _scenario_signals(setup, steps)
    return {name: value.copy() for name, value in _SIGNALS[key].items()}


_SIGNALS: dict = {}
_SIGNALS_KEPT = 8
"""Setups whose scenario signals :func:`scenario_signals` keeps (by ``Setup.hash()``)."""


def _scenario_signals(setup: Setup, steps: int) -> dict:
    """The signals of :func:`scenario_signals`, computed."""
    r = reference.reference_input(steps, setup)
    return {"r": r, "v": disturbance(steps, setup),
            "thrust_attack": attack_signals.thrust_attack(steps, setup.h, setup.attacks),
            "fs": attack_signals.sensor_attack(steps, setup.h, setup.attacks),
            "xr": reference.reference_trajectory(r, setup)}


def initial_states(setup: Setup, n_observer: int):
    """(X(0), X-hat(0)): printed plant parts, attack states padded with zero (Assumption 2).

    With ``observer_velocity == 'reference'`` (the default, D22) X-hat(0)'s velocities are r(0)'s.

    Parameters
    ----------
    setup : Setup
    n_observer : int
        Length of X-hat (12, or 12 + 5(d + 1) with attack states).

    Returns
    -------
    x0 : ndarray, shape (12,)
    xhat0 : ndarray, shape (n_observer,)

    Examples
    --------
    >>> from qsec.model.params import paper_setup
    >>> x0, xhat0 = initial_states(paper_setup(), 32)
    >>> xhat0[[1, 3, 5]].round(3).tolist()
    [1.5, 0.0, 0.5]
    >>> s = paper_setup().with_changes(initial__observer_velocity="printed")
    >>> initial_states(s, 32)[1][[1, 3, 5]].tolist()
    [0.0, 0.0, 0.0]
    """
    x0 = np.array(setup.initial.plant_state)
    xhat0 = np.zeros(n_observer)
    xhat0[:12] = setup.initial.observer_state
    if setup.initial.observer_velocity == "reference":
        # x2, y2, z2 of r(0): what the controller commands, not the plant's unknown velocity
        # (+ 0.0 turns r(0)'s y2 = -0.0 into 0.0)
        xhat0[[1, 3, 5]] = reference.reference_input(1, setup)[0, [1, 3, 5]] + 0.0
    return x0, xhat0
