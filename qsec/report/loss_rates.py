"""Runs lost at the start-up, per design and start-up convention: the stored loss-rate table.

How the observer's velocity estimates start is ``InitialParams.observer_velocity``:
``'reference'`` (the package's default, deviation D22: those of r(0)) or ``'printed'`` (the
paper's zeros). A run is *lost* when it leaves the divergence box of :func:`qsec.simulate`.
:func:`startup_loss_table` flies many seeded runs of each stored design under each convention
and gives per row the lost runs, the rate and its exact (Clopper-Pearson) 95 % upper bound;
run r of a row is run r of ``qsec.simulate(..., seed=seed)`` whatever the chunk.
:func:`save_loss_table` stores it as ``data/reproduction/startup_loss_rates.csv`` (sha256 in
the reproduction manifest); :func:`check_loss_slice` re-flies a slice and compares the lost
runs one by one.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.stats import beta

from qsec.gains import load_design
from qsec.model.params import OBSERVER_VELOCITIES, Setup, paper_setup
from qsec.report.flight import _check_int, _quiet
from qsec.report.reproduce import MANIFEST_NAME, _csv_text, load_table
from qsec.report.sweeps import _sha256
from qsec.simulation import simulate
from qsec.simulation.realization import DRAWS

__all__ = ["startup_loss_table", "save_loss_table", "load_loss_table", "check_loss_slice",
           "lost_runs", "clopper_pearson", "loss_design", "LOSS_RATE_DESIGNS", "STARTUPS",
           "LOSS_TABLE_NAME", "LOSS_TABLE_COLUMNS"]

LOSS_RATE_DESIGNS = ("ours_lmi", "ours_yaw", "conventional_pdc")
"""The stored designs of the table: the figures' pair and the yaw-scheduled ``ours_yaw``."""

STARTUPS = tuple(sorted(OBSERVER_VELOCITIES, key=lambda v: v != "reference"))
"""Values of ``InitialParams.observer_velocity``: the default ``'reference'`` first."""

LOSS_TABLE_NAME = "startup_loss_rates"
"""Stem of the stored table in ``<data_dir>/reproduction/``."""

LOSS_TABLE_COLUMNS = ("design", "startup", "draws", "seed", "runs", "lost", "rate", "upper_95",
                      "lost_runs")
"""Columns of :func:`startup_loss_table`; ``lost_runs``: the lost run indices, space-separated."""

_CHUNK = 500                 # runs flown per simulate call (its per-step series: ~150 MB)


def clopper_pearson(lost: int, runs: int, level: float = 0.95) -> tuple[float, float]:
    """Exact two-sided interval of a binomial rate, ``lost`` of ``runs``.

    Parameters
    ----------
    lost, runs : int
        0 <= lost <= runs, runs >= 1.
    level : float
        Confidence level in (0, 1).

    Returns
    -------
    (float, float)
        Lower and upper bound (0 for the lower bound when nothing was lost).

    Examples
    --------
    >>> lo, hi = clopper_pearson(0, 40000)
    >>> lo, round(hi, 7)
    (0.0, 9.22e-05)
    """
    runs = _check_int(runs, "runs", 1)
    lost = _check_int(lost, "lost", 0)
    if lost > runs:
        raise ValueError(f"lost: must be <= runs ({runs}), got {lost}")
    if not (isinstance(level, (int, float)) and 0 < level < 1):
        raise ValueError(f"level: must be a number in (0, 1), got {level!r}")
    a = 1.0 - level
    lo = 0.0 if lost == 0 else float(beta.ppf(a / 2, lost, runs - lost + 1))
    hi = 1.0 if lost == runs else float(beta.ppf(1 - a / 2, lost + 1, runs - lost))
    return lo, hi


def loss_design(name: str, data_dir="data", setup: Setup | None = None):
    """Load the stored design ``name`` on its setup (``ours_yaw`` with its 64-rule yaw models).

    Parameters
    ----------
    name : str
        Stem of ``<data_dir>/gains/<name>.json``.
    data_dir : str or Path
    setup : Setup, optional
        Default :func:`qsec.paper_setup`.

    Returns
    -------
    ObserverBasedDesign

    Raises
    ------
    ValueError
        If there is no such stored design, or it does not load on that setup.

    Examples
    --------
    >>> loss_design("ours_yaw").model_setup.fuzzy.yaw_points is not None
    True
    """
    if not isinstance(name, str) or not name:
        raise ValueError(f"name: must be a stored design's name, got {name!r}")
    setup = paper_setup() if setup is None else setup
    if name == "ours_yaw":
        from qsec.design.yaw import YAW_POINTS
        setup = setup.with_changes(fuzzy__yaw_points=YAW_POINTS)
    path = Path(data_dir) / "gains" / name
    if not path.with_suffix(".json").exists():
        raise ValueError(f"name: no stored design {path}.json")
    return load_design(path, setup)


