"""Parameter sweeps on the simulated loop: grids of Setup changes x Monte Carlo runs.

:func:`sweep` runs every point of a grid of :meth:`Setup.with_changes` fields with ``runs``
Monte Carlo runs each, in-process or over a ``dask.distributed`` client, one row per (point,
run). Point p uses the seed child with spawn key (p,) and run r within it the key (p, r), so
the table is the same bit for bit however the runs are chunked or spread. The module also
stores and checks sealed tables (csv + JSON manifest, optional .npz) for the other reports.
:func:`noise_delay_sweep` is the sweep behind ``notebooks/09_sweeps.ipynb`` and its stored
table ``data/sweeps/noise_delay.csv`` (``qsec sweep --regenerate``).
"""

from __future__ import annotations

import argparse
import hashlib
import itertools
import math
import sys
from pathlib import Path

import numpy as np

from qsec.gains import (ObserverBasedDesign, checked_manifest, load_design, read_manifest,
                        write_manifest)
from qsec.model.params import Setup, paper_setup
from qsec.simulation import flight_model_setup, simulate

__all__ = ["sweep", "grid_setups", "noise_sweep", "noise_delay_sweep", "noise_delay_maps",
           "load_sweep_table", "save_sweep_table", "save_table_arrays", "load_table_arrays",
           "regenerate_noise_delay",
           "stored_table_is_current", "recheck_first_runs", "SUMMARY_COLUMNS", "NOISE_DELAY_GRID",
           "NOISE_DELAY_DESIGNS", "NOISE_DELAY_TABLE"]

SUMMARY_COLUMNS = ("diverged", "divergence_step", "MISE_T", "MISE_O", "MISE_a",
                   "MITSE_T", "MITSE_O", "MITSE_a")
"""Per-run columns of a sweep table (from :meth:`SimulationResult.summary`)."""

NOISE_DELAY_GRID = {
    "noise__measurement_noise_std": [0.001, 0.01, 0.02, 0.03, 0.05, 0.1],
    "network__uplink_delay_probability": [0.0, 0.05, 0.1, 0.2, 0.3, 0.5],
}
"""Grid of the stored noise x delay sweep (6 x 6; the preset is std 0.01, probability 0.05)."""

NOISE_DELAY_DESIGNS = ("ours_lmi", "conventional_pdc")
"""Designs of the stored noise x delay sweep, loaded from ``data/gains/``."""

NOISE_DELAY_RUNS = 100
NOISE_DELAY_SEED = 0


def grid_setups(setup: Setup, grid, design: ObserverBasedDesign | None = None) -> list:
    """All points of ``grid`` as (values, Setup), validated before any simulation.

    Parameters
    ----------
    setup : Setup
        The base setup.
    grid : dict or list of dict
        ``{field: [values]}``, fields ``group__name`` as in :meth:`Setup.with_changes`, for a
        Cartesian product (the last field fastest); or a list of points ``[{field: value}]``
        (fields that move together), all with the same fields.
    design : ObserverBasedDesign, optional
        Checked against every point (its attack-model lag must match the setup's).

    Returns
    -------
    list of (dict, Setup)

    Raises
    ------
    ValueError
        Naming the field, for an unknown field, an empty value list or a refused value.
    """
    if isinstance(grid, (list, tuple)):
        return _listed_points(setup, grid, design)
    if not isinstance(grid, dict) or not grid:
        raise ValueError("grid: must be a non-empty dict {field: [values]} or a list of points")
    fields = list(grid)
    for name in fields:
        _check_field(name, "grid")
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
    return [_grid_point(setup, dict(zip(fields, combo)), design)
            for combo in itertools.product(*(list(grid[f]) for f in fields))]


def _check_field(name, where: str):
    """Refuse a grid field that is not ``'group__name'`` (the Setup.with_changes convention)."""
    if not isinstance(name, str) or "__" not in name:
        raise ValueError(f"{where}: field {name!r} must be 'group__name' (the Setup.with_changes "
                         "convention, e.g. noise__measurement_noise_std)")


def _grid_point(setup: Setup, values: dict, design) -> tuple:
    """(values, setup.with_changes(**values)), the error naming the point."""
    try:
        point = setup.with_changes(**values)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"grid point {values}: {exc}") from None
    if design is not None and design.attack_states and design.lag != point.lag:
        raise ValueError(f"grid point {values}: design {design.name!r} was made for lag "
                         f"d = {design.lag}, the point has d = {point.lag}")
    return values, point


