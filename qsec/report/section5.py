"""Section V in numbers: the two designs flown on the paper's scenario, the tables behind
Figs. 3-13, a Monte Carlo of both designs and the generic claims set against it.

The steps the notebooks 04-08 and :func:`qsec.report.reproduce.reproduce` call:
:func:`load_designs` (the stored pair :data:`FIGURE_DESIGNS`, or loudly the stand-ins) and
:func:`fly_section5` (both on the *same* seeded realization), from :mod:`qsec.report.flight`;
:func:`flight_tables`, the numbers behind Figs. 3-13 of that flight, here; :func:`monte_carlo`,
:func:`monte_carlo_tables` and :func:`claims_table`, from :mod:`qsec.report.montecarlo`. This
module re-exports all of them; nothing here writes files (that is :mod:`qsec.report.reproduce`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from qsec.model.quadrotor import INPUT_NAMES, STATE_NAMES
from qsec.report.flight import (DESIGN_FILES, FIGURE_DESIGNS, LEGEND_LABELS, PAPER_MISE_RATIO,
                                SETTLING_TIME_S, Section5Flight, _check_int, _window,
                                fly_section5, legend_label, load_designs)
from qsec.report.metric_figures import METRIC_COLUMNS, metric_curves
from qsec.report.montecarlo import (RUN_STATISTICS, MonteCarlo, _stride, claims_table,
                                    claims_view, flight_monte_carlo, monte_carlo,
                                    monte_carlo_tables, run_statistics)

__all__ = ["load_designs", "fly_section5", "Section5Flight", "flight_tables", "monte_carlo",
           "MonteCarlo", "monte_carlo_tables", "run_statistics", "claims_table", "significant",
           "DESIGN_FILES", "FIGURE_DESIGNS", "LEGEND_LABELS", "legend_label", "SETTLING_TIME_S",
           "PAPER_MISE_RATIO", "RUN_STATISTICS", "flight_monte_carlo", "claims_view",
           "default_data_dir", "signal_samples"]


def _final_metrics(results: dict, designs: dict, t_settle: float) -> pd.DataFrame:
    rows = []
    for role, res in results.items():
        curves = metric_curves(res, 0)
        row = {"role": role, "design": designs[role][0].name}
        for col in METRIC_COLUMNS:
            row[f"final_{col}"] = curves[col].iloc[-1]
        at = np.flatnonzero(_window(res.t, t_settle))
        row[f"MISE_T_at_{t_settle:g}s"] = curves["MISE_T"].iloc[at[0]] if at.size else np.nan
        row[f"MISE_T_increase_after_{t_settle:g}s"] = (
            curves["MISE_T"].iloc[-1] - curves["MISE_T"].iloc[at[0]] if at.size else np.nan)
        rows.append(row)
    return pd.DataFrame(rows)


def _comparison(final: pd.DataFrame) -> pd.DataFrame:
    sec = final.set_index("role").loc["security"]
    conv = final.set_index("role").loc["conventional"]
    rows = []
    for col in ("MISE_T", "MITSE_T", "MISE_O", "MITSE_O"):
        ours, theirs = sec[f"final_{col}"], conv[f"final_{col}"]
        rows.append({"quantity": f"final_{col}", "security": ours, "conventional": theirs,
                     "ratio_conventional_over_security": theirs / ours if ours > 0 else np.nan,
                     "paper_ratio": PAPER_MISE_RATIO if col == "MISE_T" else np.nan})
    return pd.DataFrame(rows)


def _max_abs(values: np.ndarray, window) -> float:
    """Largest |value| over ``window`` (NaN for an empty window)."""
    return np.max(np.abs(values[window])) if values[window].size else np.nan


def _rms(values: np.ndarray, window) -> float:
    """RMS over ``window`` (NaN for an empty window)."""
    return np.sqrt(np.mean(values[window]**2)) if values[window].size else np.nan


def _errors(frames: dict, t_settle: float) -> pd.DataFrame:
    rows = []
    for role, df in frames.items():
        late = _window(df["t"].to_numpy(), t_settle)
        for name in STATE_NAMES:
            row = {"role": role, "state": name}
            for kind, other in (("tracking", f"{name}_ref"), ("estimation", f"{name}_hat")):
                e = (df[name] - df[other]).to_numpy()
                row.update({f"max_abs_{kind}_error": np.max(np.abs(e)),
                            f"max_abs_{kind}_error_after_settling": _max_abs(e, late),
                            f"rms_{kind}_error_after_settling": _rms(e, late)})
            rows.append(row)
    out = pd.DataFrame(rows)
    out.insert(2, "settling_time_s", t_settle)
    return out


def _attack_estimation(df: pd.DataFrame, t_settle: float) -> pd.DataFrame:
    # like with like: the error RMS after settling is set against the signal RMS over the
    # same window, which is the error RMS of the estimate "zero" (no estimation at all)
    t = df["t"].to_numpy()[:-1]
    late = _window(t, t_settle)
    rows = []
    for name in ("f_s", "f_a1", "f_a2", "f_a3", "f_a4"):
        true = df[name].to_numpy()[:-1]
        err = true - df[f"{name}_hat"].to_numpy()[:-1]
        rms_late, signal_late = _rms(err, late), _rms(true, late)
        rows.append({"signal": name, "rms_signal": np.sqrt(np.mean(true**2)),
                     "max_abs_error": np.max(np.abs(err)), "rms_error": np.sqrt(np.mean(err**2)),
                     "settling_time_s": t_settle,
                     "max_abs_error_after_settling": _max_abs(err, late),
                     "rms_error_after_settling": rms_late,
                     "rms_signal_after_settling": signal_late,
                     "error_over_signal_rms_after_settling": (rms_late / signal_late
                                                              if signal_late > 0 else np.nan),
                     "worse_than_estimating_zero": bool(rms_late > signal_late)})
    return pd.DataFrame(rows)


def _control_inputs(frames: dict) -> pd.DataFrame:
    rows = []
    for role, df in frames.items():
        for name in INPUT_NAMES:
            u = df[name].to_numpy()[:-1]
            rows.append({"role": role, "input": name, "min": u.min(), "max": u.max(),
                         "mean": u.mean(), "std": u.std()})
    return pd.DataFrame(rows)


def _network(df: pd.DataFrame, seed: int) -> pd.DataFrame:
    rows = []
    for channel, on, tau in (("downlink (5): delta, tau_1", "delta", "tau1"),
                             ("uplink (4): beta, tau_2", "beta", "tau2")):
        flags = df[on].to_numpy()[:-1] > 0.5
        delay = df[tau].to_numpy()[:-1]
        rows.append({"channel": channel, "seed": seed, "samples": flags.size,
                     "delayed_samples": int(flags.sum()),
                     # Fig. 10: a sample is delayed only when its delay is positive (tau may be 0)
                     "delayed_samples_tau_positive": int((flags & (delay > 0)).sum()),
                     "delayed_fraction": flags.mean(),
                     "mean_delay_when_delayed": delay[flags].mean() if flags.any() else np.nan,
                     "max_delay": int(delay[flags].max()) if flags.any() else 0})
    return pd.DataFrame(rows)


def _metric_curves_table(results: dict) -> pd.DataFrame:
    parts = []
    for role, res in results.items():
        part = _stride(metric_curves(res, 0)).copy()
        part.insert(0, "role", role)
        parts.append(part)
    return pd.concat(parts, ignore_index=True)


def flight_tables(flight: Section5Flight) -> dict:
    """The numbers behind Figs. 3-13 of one flight, as DataFrames.

    Parameters
    ----------
    flight : Section5Flight

    Returns
    -------
    dict
        ``designs``, ``final_metrics``, ``comparison`` (Figs. 11-12), ``errors`` (Figs. 4-8),
        ``attack_estimation`` (Fig. 3), ``control_inputs`` (Fig. 9), ``network`` (Fig. 10),
        ``metric_curves`` (Figs. 11-13, every 10th sample): name -> DataFrame.
    """
    frames = {role: flight.frame(role) for role in flight.results}
    final = _final_metrics(flight.results, flight.designs, SETTLING_TIME_S)
    return {
        "designs": pd.DataFrame([{"role": role, "design": d.name, "status": d.status,
                                  "attack_states": d.attack_states, "rules_K": d.K1.shape[0],
                                  "rules_L": d.L.shape[0], "label": d.label, **prov}
                                 for role, (d, prov) in flight.designs.items()]),
        "final_metrics": final,
        "comparison": _comparison(final),
        "errors": _errors(frames, SETTLING_TIME_S),
        "attack_estimation": _attack_estimation(frames["security"], SETTLING_TIME_S),
        "control_inputs": _control_inputs(frames),
        "network": _network(frames["security"], flight.seed),
        "metric_curves": _metric_curves_table(flight.results),
    }


def significant(frame: pd.DataFrame, digits: int = 3) -> pd.DataFrame:
    """A copy with every float rounded to ``digits`` significant digits, for printing.

    Printed numbers then do not move with BLAS builds, so nbval can compare them.

    Parameters
    ----------
    frame : pandas.DataFrame
    digits : int

    Returns
    -------
    pandas.DataFrame

    Examples
    --------
    >>> import pandas as pd
    >>> significant(pd.DataFrame({"x": [1234.5678, 0.000123456]}), 3)["x"].tolist()
    [1230.0, 0.000123]
    """
    digits = _check_int(digits, "digits", 1)
    out = frame.copy()
    for col in out.columns:
        if pd.api.types.is_float_dtype(out[col]):
            out[col] = [float(f"{v:.{digits}g}") if np.isfinite(v) else v for v in out[col]]
    return out


def default_data_dir() -> Path:
    """``data/`` of the repository seen from the working directory (root or ``notebooks/``).

    Returns
    -------
    Path
        ``./data`` if it holds ``gains/``, else ``../data``.
    """
    here = Path.cwd() / "data"
    return here if (here / "gains").exists() else Path.cwd().parent / "data"


def signal_samples(flight: Section5Flight, columns, times, role: str = "security") -> pd.DataFrame:
    """Samples of run-0 columns (e.g. the attack signals) at given instants.

    Parameters
    ----------
    flight : Section5Flight
    columns : sequence of str
        Columns of :meth:`SimulationResult.to_pandas` (``f_a1``, ``f_s``, ``x_ref`` ...).
    times : sequence of float
        Instants in seconds, each taken at the sample k = round(t / h).
    role : str

    Returns
    -------
    pandas.DataFrame
        Columns ``t``, ``k`` and ``columns``.
    """
    frame = flight.frame(role)
    k = np.array([int(round(t / flight.setup.h)) for t in times])
    if k.min() < 0 or k.max() >= len(frame):
        raise ValueError(f"times: must lie in [0, {(len(frame) - 1) * flight.setup.h:g}] s")
    out = frame.iloc[k][list(columns)].reset_index(drop=True)
    out.insert(0, "k", k)
    out.insert(0, "t", np.asarray(times, dtype=float))
    return out
