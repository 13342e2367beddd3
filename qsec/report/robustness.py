"""Does a design survive a plant that differs from its model? Mass x inertia x delay maps.

:func:`robustness_runs` flies the stored designs, with their own models (the paper's setup:
m = 2 kg, J = (1.25, 1.25, 2.2)), on plants whose mass and moments of inertia are scaled by
factors, with the delay probability of both links at the printed 0.05 and at 0.2 (one
:func:`qsec.sweep` per design, common random numbers: the point (1, 1, 0.05) is the paper's
Monte Carlo). :func:`robustness_map` reduces the runs to a loss rate and a median tracking
RMS per point; :func:`stops_flying` names the factors at which a design loses no run.
The stored table ``data/design/robustness_map.csv`` is written only by
``python -m qsec.report.robustness --force``; ``notebooks/10_robustness.ipynb`` loads it and
recomputes its first runs (:func:`recheck_robustness`).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from qsec.gains import load_design
from qsec.model.params import Setup, paper_setup

__all__ = ["MASS_FACTORS", "INERTIA_FACTORS", "DELAY_PROBABILITIES", "ROBUSTNESS_DESIGNS",
           "ROBUSTNESS_RUNS", "ROBUSTNESS_SEED", "ROBUSTNESS_TABLE", "robustness_points",
           "robustness_runs", "robustness_map", "robustness_pivots", "stops_flying",
           "regenerate_robustness", "load_robustness_table", "recheck_robustness",
           "stored_robustness_is_current", "paper_point_check", "robustness_figure"]

MASS_FACTORS = (0.8, 0.9, 1.0, 1.1, 1.2)
"""Plant mass / model mass (the model's is the paper's 2 kg)."""
INERTIA_FACTORS = (0.8, 0.9, 1.0, 1.1, 1.2)
"""Plant moments of inertia / model moments (all three scaled together)."""
DELAY_PROBABILITIES = (0.05, 0.2)
"""Delay probability of both links (delta-bar = beta-bar; the paper prints 0.05)."""
# the figures' pair: the point (1, 1, 0.05) of the map is Section V's Monte Carlo
ROBUSTNESS_DESIGNS = ("ours_lmi", "conventional_pdc")
ROBUSTNESS_RUNS = 100
ROBUSTNESS_SEED = 0
ROBUSTNESS_TABLE = Path("data") / "design" / "robustness_map.csv"
"""Stored per-run table of :func:`robustness_runs` (sealed manifest beside it)."""

RUN_COLUMNS = ("design", "mass_factor", "inertia_factor", "delay_probability", "point", "run",
               "diverged", "divergence_step", "MISE_T", "MISE_O", "tracking_rms")
"""Columns of a :func:`robustness_runs` table."""


def _floats(values, name: str, what: str = "numbers") -> tuple:
    """``values`` as a non-empty tuple of floats, refused naming ``name``."""
    try:
        out = tuple(float(v) for v in values)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: must be a sequence of {what}, got {values!r}") from None
    if not out:
        raise ValueError(f"{name}: needs at least one value")
    return out


def _factors(values, name: str) -> tuple:
    """``values`` as factors: finite and > 0."""
    out = _floats(values, name)
    if not all(np.isfinite(v) and v > 0 for v in out):
        raise ValueError(f"{name}: factors must be finite and > 0, got {out}")
    return out


def robustness_points(setup: Setup, mass_factors=MASS_FACTORS, inertia_factors=INERTIA_FACTORS,
                      delays=DELAY_PROBABILITIES) -> tuple[list, list]:
    """The listed grid of a robustness map: delay, then mass, then inertia (fastest).

    Parameters
    ----------
    setup : Setup
        The model setup; the plant's mass and inertia are its values times the factors.
    mass_factors, inertia_factors : sequence of float
        Factors > 0.
    delays : sequence of float
        Delay probability of both links, in [0, 1].

    Returns
    -------
    (list of dict, list of dict)
        The :meth:`Setup.with_changes` points (for :func:`qsec.sweep`) and, per point, its
        ``mass_factor``, ``inertia_factor``, ``delay_probability``.

    Raises
    ------
    ValueError
        Naming the argument, for an empty list, a factor <= 0 or a probability outside [0, 1].
    """
    mass_factors = _factors(mass_factors, "mass_factors")
    inertia_factors = _factors(inertia_factors, "inertia_factors")
    delays = _floats(delays, "delays", "probabilities")
    m, J = setup.quadrotor.mass, np.asarray(setup.quadrotor.inertia)
    changes, labels = [], []
    for p in delays:
        for fm in mass_factors:
            for fj in inertia_factors:
                changes.append({"quadrotor__mass": m * fm,
                                "quadrotor__inertia": tuple(float(v) for v in J * fj),
                                "network__downlink_delay_probability": p,
                                "network__uplink_delay_probability": p})
                labels.append({"mass_factor": fm, "inertia_factor": fj, "delay_probability": p})
    return changes, labels


def robustness_runs(designs=ROBUSTNESS_DESIGNS, mass_factors=MASS_FACTORS,
                    inertia_factors=INERTIA_FACTORS, delays=DELAY_PROBABILITIES,
                    runs: int = ROBUSTNESS_RUNS, seed: int = ROBUSTNESS_SEED,
                    gains_dir="data/gains", steps: int | None = None, client=None,
                    progress=None):
    """Fly stored designs, with their own models, on plants of scaled mass and inertia.

    Parameters
    ----------
    designs : sequence of str
        Names of designs in ``gains_dir``, loaded for the paper's setup (their model setup).
    mass_factors, inertia_factors, delays
        The grid (see :func:`robustness_points`).
    runs, seed : int
        Monte Carlo runs per point and root seed; run r of every point is run r of
        ``qsec.simulate(..., seed=seed)``.
    gains_dir : str or Path
    steps, client, progress
        As in :func:`qsec.sweep`.

    Returns
    -------
    pandas.DataFrame
        :data:`RUN_COLUMNS`, one row per design, point and run; ``tracking_rms`` is
        sqrt(MISE_T / samples), the RMS of |X - X_r| over the flight (NaN for a lost run).
    """
    import pandas as pd  # lazy: ``import qsec`` stays free of pandas
    from qsec.report.sweeps import sweep
    setup = paper_setup()
    changes, labels = robustness_points(setup, mass_factors, inertia_factors, delays)
    samples = (setup.horizon.steps if steps is None else int(steps)) + 1
    frames = []
    for name in designs:
        design = load_design(Path(gains_dir) / name, setup)
        table = sweep(setup, design, changes, runs, seed, client=client, steps=steps,
                      common_random_numbers=True, progress=progress)
        lab = pd.DataFrame(labels).iloc[table.point.to_numpy()].reset_index(drop=True)
        out = pd.concat([table[["design"]], lab, table[["point", "run", "diverged",
                                                        "divergence_step", "MISE_T",
                                                        "MISE_O"]]], axis=1)
        out["tracking_rms"] = np.sqrt(out.MISE_T / samples)
        frames.append(out)
    return pd.concat(frames, ignore_index=True)[list(RUN_COLUMNS)]


def _sig(value: float, digits: int) -> float:
    return float(f"{value:.{digits}g}") if np.isfinite(value) else float("nan")


def robustness_map(table, digits: int = 3):
    """Loss rate and median tracking RMS per design and point.

    Parameters
    ----------
    table : pandas.DataFrame
        A :func:`robustness_runs` table.
    digits : int
        Significant digits of the median (so printed numbers do not move with BLAS).

    Returns
    -------
    pandas.DataFrame
        One row per (design, delay_probability, mass_factor, inertia_factor): ``runs``,
        ``lost``, ``loss_rate`` and ``median_tracking_rms`` (over the runs not lost; NaN when
        all were).
    """
    keys = ["design", "delay_probability", "mass_factor", "inertia_factor"]
    grouped = table.groupby(keys, sort=False)
    out = grouped.agg(runs=("run", "size"), lost=("diverged", "sum")).reset_index()
    out["lost"] = out["lost"].astype(int)
    out["loss_rate"] = out.lost / out.runs
    med = grouped.tracking_rms.median()          # pandas skips the NaN of lost runs
    out["median_tracking_rms"] = [_sig(v, digits) for v in med.to_numpy()]
    return out


def robustness_pivots(summary, value: str = "loss_rate") -> dict:
    """Per (design, delay probability): ``value`` as a table, rows mass factor, columns inertia.

    Parameters
    ----------
    summary : pandas.DataFrame
        A :func:`robustness_map` table.
    value : {'loss_rate', 'lost', 'median_tracking_rms'}

    Returns
    -------
    dict
        ``{(design, delay): DataFrame}``.
    """
    if value not in ("loss_rate", "lost", "median_tracking_rms"):
        raise ValueError(f"value: must be 'loss_rate', 'lost' or 'median_tracking_rms', got "
                         f"{value!r}")
    out = {}
    for (design, delay), group in summary.groupby(["design", "delay_probability"], sort=False):
        out[(design, float(delay))] = group.pivot(index="mass_factor", columns="inertia_factor",
                                                  values=value)
    return out


def stops_flying(summary):
    """Where each design flies: per design and delay, the factors at which no run is lost.

    Parameters
    ----------
    summary : pandas.DataFrame
        A :func:`robustness_map` table.

    Returns
    -------
    pandas.DataFrame
        One row per (design, delay_probability): ``points_without_loss`` (of ``points``),
        ``inertia_without_loss`` (the inertia factors at which no run is lost at any mass
        factor), ``mass_without_loss_at_model_inertia`` (the mass factors at which no run is
        lost with inertia factor 1) and ``max_loss_rate``; factor lists as text, '-' if empty.
    """
    import pandas as pd  # lazy

    def listed(values):
        return ", ".join(f"{v:g}" for v in sorted(values)) or "-"

    rows = []
    for (design, delay), group in summary.groupby(["design", "delay_probability"], sort=False):
        clean_j = [fj for fj, g in group.groupby("inertia_factor") if (g.lost == 0).all()]
        at_one = group[group.inertia_factor == 1.0]
        rows.append({"design": design, "delay_probability": float(delay),
                     "points": int(len(group)),
                     "points_without_loss": int((group.lost == 0).sum()),
                     "inertia_without_loss": listed(clean_j),
                     "mass_without_loss_at_model_inertia": listed(
                         at_one[at_one.lost == 0].mass_factor),
                     "max_loss_rate": float(group.loss_rate.max())})
    return pd.DataFrame(rows)


def _manifest(gains_dir) -> dict:
    from qsec.report.sweeps import _design_hashes
    setup = paper_setup()
    return {"mass_factors": list(MASS_FACTORS), "inertia_factors": list(INERTIA_FACTORS),
            "delay_probabilities": list(DELAY_PROBABILITIES), "runs": ROBUSTNESS_RUNS,
            "seed": ROBUSTNESS_SEED, "designs": list(ROBUSTNESS_DESIGNS),
            "design_npz_sha256": _design_hashes(ROBUSTNESS_DESIGNS, gains_dir),
            "setup_hash": setup.hash(), "steps": setup.horizon.steps,
            "common_random_numbers": True, "model": "each design's own (the paper setup)",
            "generated_by": "python -m qsec.report.robustness --force "
                            "(qsec.report.robustness.regenerate_robustness)"}


def regenerate_robustness(path=ROBUSTNESS_TABLE, gains_dir="data/gains", force: bool = False,
                          client=None, progress=None) -> Path:
    """Recompute the stored robustness table and its manifest (10,000 runs; minutes).

    Parameters
    ----------
    path : str or Path
        The csv (default :data:`ROBUSTNESS_TABLE`); its manifest is ``path`` with ``.json``.
    gains_dir : str or Path
    force : bool
        Required to write over an existing table (the stored reference data).
    client, progress
        As in :func:`qsec.sweep`.

    Returns
    -------
    Path
        The manifest written.

    Raises
    ------
    ValueError
        ``force``: when ``path`` exists and ``force`` is False (nothing is computed).
    """
    from qsec.report.sweeps import refuse_existing, save_sweep_table
    path = refuse_existing(path, force)
    table = robustness_runs(gains_dir=gains_dir, client=client, progress=progress)
    return save_sweep_table(table, path, _manifest(gains_dir))


def load_robustness_table(path=ROBUSTNESS_TABLE):
    """The stored table and its manifest, checked (:func:`qsec.report.sweeps.load_sweep_table`)."""
    from qsec.report.sweeps import load_sweep_table
    return load_sweep_table(path)


def stored_robustness_is_current(manifest: dict, gains_dir="data/gains") -> bool:
    """Whether a stored table was made with today's designs, grid and setup."""
    expected = _manifest(gains_dir)
    keys = ("mass_factors", "inertia_factors", "delay_probabilities", "designs",
            "design_npz_sha256", "setup_hash", "steps", "seed")
    return all(json.loads(json.dumps(manifest.get(k))) == json.loads(json.dumps(expected[k]))
               for k in keys)


