"""``qsec sweep``: a Monte Carlo sweep over a grid of Setup changes, from the command line.

Example::

    qsec sweep --design ours_security --grid noise__measurement_noise_std=0.01,0.03 \\
        --grid network__uplink_delay_probability=0.05,0.2 --runs 100 --seed 0 \\
        --workers 2 --out sweep.csv

Each grid point changes the flown plant; the observer and controller keep the design's own models
(the setup it was stored for) unless ``--matched-model`` rebuilds them from every point, e.g.::

    qsec sweep --design ours_security --grid quadrotor__mass=1.8,2.0,2.2 --runs 100

flies three plant masses with the model of a 2 kg quadrotor. The grid's base is the setup the
design carries (recorded by ``qsec design``; the paper's for the shipped designs), changed by
``--set FIELD=VALUE`` (the grid's syntax, one value, repeatable); ``--name`` labels the table.

Bad arguments print one line to stderr and exit with status 2 (no traceback).
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
from pathlib import Path

from qsec._progress import Progress
from qsec.cli.args import OneLineParser
from qsec.cli.paths import checked_output_file
from qsec.cli.setups import apply_sets, describe_setup, load_cli_design, parse_sets, parse_value

__all__ = ["add_parser", "run", "main", "parse_grid", "regenerate"]


class UsageError(ValueError):
    """A bad command-line argument (reported in one line, exit status 2)."""


def parse_grid(items) -> dict:
    """``["field=v1,v2", ...]`` to ``{field: [v1, v2]}``, values as :func:`parse_value` reads them.

    Examples
    --------
    >>> parse_grid(["noise__measurement_noise_std=0.01,0.1"])
    {'noise__measurement_noise_std': [0.01, 0.1]}
    >>> parse_grid(["network__downlink_delay_bounds=0:2,0:3"])
    {'network__downlink_delay_bounds': [(0, 2), (0, 3)]}
    """
    grid = {}
    for item in items or []:
        name, sep, values = item.partition("=")
        name = name.strip()
        if not sep or not name or not values.strip():
            raise UsageError(f"--grid {item!r}: must be field=v1,v2,...")
        if name in grid:
            raise UsageError(f"--grid {name}: given twice")
        grid[name] = [parse_value(v) for v in values.split(",") if v.strip()]
    if not grid:
        raise UsageError("--grid: at least one field=v1,v2,... is needed")
    return grid


def add_parser() -> argparse.ArgumentParser:
    """The ``qsec sweep`` argument parser."""
    p = OneLineParser(prog="qsec sweep", description=__doc__,
                      formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--design", required=True,
                   help="stored design: data/gains/NAME (.npz + .json), or a path without suffix")
    p.add_argument("--grid", action="append", metavar="FIELD=V1,V2",
                   help="Setup.with_changes field and values (repeat for a Cartesian grid)")
    p.add_argument("--runs", type=int, default=100, help="Monte Carlo runs per grid point")
    p.add_argument("--seed", type=int, default=0, help="root seed (default 0)")
    p.add_argument("--steps", type=int, default=None, help="steps per run (default: 6000)")
    p.add_argument("--chunk-runs", type=int, default=None, help="runs per task")
    p.add_argument("--common-random-numbers", action="store_true",
                   help="the same draws at every grid point")
    p.add_argument("--matched-model", action="store_true",
                   help="rebuild the observer/controller models from every grid point (plant and "
                        "model agree); default: the design's own models, so a grid over plant "
                        "fields (quadrotor__mass=1.8,2.2) flies a changed plant with a fixed model")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--scheduler", metavar="ADDRESS", default=None,
                       help="dask.distributed scheduler, e.g. tcp://10.0.0.5:8786")
    where.add_argument("--workers", type=int, default=None,
                       help="start a local dask cluster with N worker processes")
    p.add_argument("--out", default=None,
                   help="new table file: .csv, or .parquet (needs pyarrow); not inside data/")
    p.add_argument("--force", action="store_true",
                   help="allow --out over an existing file or inside data/")
    p.add_argument("--gains-dir", default="data/gains", help="where designs are stored")
    p.add_argument("--set", action="append", metavar="FIELD=VALUE",
                   help="change the grid's base setup (the design's own) in one field (repeat)")
    p.add_argument("--name", default=None,
                   help="label of the sweep: a 'name' column of the table (default: none)")
    return p


def _check(args):
    for flag, value, low in (("--runs", args.runs, 1), ("--seed", args.seed, 0),
                             ("--steps", args.steps, 1), ("--workers", args.workers, 1),
                             ("--chunk-runs", args.chunk_runs, 1)):
        if value is not None and value < low:
            raise UsageError(f"{flag}: must be >= {low}, got {value}")
    if args.out is not None:
        if not args.out.strip():
            raise UsageError("--out '': empty; give a path")
        suffix = Path(args.out).suffix.lower()
        if suffix not in (".csv", ".parquet"):
            raise UsageError(f"--out {args.out}: must end in .csv or .parquet")
        if suffix == ".parquet" and importlib.util.find_spec("pyarrow") is None:
            raise UsageError(f"--out {args.out}: writing parquet needs pyarrow, which is not "
                             "installed; use a .csv file")
        checked_output_file(args.out, "--out", args.force)


def _load_design(args):
    """(design, the setup it carries) of ``--design``."""
    name = Path(args.design)
    path = name if name.parent != Path(".") else Path(args.gains_dir) / name
    if not path.with_suffix(".json").exists():
        raise UsageError(f"--design {args.design}: no stored design {path}.json")
    return load_cli_design(path.parent, path.name)


def _local_client(workers: int):
    """(client, cluster) of a local dask cluster of ``workers`` processes, one thread each."""
    from distributed import Client, LocalCluster
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                           host="127.0.0.1", dashboard_address=None)
    try:
        return Client(cluster), cluster
    except BaseException:          # no client: the cluster's worker processes must not outlive us
        cluster.close()
        raise


def _close(client, cluster) -> None:
    """Close the dask client, then its local cluster (either may be None)."""
    for part in (client, cluster):
        if part is not None:
            part.close()


class _TaskProgress:
    """The sweep's ``progress(done, total)`` as a :class:`qsec._progress.Progress` line."""

    def __init__(self, label: str = "sweep tasks"):
        self.label, self.meter = label, None

    def __call__(self, done: int, total: int) -> None:
        if self.meter is None:
            self.meter = Progress(int(total), self.label, unit="tasks")
        self.meter.update(int(done) - self.meter.done)
        if done >= total:
            self.meter.close()