def _listed_points(setup: Setup, grid, design) -> list:
    """The points of a listed grid ``[{field: value}, ...]`` (see :func:`grid_setups`)."""
    if not grid:
        raise ValueError("grid: a list of points needs at least one point")
    fields = None
    for i, values in enumerate(grid):
        if not isinstance(values, dict) or not values:
            raise ValueError(f"grid[{i}]: must be a non-empty dict {{field: value}}, got "
                             f"{values!r}")
        for name in values:
            _check_field(name, f"grid[{i}]")
        if fields is None:
            fields = list(values)
        elif set(values) != set(fields):
            raise ValueError(f"grid[{i}]: fields {sorted(values)} differ from grid[0]'s "
                             f"{sorted(fields)}; every point must set the same fields")
    return [_grid_point(setup, {f: values[f] for f in fields}, design) for values in grid]


def _point_seed(seed: int, point: int) -> np.random.SeedSequence:
    """Child ``point`` of ``SeedSequence(seed)``, made directly (spawning is stateful)."""
    return np.random.SeedSequence(int(seed), spawn_key=(int(point),))


def _run_chunk(setup: Setup, design: ObserverBasedDesign, seed, first: int, count: int,
               steps: int | None, model_setup=None):
    """Summary columns of runs ``first .. first + count - 1`` of one grid point."""
    table = simulate(setup, design, runs=count, seed=seed, steps=steps, first_run=first,
                     trajectories=False, series=False, model_setup=model_setup).summary()
    out = {col: table[col].to_numpy() for col in SUMMARY_COLUMNS}
    out["run"] = np.arange(first, first + count)
    return out


def sweep(setup: Setup, design: ObserverBasedDesign, grid, runs: int, seed: int = 0,
          client=None, chunk_runs: int | None = None, steps: int | None = None,
          common_random_numbers: bool = False, progress=None, model_setup=None):
    """Monte Carlo over a grid of Setup changes: one row per grid point and run.

    Each point changes the *flown* setup; the observer and controller models come from
    ``model_setup`` (as in :func:`qsec.simulate`): by default the design's own, so a grid over
    plant fields is "plant changed, model fixed"; ``"flown"`` rebuilds them at every point.

    Parameters
    ----------
    setup : Setup
        Base setup; each grid point is ``setup.with_changes(**point)``.
    design : ObserverBasedDesign
        Fixed gains, simulated at every point.
    grid : dict or list of dict
        ``{field: [values]}`` or a list of points (see :func:`grid_setups`).
    runs : int
        Monte Carlo runs per point.
    seed : int
        Root seed; point p uses its child p, run r that child's per-run child.
    client : dask.distributed.Client, optional
        Spread chunks of runs over its workers; None runs in this process.
    chunk_runs : int, optional
        Runs per task (default at most 50, at least two tasks per worker); changes no number.
    steps : int, optional
        Default ``setup.horizon.steps`` of each point.
    common_random_numbers : bool
        The same draws at every point (run r of ``simulate(..., seed=seed)``).
    progress : callable, optional
        ``progress(done, total)`` after each finished task.
    model_setup : Setup, 'flown' or None
        The setup of the observer/controller models at every point.

    Returns
    -------
    pandas.DataFrame
        ``design``, the grid fields, ``point``, ``run``, then :data:`SUMMARY_COLUMNS`, sorted
        by point and run (diverged runs: NaN sums and their ``divergence_step``).

    Raises
    ------
    ValueError
        Before any simulation, for a bad grid or bad ``runs``/``seed``/``chunk_runs``.
    """
    runs, seed = _checked_sweep_arguments(runs, seed, chunk_runs)
    if client is not None and not (hasattr(client, "submit") and hasattr(client, "scatter")):
        raise ValueError("client: must be a dask.distributed.Client (e.g. "
                         f"Client('tcp://10.0.0.5:8786')), got {type(client).__name__} {client!r}")
    points = grid_setups(setup, grid, design)
    for _, point in points:       # a bad model_setup is refused before any simulation
        flight_model_setup(point, design, model_setup)
    if chunk_runs is None:
        chunk_runs = _default_chunk_runs(client, len(points), runs)
    tasks = _sweep_tasks(points, runs, seed, int(chunk_runs), common_random_numbers)
    if client is None:
        results = _run_here(tasks, design, steps, progress, model_setup)
    else:
        results = _run_on_client(client, tasks, design, steps, progress, model_setup)
    return _sweep_table(points, tasks, results, design, runs)