def _startup_setup(startup: str, setup: Setup | None) -> Setup:
    if startup not in STARTUPS:
        raise ValueError(f"startup: must be one of {STARTUPS}, got {startup!r}")
    setup = paper_setup() if setup is None else setup
    return setup.with_changes(initial__observer_velocity=startup)


def lost_runs(setup: Setup, design, runs: int, seed: int = 0, first_run: int = 0,
              chunk: int = _CHUNK, progress=None) -> np.ndarray:
    """Indices of the runs lost among runs ``first_run .. first_run + runs - 1``.

    Returns
    -------
    numpy.ndarray of int
        Sorted run indices (of the whole Monte Carlo of ``seed``).

    Examples
    --------
    >>> import qsec
    >>> s = qsec.paper_setup()
    >>> lost_runs(s, loss_design("ours_lmi"), runs=4, chunk=2).tolist()
    []
    """
    runs = _check_int(runs, "runs", 1)
    seed = _check_int(seed, "seed", 0)
    first_run = _check_int(first_run, "first_run", 0)
    chunk = _check_int(chunk, "chunk", 1)
    say = _quiet(progress)
    lost = []
    for first in range(first_run, first_run + runs, chunk):
        count = min(chunk, first_run + runs - first)
        res = simulate(setup, design, runs=count, seed=seed, first_run=first,
                       trajectories=False, series=False)
        lost.extend(first + int(r) for r in np.flatnonzero(res.diverged))
        say(f"[loss] runs {first}..{first + count - 1}: {len(lost)} lost so far")
    return np.array(lost, dtype=int)


def _row(design_name, startup, seed, runs, lost) -> dict:
    _, hi = clopper_pearson(len(lost), runs)
    return {"design": design_name, "startup": startup, "draws": DRAWS, "seed": seed,
            "runs": runs, "lost": len(lost), "rate": len(lost) / runs, "upper_95": hi,
            "lost_runs": " ".join(str(int(r)) for r in lost)}


def startup_loss_table(runs=40000, designs=LOSS_RATE_DESIGNS, startups=STARTUPS, seed: int = 0,
                       data_dir="data", setup: Setup | None = None, chunk: int = _CHUNK,
                       progress=None) -> pd.DataFrame:
    """Runs lost at the start-up: one row per design and start-up convention.

    Parameters
    ----------
    runs : int or dict
        Runs per row (runs 0 .. runs - 1 of ``seed``), or design name -> runs.
    designs : sequence of str
        Stored designs (``<data_dir>/gains``, loaded by :func:`loss_design`).
    startups : sequence of str
        Values of ``InitialParams.observer_velocity`` (:data:`STARTUPS`).
    seed : int
        Seed of the draws.
    data_dir : str or Path
    setup : Setup, optional
        The flown scenario before the start-up change; default :func:`qsec.paper_setup`.
    chunk : int
        Runs per simulate call (memory only).
    progress : callable or None

    Returns
    -------
    pandas.DataFrame
        Columns :data:`LOSS_TABLE_COLUMNS` (``upper_95``: exact 95 % upper bound of the rate).

    Raises
    ------
    ValueError
        For an unknown design or start-up, an empty selection, or runs < 1.

    Examples
    --------
    >>> t = startup_loss_table(runs=2, designs=["ours_lmi"], startups=["reference"])
    >>> t[["design", "startup", "runs", "lost"]].values.tolist()
    [['ours_lmi', 'reference', 2, 0]]
    """
    designs, startups = list(designs), list(startups)
    if not designs or not startups:
        raise ValueError("designs, startups: must name at least one design and one start-up")
    for startup in startups:
        _startup_setup(startup, setup)
    if isinstance(runs, dict):
        missing = [d for d in designs if d not in runs]
        if missing:
            raise ValueError(f"runs: no run count for {missing}")
        per_design = {d: _check_int(runs[d], f"runs[{d!r}]", 1) for d in designs}
    else:
        per_design = {d: _check_int(runs, "runs", 1) for d in designs}
    seed = _check_int(seed, "seed", 0)
    say = _quiet(progress)
    loaded = {name: loss_design(name, data_dir, setup) for name in designs}
    rows = []
    for name in designs:
        for startup in startups:
            say(f"[loss] {name}, start-up {startup!r}: {per_design[name]} runs of seed {seed}")
            lost = lost_runs(_startup_setup(startup, setup), loaded[name], per_design[name],
                             seed, 0, chunk, progress)
            rows.append(_row(name, startup, seed, per_design[name], lost))
    return pd.DataFrame(rows, columns=list(LOSS_TABLE_COLUMNS))