def run(args) -> int:
    """Run a parsed ``qsec sweep``; returns the exit status (2 for bad arguments)."""
    from qsec.report.sweeps import grid_setups, sweep
    from qsec.simulation.budget import check_simulation_size
    try:
        _check(args)
        grid = parse_grid(args.grid)
        sets = parse_sets(args.set)
        if args.name is not None and not args.name.strip():
            raise UsageError("--name '': give a label for the sweep")
        design, carried = _load_design(args)
        setup = apply_sets(carried, sets)
        points = grid_setups(setup, grid, design)   # every point validated before any work
        # one task holds at most chunk_runs runs (50 by default) of one point in memory
        task_runs = min(args.runs, args.chunk_runs or 50)
        for _, point in points:
            check_simulation_size(task_runs, args.steps or point.horizon.steps,
                                  what="runs of a task x --steps")
    except ValueError as exc:
        print(f"qsec sweep: error: {exc}", file=sys.stderr)
        return 2
    client = cluster = None
    try:
        if args.scheduler or args.workers:
            try:
                from distributed import Client
            except ImportError:                   # pragma: no cover - dask is a dependency
                print("qsec sweep: error: --scheduler/--workers need dask.distributed",
                      file=sys.stderr)
                return 2
            if args.scheduler:
                try:
                    client = Client(args.scheduler, timeout="10s")
                except (OSError, TimeoutError) as exc:
                    print(f"qsec sweep: error: --scheduler {args.scheduler}: cannot connect "
                          f"({exc})", file=sys.stderr)
                    return 2
            else:
                client, cluster = _local_client(args.workers)
        table = sweep(setup, design, grid, args.runs, args.seed, client=client,
                      chunk_runs=args.chunk_runs, steps=args.steps,
                      common_random_numbers=args.common_random_numbers, progress=_TaskProgress(),
                      model_setup="flown" if args.matched_model else None)
    finally:
        _close(client, cluster)
    if args.name is not None:
        table.insert(0, "name", args.name)
    if args.out:
        if args.out.lower().endswith(".parquet"):
            table.to_parquet(args.out, index=False)
        else:
            table.to_csv(args.out, index=False)
        print(f"{len(table)} rows written to {args.out}")
    by_point = table.groupby("point", sort=True)
    summary = by_point[list(grid)].first()
    summary["diverged"] = by_point.diverged.sum()
    summary["MISE_T_median"] = by_point.MISE_T.median()
    print(f"design: {design.name}, runs per point: {args.runs}, seed: {args.seed}, models: "
          + ("rebuilt from every grid point" if args.matched_model else
             f"the design's own ({describe_setup(carried)})")
          + ("" if not sets else f"; grid base: {describe_setup(setup)}")
          + ("" if args.name is None else f"; name: {args.name}"))
    print(summary.to_string())
    return 0


def regenerate(argv) -> int:
    """``qsec sweep --regenerate [--workers N]``: rewrite the stored noise x delay sweep."""
    from qsec.report.sweeps import NOISE_DELAY_TABLE, regenerate_noise_delay
    parser = OneLineParser(prog="qsec sweep --regenerate",
                           description="regenerate data/sweeps/noise_delay.csv")
    parser.add_argument("--regenerate", action="store_true", required=True)
    parser.add_argument("--workers", type=int, default=None,
                        help="local dask worker processes (default: in-process)")
    parser.add_argument("--out", default=str(NOISE_DELAY_TABLE))
    parser.add_argument("--gains-dir", default="data/gains")
    parser.add_argument("--force", action="store_true",
                        help="needed to rewrite the stored table (it is inside data/)")
    args = parser.parse_args(argv)
    try:
        checked_output_file(args.out, "--out", args.force)
    except ValueError as exc:
        print(f"qsec sweep: error: {exc}", file=sys.stderr)
        return 2
    client = cluster = None
    if args.workers:
        client, cluster = _local_client(args.workers)
    try:
        js = regenerate_noise_delay(args.out, args.gains_dir, client=client,
                                    progress=_TaskProgress())
    finally:
        _close(client, cluster)
    print(f"wrote {args.out} and {js}")
    return 0


def main(argv=None) -> int:
    """Entry point of ``qsec sweep ...`` (``argv`` without the word ``sweep``)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if "--regenerate" in argv:
        return regenerate(argv)
    return run(add_parser().parse_args(argv))