def recheck_robustness(table, runs: int = 10, gains_dir="data/gains", rtol: float = 1e-9):
    """Recompute runs 0..runs-1 of every point and design of a stored table, and compare.

    With common random numbers run r of every point is run r of ``SeedSequence(seed)``, so
    the fresh rows must equal the stored ones with ``run < runs``; ``rtol`` allows for
    another libm.

    Returns
    -------
    (pandas.DataFrame, dict)
        The fresh :func:`robustness_runs` table and the verdict: ``runs``, ``rows``,
        ``max_relative_difference`` (MISE_T, MISE_O), ``same_divergence``, ``agrees``.
    """
    from qsec.report.sweeps import _first_runs_verdict
    designs = list(dict.fromkeys(table.design))
    fresh = robustness_runs(designs=designs, runs=runs, gains_dir=gains_dir)
    return fresh, _first_runs_verdict(table, fresh, runs, ["MISE_T", "MISE_O"], rtol)


def paper_point_check(table, data_dir="data", rtol: float = 1e-6) -> dict:
    """The matched point (mass and inertia factor 1, delay 0.05) against the stored Monte Carlo.

    That point is the paper's scenario, runs 0..N-1 of seed 0: its MISE_T must be that of
    ``data/reproduction/monte_carlo_runs.csv`` (10 stored digits, hence ``rtol``), the
    roles given by :data:`qsec.report.flight.FIGURE_DESIGNS`.

    Returns
    -------
    dict
        Per design: ``runs`` compared, ``same_divergence`` and ``agrees``.

    Raises
    ------
    ValueError
        If the stored Monte Carlo was made with another seed than the map's.
    """
    from qsec.report import reproduce
    _, manifest = reproduce._manifest(data_dir)
    if manifest.get("seed") != ROBUSTNESS_SEED:
        raise ValueError(f"data_dir: the stored Monte Carlo has seed {manifest.get('seed')}, the "
                         f"map uses {ROBUSTNESS_SEED}")
    stored = reproduce.load_table("monte_carlo_runs", data_dir)
    from qsec.report.flight import FIGURE_DESIGNS
    roles = dict(zip(FIGURE_DESIGNS, ("security", "conventional")))
    here = table[(table.mass_factor == 1.0) & (table.inertia_factor == 1.0)
                 & (table.delay_probability == 0.05)]
    out = {}
    for design, group in here.groupby("design", sort=False):
        ref = stored[stored.role == roles[design]].sort_values("run")
        runs = min(len(ref), len(group))
        a = group.sort_values("run").head(runs)
        b = ref.head(runs)
        same_div = bool(np.array_equal(a.diverged.to_numpy(bool), b.diverged.to_numpy(bool)))
        ok = ~a.diverged.to_numpy(bool)
        close = bool(np.allclose(a.MISE_T.to_numpy(float)[ok], b.MISE_T.to_numpy(float)[ok],
                                 rtol=rtol, atol=0))
        out[design] = {"runs": int(runs), "same_divergence": same_div,
                       "agrees": same_div and close}
    return out