def _checked_sweep_arguments(runs, seed, chunk_runs) -> tuple[int, int]:
    """``runs`` and ``seed`` of :func:`sweep` as int, after checking them and ``chunk_runs``."""
    if int(runs) != runs or runs < 1:
        raise ValueError(f"runs: must be a positive integer, got {runs}")
    if int(seed) != seed or seed < 0:
        raise ValueError(f"seed: must be a non-negative integer, got {seed}")
    if chunk_runs is not None and (int(chunk_runs) != chunk_runs or chunk_runs < 1):
        raise ValueError(f"chunk_runs: must be a positive integer, got {chunk_runs}")
    return int(runs), int(seed)


def _default_chunk_runs(client, n_points: int, runs: int) -> int:
    """At most 50 runs a task, and at least two tasks per worker over the grid."""
    workers = len(client.scheduler_info()["workers"]) if client is not None else 1
    tasks_wanted = max(1, math.ceil(2 * workers / n_points))
    return min(50, max(1, math.ceil(runs / tasks_wanted)))


def _sweep_tasks(points: list, runs: int, seed: int, chunk_runs: int,
                 common_random_numbers: bool) -> list:
    """(point index, point setup, point seed, first run, run count) of every chunk."""
    tasks = []
    for p, (_, point) in enumerate(points):
        point_seed = seed if common_random_numbers else _point_seed(seed, p)
        for first in range(0, runs, chunk_runs):
            tasks.append((p, point, point_seed, first, min(chunk_runs, runs - first)))
    return tasks


def _run_here(tasks: list, design: ObserverBasedDesign, steps: int | None, progress,
              model_setup=None) -> dict:
    """The chunks run one after the other in this process: (point, first run) -> columns."""
    results = {}
    for i, (p, point, point_seed, first, count) in enumerate(tasks):
        results[(p, first)] = _run_chunk(point, design, point_seed, first, count, steps,
                                         model_setup)
        if progress is not None:
            progress(i + 1, len(tasks))
    return results


def _run_on_client(client, tasks: list, design: ObserverBasedDesign, steps: int | None,
                   progress, model_setup=None) -> dict:
    """The chunks spread over a ``dask.distributed`` client: (point, first run) -> columns."""
    # lazy: dask.distributed is heavy and only needed when a client is given
    from distributed import as_completed
    design_future = client.scatter(design, broadcast=True)
    futures = {client.submit(_run_chunk, point, design_future, point_seed, first, count,
                             steps, model_setup, pure=False): (p, first)
               for p, point, point_seed, first, count in tasks}
    results = {}
    for i, future in enumerate(as_completed(futures)):
        results[futures[future]] = future.result()
        if progress is not None:
            progress(i + 1, len(tasks))
    return results


def _sweep_table(points: list, tasks: list, results: dict, design: ObserverBasedDesign,
                 runs: int):
    """One row per (point, run) from the chunks' columns, in point and run order."""
    import pandas as pd  # lazy: ``import qsec`` imports this module and stays free of pandas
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

    The gains stay fixed; with common random numbers every level sees the same normals.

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
    import pandas as pd  # lazy: ``import qsec`` imports this module and stays free of pandas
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


# ---------------------------------------------------------------- noise x delay (notebook 09)

NOISE_DELAY_TABLE = Path("data") / "sweeps" / "noise_delay.csv"
"""Stored table of :func:`noise_delay_sweep`, with a JSON manifest beside it."""


