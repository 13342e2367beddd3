"""Actuators a reader believes: the Section V Monte Carlo with and without thrust and torque
limits, and where a flight leaves the physical range (below the ground).

The paper's actuators are unlimited, and so are ours by default (deviation D20 is a switch,
``QuadrotorParams.thrust_limits`` and ``torque_limit``). :func:`vehicle_limits` derives a
physical pair from the vehicle: thrust in (0, 2 m g) and a torque limit from an arm length read
off the printed inertia. :func:`actuator_comparison` flies designs over the same realizations
with the limits off and on; :func:`below_ground` and :func:`ground_verdict` say whether and
when a flight goes below z = 0.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from qsec.gains import ObserverBasedDesign, load_design
from qsec.model.params import QuadrotorParams, Setup, paper_setup
from qsec.report.ablation import ledger_number
from qsec.report.flight import DESIGN_FILES, SETTLING_TIME_S, _check_int, _quiet, _realization
from qsec.simulation import SimulationResult, simulate

__all__ = ["vehicle_arm_length", "vehicle_torque_limit", "vehicle_limits", "limited_setup",
           "below_ground", "ground_verdict", "actuator_comparison", "shipped_designs",
           "comparison_markdown", "ACTUATOR_COLUMNS"]

_Z = 4                      # index of z in the state (qsec.model.quadrotor.STATE_NAMES)
_AXES = (0, 2, 4)           # x, y, z
_CHUNK = 50                 # runs simulated together with trajectories (about 170 MB)

ACTUATOR_COLUMNS = {
    "design": "name of the design",
    "limits": "'off' (the paper's unlimited actuators) or 'on' (thrust (0, F_max), "
              "|tau| <= tau_max)",
    "runs": "Monte Carlo runs",
    "lost_runs": "runs that diverged (a state beyond the engine's bound, e.g. |phi| >= pi/2)",
    "tracking_rms_after_10s_x": "median over runs of the RMS of x - x_r for t >= 10 s (m; NaN "
                                "when the flight ends before 10 s)",
    "tracking_rms_after_10s_y": "median over runs of the RMS of y - y_r for t >= 10 s (m)",
    "tracking_rms_after_10s_z": "median over runs of the RMS of z - z_r for t >= 10 s (m)",
    "min_z": "smallest z over the flight and the runs (m)",
    "share_runs_below_ground": "share of the flying runs with z < 0 at some sample",
    "first_below_ground_s": "median over those runs of the first time with z < 0 (s)",
    "max_abs_thrust_command": "largest |F(kh)| of the controller's command over the runs (N)",
    "median_max_abs_thrust_command": "median over runs of the run's largest |F(kh)| (N)",
    "min_thrust_command": "smallest F(kh) of the controller's command (N)",
    "share_thrust_clipped": "share of samples whose thrust input U_p + f_a lies outside "
                            "(0, F_max): clipped with limits on, would be clipped with them off",
    "share_torque_clipped": "share of samples with some |tau input| > tau_max (the same reading)",
}
"""Columns of :func:`actuator_comparison` -> what they measure (statistics over flying runs)."""


def vehicle_arm_length(quad: QuadrotorParams) -> float:
    """Arm length l = sqrt(2 J_phi / m) of a quadrotor with the printed mass and inertia.

    Four rotors of mass m/4 at distance l on the body axes give J_phi = m l^2 / 2 (the paper
    prints no arm length; 1.118 m for its vehicle, a lower bound).

    Parameters
    ----------
    quad : QuadrotorParams

    Returns
    -------
    float
        l in m.
    """
    return math.sqrt(2.0 * quad.inertia[0] / quad.mass)


def vehicle_torque_limit(quad: QuadrotorParams, thrust_to_weight: float = 2.0) -> float:
    """tau_max = l F_max / 4: the largest roll/pitch torque of four rotors of F_max / 4 each.

    Used as the one bound ``QuadrotorParams.torque_limit`` on all three torques (a box,
    generous for yaw).

    Parameters
    ----------
    quad : QuadrotorParams
    thrust_to_weight : float
        F_max / (m g), as in :meth:`~qsec.model.params.QuadrotorParams.physical_thrust_limits`.

    Returns
    -------
    float
        tau_max in N m (10.96 for the paper's vehicle).
    """
    f_max = quad.physical_thrust_limits(thrust_to_weight)[1]
    return vehicle_arm_length(quad) * f_max / 4.0


def vehicle_limits(quad: QuadrotorParams, thrust_to_weight: float = 2.0) -> dict:
    """The physical actuator limits of the vehicle: thrust (0, F_max) and tau_max.

    Parameters
    ----------
    quad : QuadrotorParams
    thrust_to_weight : float

    Returns
    -------
    dict
        ``thrust_limits`` (tuple, N), ``torque_limit`` (N m), ``arm_length`` (m).
    """
    return {"thrust_limits": quad.physical_thrust_limits(thrust_to_weight),
            "torque_limit": vehicle_torque_limit(quad, thrust_to_weight),
            "arm_length": vehicle_arm_length(quad)}


def limited_setup(setup: Setup, thrust_to_weight: float = 2.0) -> Setup:
    """``setup`` with the vehicle's actuator limits on (:func:`vehicle_limits`).

    Parameters
    ----------
    setup : Setup
    thrust_to_weight : float

    Returns
    -------
    Setup
    """
    lim = vehicle_limits(setup.quadrotor, thrust_to_weight)
    return setup.with_changes(quadrotor__thrust_limits=lim["thrust_limits"],
                              quadrotor__torque_limit=lim["torque_limit"])


def below_ground(result: SimulationResult, floor: float = 0.0) -> pd.DataFrame:
    """Per run: whether, when and how deep the vehicle goes below z = ``floor``.

    Parameters
    ----------
    result : SimulationResult
        With trajectories.
    floor : float
        The ground (m).

    Returns
    -------
    pandas.DataFrame
        ``run``, ``diverged``, ``below`` (some sample with z < floor), ``first_below_s``
        (first such time, NaN if none), ``min_z`` (m) and ``min_z_s`` (its time); NaN
        after a divergence is ignored.
    """
    if result.x is None:
        raise ValueError("result: below_ground needs trajectories (simulate(..., "
                         "trajectories=True))")
    z = result.x[:, :, _Z]
    finite = np.isfinite(z)
    under = finite & (z < floor)
    below = under.any(axis=1)
    first = np.where(below, result.t[np.argmax(under, axis=1)], np.nan)
    zz = np.where(finite, z, np.inf)
    k_min = np.argmin(zz, axis=1)
    return pd.DataFrame({"run": np.arange(result.runs), "diverged": result.diverged,
                         "below": below, "first_below_s": first,
                         "min_z": zz[np.arange(result.runs), k_min],
                         "min_z_s": result.t[k_min]})


def ground_verdict(result: SimulationResult, label: str, floor: float = 0.0) -> str:
    """One line per run: whether and when the vehicle goes below z = ``floor`` (to 0.1 s, 0.1 m).

    Parameters
    ----------
    result : SimulationResult
        With trajectories.
    label : str
        Name of the flight in the verdict.
    floor : float

    Returns
    -------
    str
    """
    lines = []
    for row in below_ground(result, floor).itertuples():
        name = label if result.runs == 1 else f"{label}, run {row.run}"
        if row.below:
            lines.append(f"{name}: goes below z = {floor:g} m at t = {row.first_below_s:.1f} s, "
                         f"down to z = {row.min_z:.1f} m at t = {row.min_z_s:.1f} s "
                         "(the model has no ground)")
        else:
            lines.append(f"{name}: stays above z = {floor:g} m (lowest z = {row.min_z:.1f} m)")
    return "\n".join(lines)


def _row(parts: list, lim: dict) -> dict:
    """Statistics of one (design, limits) Monte Carlo from its chunks."""
    diverged = np.concatenate([p.diverged for p in parts])
    out = {"runs": int(diverged.size), "lost_runs": int(diverged.sum())}
    if diverged.all():                  # no flying run: no statistic
        return {**out, **dict.fromkeys(list(ACTUATOR_COLUMNS)[4:], np.nan)}
    late = parts[0].t >= SETTLING_TIME_S
    rms, ground, cmd, u_in = [], [], [], []
    for p in parts:
        ok = ~p.diverged
        if late.any():
            err = p.x[ok][:, late][..., list(_AXES)] - p.xr[late][:, list(_AXES)]
            rms.append(np.sqrt(np.mean(err ** 2, axis=1)))
        else:               # the flight ends before the settling time: no tracking statistic
            rms.append(np.full((int(ok.sum()), 3), np.nan))
        ground.append(below_ground(p).loc[ok])
        cmd.append(p.u[ok][..., 0])
        u_in.append((p.up + p.fa)[ok])       # what reaches the actuators before clipping
    rms = np.concatenate(rms)
    ground = pd.concat(ground, ignore_index=True)
    cmd = np.concatenate(cmd)
    u_in = np.concatenate(u_in)
    lo, hi = lim["thrust_limits"]
    with np.errstate(invalid="ignore"):
        thrust_out = (u_in[..., 0] < lo) | (u_in[..., 0] > hi)
        torque_out = (np.abs(u_in[..., 1:]) > lim["torque_limit"]).any(axis=-1)
    med = np.median(rms, axis=0)
    return {
        **out, "tracking_rms_after_10s_x": med[0], "tracking_rms_after_10s_y": med[1],
        "tracking_rms_after_10s_z": med[2], "min_z": float(ground["min_z"].min()),
        "share_runs_below_ground": float(ground["below"].mean()),
        "first_below_ground_s": (float(ground["first_below_s"].median())
                                 if ground["below"].any() else np.nan),
        "max_abs_thrust_command": float(np.abs(cmd).max()),
        "median_max_abs_thrust_command": float(np.median(np.abs(cmd).max(axis=1))),
        "min_thrust_command": float(cmd.min()),
        "share_thrust_clipped": float(thrust_out.mean()),
        "share_torque_clipped": float(torque_out.mean()),
    }


def actuator_comparison(setup: Setup, designs: dict, runs: int = 100, seed: int = 0,
                        steps: int | None = None, thrust_to_weight: float = 2.0,
                        progress=None) -> pd.DataFrame:
    """Fly each design over the same ``runs`` realizations with the actuator limits off and on.

    'off' is ``setup`` as given, 'on' is :func:`limited_setup` of it; both fly the same draws
    (run 0 is the figures' run). The controller does not know its actuators are limited.

    Parameters
    ----------
    setup : Setup
        The flown scenario with its limits off.
    designs : dict
        Name -> :class:`~qsec.gains.ObserverBasedDesign`.
    runs : int
        Monte Carlo runs per design and limit setting.
    seed : int
    steps : int, optional
        Default ``setup.horizon.steps``.
    thrust_to_weight : float
        F_max / (m g) of the 'on' setting.
    progress : callable or None

    Returns
    -------
    pandas.DataFrame
        One row per (design, limits), columns :data:`ACTUATOR_COLUMNS` (clipped shares against
        the 'on' limits); ``attrs`` holds the limits used.

    Raises
    ------
    ValueError
        If ``setup`` has actuator limits, ``designs`` is not a non-empty dict of designs, or
        ``runs``/``seed``/``steps`` are out of range.
    """
    runs = _check_int(runs, "runs", 1)
    seed = _check_int(seed, "seed", 0)
    if steps is not None:
        steps = _check_int(steps, "steps", 2)
    if setup.quadrotor.thrust_limits is not None or setup.quadrotor.torque_limit is not None:
        raise ValueError("setup.quadrotor: actuator_comparison needs the limits off "
                         "(thrust_limits and torque_limit None); it switches them on itself")
    if not isinstance(designs, dict) or not designs:
        raise ValueError("designs: must be a non-empty dict name -> ObserverBasedDesign")
    for name, d in designs.items():
        if not isinstance(d, ObserverBasedDesign):
            raise ValueError(f"designs[{name!r}]: must be an ObserverBasedDesign, "
                             f"got {type(d).__name__}")
    say = _quiet(progress)
    lim = vehicle_limits(setup.quadrotor, thrust_to_weight)
    flown = {"off": setup, "on": limited_setup(setup, thrust_to_weight)}
    rz = _realization(setup, runs, seed, steps)
    rows = []
    for name, design in designs.items():
        for limits, s in flown.items():
            say(f"[actuators] {runs} runs of {name}, limits {limits}")
            parts = [simulate(s, design, trajectories=True,
                              realization=rz.subset(slice(first, first + _CHUNK)))
                     for first in range(0, runs, _CHUNK)]
            rows.append({"design": name, "limits": limits, **_row(parts, lim)})
            del parts
    table = pd.DataFrame(rows, columns=list(ACTUATOR_COLUMNS))
    table.attrs.update(thrust_limits=lim["thrust_limits"], torque_limit=lim["torque_limit"],
                       arm_length=lim["arm_length"], seed=seed, runs=runs)
    return table


_MARKDOWN_ROWS = (
    ("lost_runs", "runs lost (of {runs})"),
    ("tracking_rms_after_10s_x", "tracking RMS after 10 s, x (m, median)"),
    ("tracking_rms_after_10s_y", "tracking RMS after 10 s, y (m, median)"),
    ("tracking_rms_after_10s_z", "tracking RMS after 10 s, z (m, median)"),
    ("min_z", "lowest z over flights and runs (m)"),
    ("share_runs_below_ground", "share of runs going below z = 0"),
    ("first_below_ground_s", "first time below z = 0 (s, median over those runs)"),
    ("min_thrust_command", "smallest thrust command F (N)"),
    ("max_abs_thrust_command", "largest \\|F\\| commanded (N, over runs)"),
    ("median_max_abs_thrust_command", "largest \\|F\\| commanded (N, median over runs)"),
    ("share_thrust_clipped", "share of samples with U_p + f_a thrust outside (0, F_max)"),
    ("share_torque_clipped", "share of samples with some \\|τ input\\| > τ_max"),
)


def comparison_markdown(table: pd.DataFrame) -> str:
    """:func:`actuator_comparison` as the ledger prints it: one column per (design, limits).

    Parameters
    ----------
    table : pandas.DataFrame
        From :func:`actuator_comparison`.

    Returns
    -------
    str
        A markdown table (numbers by :func:`qsec.report.ablation.ledger_number`).
    """
    missing = [c for c in ACTUATOR_COLUMNS if c not in table.columns]
    if missing:
        raise ValueError(f"table: must have the columns of ACTUATOR_COLUMNS, missing {missing}")
    heads = [f"{r.design}, limits {r.limits}" for r in table.itertuples()]
    lines = ["| | " + " | ".join(heads) + " |", "|---" * (len(heads) + 1) + "|"]
    runs = int(table["runs"].max())
    for col, text in _MARKDOWN_ROWS:
        cells = [ledger_number(v) for v in table[col]]
        lines.append(f"| {text.format(runs=runs)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def shipped_designs(data_dir="data", setup: Setup | None = None) -> dict:
    """The two stored designs of Section V (:data:`DESIGN_FILES`).

    Parameters
    ----------
    data_dir : str or Path
    setup : Setup, optional
        Default :func:`qsec.paper_setup`.

    Returns
    -------
    dict
        Design name -> ObserverBasedDesign, security first.
    """
    setup = paper_setup() if setup is None else setup
    gains = Path(data_dir) / "gains"
    return {stem: load_design(gains / stem, setup) for stem in DESIGN_FILES.values()}