def save_loss_table(table: pd.DataFrame, data_dir="data", force: bool = False) -> Path:
    """Store the table in ``<data_dir>/reproduction/`` and add its sha256 to the manifest.

    Raises
    ------
    ValueError
        If the columns are not :data:`LOSS_TABLE_COLUMNS`, there is no manifest, or the file
        or its manifest entry exists and ``force`` is False.

    Examples
    --------
    >>> import tempfile, json, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp()); (d / "reproduction").mkdir()
    >>> _ = (d / "reproduction" / "manifest.json").write_text(json.dumps({"tables": {}}))
    >>> t = pd.DataFrame([_row("ours_lmi", "reference", 0, 10, [])])
    >>> save_loss_table(t, d).name
    'startup_loss_rates.csv'
    >>> load_loss_table(d)["lost"].tolist()
    [0]
    """
    if not isinstance(table, pd.DataFrame) or list(table.columns) != list(LOSS_TABLE_COLUMNS):
        raise ValueError(f"table: must be a DataFrame with columns {LOSS_TABLE_COLUMNS}")
    rep_dir = Path(data_dir) / "reproduction"
    manifest_path = rep_dir / MANIFEST_NAME
    if not manifest_path.exists():
        raise ValueError(f"data_dir: no {manifest_path}")
    file = f"{LOSS_TABLE_NAME}.csv"
    path = rep_dir / file
    manifest = json.loads(manifest_path.read_text())
    if not force and (path.exists() or file in manifest.get("tables", {})):
        raise ValueError(f"force: {path} (or its manifest entry) exists; pass force=True to "
                         "replace it")
    path.write_text(_csv_text(table))
    manifest.setdefault("tables", {})[file] = _sha256(path)
    manifest_path.write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n")
    return path


def load_loss_table(data_dir="data") -> pd.DataFrame:
    """The stored loss-rate table, its sha256 checked against the manifest.

    Raises
    ------
    ValueError
        If the manifest does not list the table or its sha256 differs from the manifest's.

    Examples
    --------
    >>> t = load_loss_table()
    >>> t.columns.tolist() == list(LOSS_TABLE_COLUMNS), bool(t.lost.ge(0).all())
    (True, True)
    """
    load_table(LOSS_TABLE_NAME, data_dir)            # checks the sha256 against the manifest
    # read again with the lost runs as text ("2112" must not become 2112.0 beside empty cells)
    path = Path(data_dir) / "reproduction" / f"{LOSS_TABLE_NAME}.csv"
    return pd.read_csv(path, dtype={"lost_runs": str}, keep_default_na=False)


def _indices(text) -> list:
    return [int(r) for r in str(text).split()] if isinstance(text, str) and text else []


def check_loss_slice(table: pd.DataFrame, runs: int = 1000, first_run: int = 0, data_dir="data",
                     setup: Setup | None = None, progress=None) -> pd.DataFrame:
    """Re-fly a slice of the runs of every row of a table and compare the lost runs one by one.

    Parameters
    ----------
    table : pandas.DataFrame
        A table of :func:`startup_loss_table` (e.g. :func:`load_loss_table`), or some of its rows.
    runs, first_run : int
        The slice re-flown; it must lie inside every row's runs.
    data_dir : str or Path
    setup : Setup, optional
        As given to :func:`startup_loss_table` (default :func:`qsec.paper_setup`).
    progress : callable or None

    Returns
    -------
    pandas.DataFrame
        design, startup, first_run, runs, lost_stored, lost_now, agrees (same run indices).

    Raises
    ------
    ValueError
        If the slice is empty or leaves a row's runs, the table lacks the columns, or it was
        drawn with another generator than the package's.

    Examples
    --------
    >>> t = startup_loss_table(runs=3, designs=["ours_lmi"], startups=["printed"])
    >>> check_loss_slice(t, runs=2)["agrees"].tolist()
    [True]
    """
    if not isinstance(table, pd.DataFrame) or not set(LOSS_TABLE_COLUMNS) <= set(table.columns):
        raise ValueError(f"table: must have the columns {LOSS_TABLE_COLUMNS}")
    runs = _check_int(runs, "runs", 1)
    first_run = _check_int(first_run, "first_run", 0)
    if first_run + runs > int(table["runs"].min()):
        raise ValueError(f"runs: first_run + runs must be <= the smallest row's runs "
                         f"({int(table['runs'].min())}), got {first_run} + {runs}")
    if set(table["draws"]) != {DRAWS}:
        raise ValueError(f"table: drawn with {sorted(set(table['draws']))}, the package draws "
                         f"{DRAWS!r}")
    loaded, out = {}, []
    for row in table.itertuples():
        if row.design not in loaded:
            loaded[row.design] = loss_design(row.design, data_dir, setup)
        stored = [r for r in _indices(row.lost_runs) if first_run <= r < first_run + runs]
        now = lost_runs(_startup_setup(row.startup, setup), loaded[row.design], runs,
                        int(row.seed), first_run, progress=progress).tolist()
        out.append({"design": row.design, "startup": row.startup, "first_run": first_run,
                    "runs": runs,
                    "lost_stored": len(stored), "lost_now": len(now), "agrees": stored == now})
    return pd.DataFrame(out)