def _sha256(path: Path) -> str:
    """The sha256 of a file, in hex."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _design_hashes(names, gains_dir) -> dict:
    """Stored design name -> the sha256 of its gains (``.npz``) that its manifest records."""
    return {name: read_manifest(Path(gains_dir) / f"{name}.json")["npz_sha256"] for name in names}


def _stored_designs(setup: Setup, names, gains_dir):
    """(designs, :func:`_design_hashes`) of stored designs loaded for ``setup``."""
    designs = [load_design(Path(gains_dir) / name, setup) for name in names]
    return designs, _design_hashes(names, gains_dir)


def noise_delay_sweep(runs: int = NOISE_DELAY_RUNS, seed: int = NOISE_DELAY_SEED,
                      designs=NOISE_DELAY_DESIGNS, grid: dict | None = None,
                      gains_dir="data/gains", client=None, steps: int | None = None,
                      progress=None):
    """Measurement-noise std x uplink delay probability, stored designs, the paper's scenario.

    Parameters
    ----------
    runs, seed : int
        Monte Carlo runs per grid point and root seed.
    designs : sequence of str
        Names of designs in ``gains_dir``, each swept with the same seeds.
    grid : dict, optional
        Default :data:`NOISE_DELAY_GRID` (6 x 6).
    gains_dir : str or Path
    client, steps, progress
        As in :func:`sweep`.

    Returns
    -------
    pandas.DataFrame
        The :func:`sweep` tables of the designs, one after the other.
    """
    import pandas as pd  # lazy: ``import qsec`` imports this module and stays free of pandas
    setup = paper_setup()
    grid = NOISE_DELAY_GRID if grid is None else grid
    loaded, _ = _stored_designs(setup, designs, gains_dir)
    return pd.concat([sweep(setup, d, grid, runs, seed, client=client, steps=steps,
                            progress=progress) for d in loaded], ignore_index=True)


def refuse_existing(path, force: bool) -> Path:
    """``path`` as a Path, refused (``force``) if it exists and ``force`` is False."""
    path = Path(path)
    if path.exists() and not force:
        raise ValueError(f"force: {path} exists (stored reference data); pass force=True "
                         "(--force) to overwrite it")
    return path


def _regeneration_parser(module: str, table, extra: str = "") -> argparse.ArgumentParser:
    """The parser of ``python -m qsec.report.<module>``: ``--out``, ``--gains-dir``, ``--force``."""
    ap = argparse.ArgumentParser(prog=f"python -m qsec.report.{module}",
                                 description=f"Regenerate {table}{extra}.")
    ap.add_argument("--out", default=str(table), help="the csv to write")
    ap.add_argument("--gains-dir", default="data/gains")
    ap.add_argument("--force", action="store_true", help="overwrite an existing table")
    return ap


def _regenerate_cli(name: str, out, regenerate) -> int:
    """Exit code of a ``python -m`` regeneration: 0 naming what was written, 2 on ValueError."""
    try:
        written = regenerate()
    except ValueError as exc:
        print(f"qsec {name}: error: {exc}", file=sys.stderr)
        return 2
    print(f"written: {out} and {written}")
    return 0


def save_sweep_table(table, path, manifest: dict) -> Path:
    """Write ``path`` (.csv) and ``path.json``: the manifest plus the csv's sha256.

    Returns the manifest path.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(path, index=False)
    manifest = dict(manifest, csv_sha256=_sha256(path), rows=int(len(table)),
                    columns=list(table.columns))
    return write_manifest(manifest, path.with_suffix(".json"))


def load_sweep_table(path):
    """Read a table stored by :func:`save_sweep_table`, checking it against its manifest.

    Returns
    -------
    (pandas.DataFrame, dict)
        The table and its manifest.

    Raises
    ------
    ValueError
        If the manifest is missing, the sha256 or the columns/row count do not match.
    """
    import pandas as pd  # lazy: ``import qsec`` imports this module and stays free of pandas
    path = Path(path)
    manifest = checked_manifest(path, path.with_suffix(".json"), "csv_sha256")
    table = pd.read_csv(path)
    if list(table.columns) != manifest.get("columns") or len(table) != manifest.get("rows"):
        raise ValueError(f"{path}: columns or row count differ from the manifest")
    return table, manifest


def save_table_arrays(table, path, manifest: dict, arrays: dict) -> Path:
    """:func:`save_sweep_table` with named arrays in ``path`` .npz; the manifest path."""
    npz = Path(path).with_suffix(".npz")
    npz.parent.mkdir(parents=True, exist_ok=True)
    np.savez(npz, **arrays)
    return save_sweep_table(table, path, dict(manifest, npz_file=npz.name,
                                              npz_sha256=_sha256(npz)))


def load_table_arrays(path):
    """(table, manifest, {name: array}) stored by :func:`save_table_arrays`, all checked.

    Raises
    ------
    ValueError
        As :func:`load_sweep_table`; ``npz_sha256`` if the arrays differ from the manifest.
    """
    table, manifest = load_sweep_table(path)
    npz = Path(path).with_name(manifest["npz_file"])
    if _sha256(npz) != manifest["npz_sha256"]:
        raise ValueError(f"npz_sha256: {npz} differs from the manifest")
    with np.load(npz, allow_pickle=False) as f:
        return table, manifest, {name: f[name] for name in f.files}