def robustness_figure(summary):
    """Loss-rate maps with the median tracking RMS: a panel per design and delay probability.

    Returns
    -------
    matplotlib.figure.Figure
        Rows mass factor, columns inertia factor; colour the loss rate, text the median RMS.
    """
    from matplotlib.figure import Figure  # lazy; no pyplot: the notebook shows the value once

    from qsec.report._plotting import _set_font
    loss = robustness_pivots(summary, "loss_rate")
    rms = robustness_pivots(summary, "median_tracking_rms")
    keys = list(loss)
    designs = list(dict.fromkeys(k[0] for k in keys))
    delays = list(dict.fromkeys(k[1] for k in keys))
    fig = Figure(figsize=(4.2 * len(delays), 3.6 * len(designs)), layout="constrained")
    axes = fig.subplots(len(designs), len(delays), squeeze=False)
    image = None
    for i, design in enumerate(designs):
        for j, delay in enumerate(delays):
            ax = axes[i, j]
            lr, rm = loss[(design, delay)], rms[(design, delay)]
            image = ax.imshow(lr.to_numpy(float), vmin=0, vmax=1, cmap="Reds", origin="lower")
            for a, fm in enumerate(lr.index):
                for b, fj in enumerate(lr.columns):
                    v = rm.loc[fm, fj]
                    ax.text(b, a, "lost" if not np.isfinite(v) else f"{v:.3g}", ha="center",
                            va="center",
                            color="white" if lr.loc[fm, fj] > 0.6 else "black")
            ax.set_xticks(range(len(lr.columns)), [f"{v:g}" for v in lr.columns])
            ax.set_yticks(range(len(lr.index)), [f"{v:g}" for v in lr.index])
            ax.set_xlabel("inertia factor J/J_model")
            ax.set_ylabel("mass factor m/m_model")
            ax.set_title(f"{design}, delay p = {delay:g} (both links)")
    fig.colorbar(image, ax=axes, label="loss rate (text: median tracking RMS)", shrink=0.8)
    return _set_font(fig)   # the paper figures' font (qsec.report._plotting.PAPER_FONTSIZE)


def main(argv=None) -> int:
    """``python -m qsec.report.robustness --force``: regenerate the stored table."""
    from qsec.report.sweeps import _regenerate_cli, _regeneration_parser
    args = _regeneration_parser("robustness", ROBUSTNESS_TABLE,
                                " (10,000 runs) and its manifest").parse_args(argv)
    return _regenerate_cli("robustness", args.out, lambda: regenerate_robustness(
        args.out, args.gains_dir, force=args.force, progress=None))


if __name__ == "__main__":
    raise SystemExit(main())
