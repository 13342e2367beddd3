"""Parameter sweeps on the simulated loop: grids of Setup changes x Monte Carlo runs.

:func:`sweep` runs every point of a Cartesian grid of :meth:`Setup.with_changes` fields
with ``runs`` Monte Carlo runs each, in-process or spread over a ``dask.distributed``
client, one row per (point, run). Seeds: point p uses ``SeedSequence(seed).spawn(points)[p]``
(spawn key (p,)) and run r within it the simulator's own per-run child (spawn key (p, r)),
so a run's numbers do not depend on how the runs are chunked or on how many workers there
are; the table is the same bit for bit.

:func:`noise_delay_sweep` is the sweep behind ``notebooks/09_sweeps.ipynb`` and its stored
table ``data/sweeps/noise_delay.csv`` (regenerate with ``python -m qsec.sweeps --regenerate``).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from pathlib import Path

import numpy as np

from .gains import ObserverBasedDesign
from .params import Setup
from .simulate import simulate

__all__ = ["sweep", "grid_setups", "noise_sweep", "noise_delay_sweep", "noise_delay_maps",
           "load_sweep_table", "save_sweep_table", "SUMMARY_COLUMNS", "NOISE_DELAY_GRID",
           "NOISE_DELAY_DESIGNS"]

SUMMARY_COLUMNS = ("diverged", "divergence_step", "MISE_T", "MISE_O", "MISE_a",
                   "MITSE_T", "MITSE_O", "MITSE_a")
"""Per-run columns of a sweep table (from :meth:`SimulationResult.summary`)."""

NOISE_DELAY_GRID = {
    "noise__measurement_noise_std": [0.001, 0.003, 0.01, 0.02, 0.03, 0.05],
    "network__uplink_delay_probability": [0.0, 0.05, 0.1, 0.2, 0.3, 0.5],
}
"""Grid of the stored noise x delay sweep (6 x 6; the preset is std 0.01, probability 0.05)."""

NOISE_DELAY_DESIGNS = ("ours_security", "conventional")
"""Designs of the stored noise x delay sweep, loaded from ``data/gains/``."""

NOISE_DELAY_RUNS = 100
NOISE_DELAY_SEED = 0


def grid_setups(setup: Setup, grid: dict, design: ObserverBasedDesign | None = None) -> list:
    """All points of ``grid`` as (values, Setup), validated before any simulation.

    Parameters
    ----------
    setup : Setup
        The base setup.
    grid : dict
        ``{field: [values]}`` with fields in the :meth:`Setup.with_changes` convention
        (``group__name``, e.g. ``noise__measurement_noise_std``); Cartesian product, the last
        field varying fastest.
    design : ObserverBasedDesign, optional
        Checked against every point (its attack-model lag must match the setup's).

    Returns
    -------
    list of (dict, Setup)

    Raises
    ------
    ValueError
        Naming the field and the rule, for an unknown field, an empty value list or a value
        that the parameter's validation refuses.
    """
    if not isinstance(grid, dict) or not grid:
        raise ValueError("grid: must be a non-empty dict {field: [values]}")
    fields = list(grid)
    for name in fields:
        if not isinstance(name, str) or "__" not in name:
            raise ValueError(f"grid: field {name!r} must be 'group__name' (the Setup.with_changes "
                             "convention, e.g. noise__measurement_noise_std)")
        values = grid[name]
        if isinstance(values, (str, bytes)) or not hasattr(values, "__iter__"):
            raise ValueError(f"grid.{name}: values must be a list, got {values!r}")
        if len(list(values)) == 0:
            raise ValueError(f"grid.{name}: needs at least one value")
        for value in values:                  # each value alone: the error names the field
            try:
                setup.with_changes(**{name: value})
            except (TypeError, ValueError) as exc:
                raise ValueError(f"grid.{name} = {value!r}: {exc}") from None
    points = []
    for combo in itertools.product(*(list(grid[f]) for f in fields)):
        values = dict(zip(fields, combo))
        try:
            point = setup.with_changes(**values)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"grid point {values}: {exc}") from None
        if design is not None and design.attack_states and design.lag != point.lag:
            raise ValueError(f"grid point {values}: design {design.name!r} was made for lag "
                             f"d = {design.lag}, the point has d = {point.lag}")
        points.append((values, point))
    return points


def _point_seed(seed: int, point: int) -> np.random.SeedSequence:
    """Child ``point`` of ``SeedSequence(seed)``, made directly (spawning is stateful)."""
    return np.random.SeedSequence(int(seed), spawn_key=(int(point),))


def _run_chunk(setup: Setup, design: ObserverBasedDesign, seed, first: int, count: int,
               steps: int | None):
    """Summary columns of runs ``first .. first + count - 1`` of one grid point."""
    from .simulate import draw_realization
    rz = draw_realization(setup, count, seed, steps, first_run=first)
    table = simulate(setup, design, realization=rz, trajectories=False).summary()
    out = {col: table[col].to_numpy() for col in SUMMARY_COLUMNS}
    out["run"] = np.arange(first, first + count)
    return out


def sweep(setup: Setup, design: ObserverBasedDesign, grid: dict, runs: int, seed: int = 0,
          client=None, chunk_runs: int | None = None, steps: int | None = None,
          common_random_numbers: bool = False, progress=None):
    """Monte Carlo over a Cartesian grid of Setup changes: one row per grid point and run.

    Parameters
    ----------
    setup : Setup
        Base setup; each grid point is ``setup.with_changes(**point)``.
    design : ObserverBasedDesign
        Fixed gains, simulated at every point.
    grid : dict
        ``{field: [values]}``, fields as in :meth:`Setup.with_changes`
        (``noise__measurement_noise_std``, ``network__uplink_delay_probability``, ...).
    runs : int
        Monte Carlo runs per point.
    seed : int
        Root seed. Point p uses ``SeedSequence(seed).spawn(points)[p]``; run r the
        simulator's per-run child of it (see :func:`qsec.draw_realization`).
    client : dask.distributed.Client, optional
        Spread chunks of runs over its workers; None runs in this process.
    chunk_runs : int, optional
        Runs per task (default: at most 50, and ``runs`` split evenly over at least two
        tasks per worker). Does not change any number.
    steps : int, optional
        Default ``setup.horizon.steps`` of each point.
    common_random_numbers : bool
        Use the same draws at every point (run r from ``SeedSequence(seed)``, as
        ``simulate(..., seed=seed)``), e.g. to compare noise levels on the same normals.
    progress : callable, optional
        ``progress(done, total)`` after each finished task (no timings).

    Returns
    -------
    pandas.DataFrame
        Columns: ``design``, the grid fields, ``point``, ``run``, then
        :data:`SUMMARY_COLUMNS`; sorted by point and run. Diverged runs have NaN sums and
        their ``divergence_step``.

    Raises
    ------
    ValueError
        Before any simulation, for a bad grid field or value (see :func:`grid_setups`) or
        bad ``runs``/``seed``/``chunk_runs``.
    """
    import pandas as pd
    if int(runs) != runs or runs < 1:
        raise ValueError(f"runs: must be a positive integer, got {runs}")
    if int(seed) != seed or seed < 0:
        raise ValueError(f"seed: must be a non-negative integer, got {seed}")
    if chunk_runs is not None and (int(chunk_runs) != chunk_runs or chunk_runs < 1):
        raise ValueError(f"chunk_runs: must be a positive integer, got {chunk_runs}")
    runs, seed = int(runs), int(seed)
    points = grid_setups(setup, grid, design)
    if chunk_runs is None:
        workers = len(client.scheduler_info()["workers"]) if client is not None else 1
        tasks_wanted = max(1, math.ceil(2 * workers / len(points)))
        chunk_runs = min(50, max(1, math.ceil(runs / tasks_wanted)))
    tasks = []
    for p, (_, point) in enumerate(points):
        point_seed = seed if common_random_numbers else _point_seed(seed, p)
        for first in range(0, runs, int(chunk_runs)):
            tasks.append((p, point, point_seed, first, min(int(chunk_runs), runs - first)))
    results = {}
    if client is None:
        for i, (p, point, point_seed, first, count) in enumerate(tasks):
            results[(p, first)] = _run_chunk(point, design, point_seed, first, count, steps)
            if progress is not None:
                progress(i + 1, len(tasks))
    else:
        from distributed import as_completed
        design_future = client.scatter(design, broadcast=True)
        futures = {client.submit(_run_chunk, point, design_future, point_seed, first, count,
                                 steps, pure=False): (p, first)
                   for p, point, point_seed, first, count in tasks}
        for i, future in enumerate(as_completed(futures)):
            results[futures[future]] = future.result()
            if progress is not None:
                progress(i + 1, len(tasks))
    frames = []
    for p, (values, _) in enumerate(points):
        parts = [results[(q, first)] for q, _, _, first, _ in tasks if q == p]
        cols = {"design": design.name}
        cols.update({name: [value] * runs for name, value in values.items()})
        cols["point"] = p
        cols["run"] = np.concatenate([part["run"] for part in parts])
        for col in SUMMARY_COLUMNS:
            cols[col] = np.concatenate([part[col] for part in parts])
        frames.append(pd.DataFrame(cols))
    return pd.concat(frames, ignore_index=True)


def noise_sweep(setup: Setup, designs, levels=(0.001, 0.01, 0.03, 0.1, 0.3, 1.0), runs: int = 20,
                seed: int = 0, steps: int | None = None):
    """Monte Carlo over the measurement-noise std (the paper prints 1.0; our preset is 0.01).

    The gains stay fixed (as designed for the preset); only n(kh) changes. A call of
    :func:`sweep` with common random numbers: every level sees the same normals (scaled by
    the level), as ``simulate(..., seed=seed)`` draws them.

    Parameters
    ----------
    setup : Setup
    designs : ObserverBasedDesign or sequence of them
    levels : sequence of float
        Values of ``noise.measurement_noise_std``.
    runs, seed, steps
        Monte Carlo runs per level; the same seed at every level.

    Returns
    -------
    pandas.DataFrame
        One row per (design, level): diverged runs, median and 90th percentile of the final
        MISE_T and MISE_O over the runs that did not diverge.
    """
    import pandas as pd
    if isinstance(designs, ObserverBasedDesign):
        designs = [designs]
    field = "noise__measurement_noise_std"
    rows = []
    for design in designs:
        table = sweep(setup, design, {field: [float(v) for v in levels]}, runs, seed,
                      steps=steps, common_random_numbers=True)
        for level, group in table.groupby("point", sort=True):
            ok = group[~group.diverged]
            rows.append({"design": design.name, "noise_std": float(group[field].iloc[0]),
                         "runs": runs, "diverged": int(group.diverged.sum()),
                         "MISE_T_median": float(np.median(ok.MISE_T)) if len(ok) else np.nan,
                         "MISE_T_p90": float(np.percentile(ok.MISE_T, 90)) if len(ok) else np.nan,
                         "MISE_O_median": float(np.median(ok.MISE_O)) if len(ok) else np.nan})
    return pd.DataFrame(rows)