def regenerate_noise_delay(path=NOISE_DELAY_TABLE, gains_dir="data/gains", client=None,
                           progress=None) -> Path:
    """Recompute the stored noise x delay table and its manifest (minutes).

    Run it whenever the designs in ``gains_dir`` change (``qsec sweep --regenerate``).
    """
    table = noise_delay_sweep(gains_dir=gains_dir, client=client, progress=progress)
    _, hashes = _stored_designs(paper_setup(), NOISE_DELAY_DESIGNS, gains_dir)
    manifest = {"grid": NOISE_DELAY_GRID, "runs": NOISE_DELAY_RUNS, "seed": NOISE_DELAY_SEED,
                "designs": list(NOISE_DELAY_DESIGNS), "design_npz_sha256": hashes,
                "setup_hash": paper_setup().hash(), "steps": paper_setup().horizon.steps,
                "generated_by": "qsec sweep --regenerate "
                                "(qsec.report.sweeps.regenerate_noise_delay)"}
    return save_sweep_table(table, path, manifest)


def stored_table_is_current(manifest: dict, gains_dir="data/gains") -> bool:
    """Whether a stored noise x delay table was made with today's designs, grid and setup."""
    setup = paper_setup()
    _, hashes = _stored_designs(setup, manifest["designs"], gains_dir)
    return (manifest.get("design_npz_sha256") == hashes and manifest.get("grid") == NOISE_DELAY_GRID
            and manifest.get("setup_hash") == setup.hash())


def noise_delay_maps(table, decimals: int = 3) -> dict:
    """Per design: divergence rate and median final MISE_T over the grid, as pivot tables.

    Parameters
    ----------
    table : pandas.DataFrame
        A :func:`noise_delay_sweep` table.
    decimals : int
        Significant digits kept for the median (so printed numbers do not move with BLAS).

    Returns
    -------
    dict
        ``{design: {"divergence_rate": DataFrame, "median_MISE_T": DataFrame}}``, rows the
        noise std, columns the delay probability; the median over the runs not diverged.
    """
    rows, cols = list(NOISE_DELAY_GRID)
    out = {}
    for name, group in table.groupby("design", sort=False):
        rate = group.pivot_table(index=rows, columns=cols, values="diverged", aggfunc="mean")
        ok = group[~group.diverged.astype(bool)]
        median = ok.pivot_table(index=rows, columns=cols, values="MISE_T", aggfunc="median")
        median = median.reindex(index=rate.index, columns=rate.columns)
        out[name] = {"divergence_rate": rate.astype(float),
                     "median_MISE_T": median.map(lambda v: float(f"{v:.{decimals}g}")
                                                 if np.isfinite(v) else np.nan)}
    return out


def recheck_first_runs(table, runs: int = 10, gains_dir="data/gains", client=None,
                       rtol: float = 1e-9):
    """Recompute runs 0..runs-1 of every grid point and design of a stored table, and compare.

    Run r of point p has the same seed whatever the number of runs swept, so the fresh rows
    must equal the stored ones with ``run < runs``; ``rtol`` allows for another libm.

    Returns
    -------
    (pandas.DataFrame, dict)
        The fresh :func:`noise_delay_sweep` table and the verdict: ``runs``, ``rows``,
        ``max_relative_difference`` (MISE/MITSE), ``same_divergence`` and ``agrees``.
    """
    designs = list(dict.fromkeys(table.design))
    fresh = noise_delay_sweep(runs=runs, designs=designs, gains_dir=gains_dir, client=client)
    metric = ["MISE_T", "MISE_O", "MISE_a", "MITSE_T", "MITSE_O", "MITSE_a"]
    return fresh, _first_runs_verdict(table, fresh, runs, metric, rtol)


def _first_runs_verdict(table, fresh, runs: int, metric: list, rtol: float) -> dict:
    """Compare the rows ``run < runs`` of a stored per-run table with freshly computed ones."""
    key = ["design", "point", "run"]
    stored = table[table.run < runs].sort_values(key).reset_index(drop=True)
    new = fresh.sort_values(key).reset_index(drop=True)
    if len(stored) != len(new) or not stored[key].equals(new[key]):
        raise ValueError(f"table: its first {runs} runs do not cover the grid of the fresh runs")
    a, b = stored[metric].to_numpy(float), new[metric].to_numpy(float)
    same_nan = bool(np.array_equal(np.isnan(a), np.isnan(b)))
    with np.errstate(invalid="ignore"):
        rel = float(np.nanmax(np.abs(a - b) / np.maximum(np.abs(a), 1e-300))) \
            if np.isfinite(a).any() else 0.0
    same_div = bool(np.array_equal(stored.divergence_step.to_numpy(),
                                   new.divergence_step.to_numpy()))
    return {"runs": runs, "rows": int(len(new)), "max_relative_difference": rel,
            "same_divergence": same_div, "agrees": bool(same_nan and same_div and rel <= rtol)}
