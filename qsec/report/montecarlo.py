"""Section V over many realizations: per-run statistics, a Monte Carlo of both designs and
the generic claims of the paper set against it.

:func:`monte_carlo` flies both designs of a flight over ``runs`` realizations of its seed (run 0
is the flight's), keeping per run the final MISE/MITSE and :func:`run_statistics`, with the
5-95 % bands of the MISE/MITSE curves; :func:`monte_carlo_tables` is its stored form.
:func:`claims_table` sets every generic claim of Section V beside the seed-0 number and the
Monte Carlo band. Every public name is re-exported by :mod:`qsec.report.section5`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from qsec.model.quadrotor import STATE_NAMES
from qsec.report.flight import (_CURVE_STRIDE, SETTLING_TIME_S, Section5Flight, _check_int,
                                _quiet, _realization, _window)
from qsec.report.metric_figures import metric_bands
from qsec.simulation import SimulationResult, simulate

__all__ = ["monte_carlo", "MonteCarlo", "monte_carlo_tables", "run_statistics", "claims_table",
           "flight_monte_carlo", "claims_view", "RUN_STATISTICS"]

_MC_CHUNK = 50              # runs simulated together with trajectories (about 170 MB a chunk)


_POSITIONS = [STATE_NAMES.index(n) for n in ("x", "y", "z")]
_FINAL_COLUMNS = ["run", "diverged", "divergence_step", "MISE_T", "MITSE_T", "MISE_O", "MITSE_O",
                  "MISE_a", "MITSE_a"]
_ATTACK_STATISTICS = ("rms_f_a1_after_settling", "rms_error_f_a1_after_settling",
                      "max_abs_error_f_a1_after_settling", "rms_f_s_after_settling",
                      "rms_error_f_s_after_settling",
                      "max_rms_error_torque_attacks_after_settling")
_SPREAD = {"mean": np.mean, "p05": lambda v: np.percentile(v, 5), "median": np.median,
           "p95": lambda v: np.percentile(v, 95), "max": np.max}

RUN_STATISTICS = {
    "max_position_tracking_error_after_settling":
        "largest |X - X_r| over x, y, z for t >= 10 s (m)",
    "max_axis_rms_position_tracking_error_after_settling":
        "largest over x, y, z of the RMS of X - X_r for t >= 10 s (m)",
    "max_z_above_reference": "largest z - z_r over the flight (m)",
    "max_position_estimation_error_after_settling":
        "largest |X - X-hat| over x, y, z for t >= 10 s (m)",
    "max_axis_rms_position_estimation_error_after_settling":
        "largest over x, y, z of the RMS of X - X-hat for t >= 10 s (m)",
    "thrust_min": "smallest F(kh) (N)", "thrust_max": "largest F(kh) (N)",
    "thrust_mean": "mean F(kh) (N)", "max_abs_torque": "largest |tau| over the three torques (N m)",
    "downlink_delayed_fraction": "share of samples with delta = 1",
    "uplink_delayed_fraction": "share of samples with beta = 1",
    "MISE_T_at_settling": "MISE_T at t = 10 s",
    "rms_f_a1_after_settling": "RMS of f_a,1 for t >= 10 s (N)",
    "rms_error_f_a1_after_settling": "RMS of f_a,1 - f-hat_a,1 for t >= 10 s (N)",
    "max_abs_error_f_a1_after_settling": "largest |f_a,1 - f-hat_a,1| for t >= 10 s (N)",
    "rms_f_s_after_settling": "RMS of f_s for t >= 10 s",
    "rms_error_f_s_after_settling": "RMS of f_s - f-hat_s for t >= 10 s",
    "max_rms_error_torque_attacks_after_settling":
        "largest over f_a,2..4 of the RMS estimation error for t >= 10 s (N m)",
}
"""Columns of :func:`run_statistics` -> what they measure (t >= 10 s: after settling)."""


def run_statistics(result: SimulationResult, t_settle: float = SETTLING_TIME_S) -> pd.DataFrame:
    """Per-run statistics behind the generic claims of Section V (Figs. 3-10).

    Parameters
    ----------
    result : SimulationResult
        Any number of runs, with trajectories and their realization.
    t_settle : float
        Start of the 'after the transient' window (s).

    Returns
    -------
    pandas.DataFrame
        Column ``run`` and the columns of :data:`RUN_STATISTICS`; NaN for a diverged run and
        for the attack columns of a design without attack states.
    """
    if result.x is None or result.realization is None:
        raise ValueError("result: run_statistics needs trajectories and the realization "
                         "(simulate(..., trajectories=True))")
    late = _window(result.t, t_settle)
    after = bool(late[:-1].any())
    if not after:
        # the flight ends before the settling time: its 'after settling' columns are set to
        # NaN below; a full window meanwhile keeps every reduction well defined
        late = np.ones_like(late)
    late_sig = late[:-1]
    pos_track = result.x[:, :, _POSITIONS] - result.xr[None, :, _POSITIONS]
    pos_est = result.x[:, :, _POSITIONS] - result.xhat[:, :, _POSITIONS]
    u = result.u
    stats = {
        "run": np.arange(result.runs),
        "max_position_tracking_error_after_settling": np.abs(pos_track[:, late]).max(axis=(1, 2)),
        "max_axis_rms_position_tracking_error_after_settling":
            np.sqrt(np.mean(pos_track[:, late] ** 2, axis=1)).max(axis=1),
        "max_z_above_reference": pos_track[:, :, 2].max(axis=1),
        "max_position_estimation_error_after_settling": np.abs(pos_est[:, late]).max(axis=(1, 2)),
        "max_axis_rms_position_estimation_error_after_settling":
            np.sqrt(np.mean(pos_est[:, late] ** 2, axis=1)).max(axis=1),
        "thrust_min": u[:, :, 0].min(axis=1), "thrust_max": u[:, :, 0].max(axis=1),
        "thrust_mean": u[:, :, 0].mean(axis=1),
        "max_abs_torque": np.abs(u[:, :, 1:]).max(axis=(1, 2)),
        "downlink_delayed_fraction": result.realization.downlink.delayed.mean(axis=1),
        "uplink_delayed_fraction": result.realization.uplink.delayed.mean(axis=1),
        "MISE_T_at_settling": np.cumsum(result.tracking_sq, axis=1)[:, np.flatnonzero(late)[0]],
    }
    nan = np.full(result.runs, np.nan)
    if result.attack_states:
        steps = result.fa.shape[1]
        na = 4 * (result.setup.lag + 1)
        fa_hat = result.xhat[:, :steps, 12:16]
        fs_hat = result.xhat[:, :steps, 12 + na]
        err_fa = result.fa - fa_hat
        err_fs = result.fs[None, :, 0] - fs_hat

        def rms(a):
            return np.sqrt(np.mean(a[:, late_sig] ** 2, axis=1))
        stats.update({
            "rms_f_a1_after_settling": rms(result.fa[:, :, 0]),
            "rms_error_f_a1_after_settling": rms(err_fa[:, :, 0]),
            "max_abs_error_f_a1_after_settling": np.abs(err_fa[:, late_sig, 0]).max(axis=1),
            "rms_f_s_after_settling": rms(np.broadcast_to(result.fs[None, :, 0], err_fs.shape)),
            "rms_error_f_s_after_settling": rms(err_fs),
            "max_rms_error_torque_attacks_after_settling":
                np.max([rms(err_fa[:, :, i]) for i in (1, 2, 3)], axis=0),
        })
    else:
        stats.update(dict.fromkeys(_ATTACK_STATISTICS, nan))
    table = pd.DataFrame(stats)
    if not after:
        table[[c for c in table.columns if c.endswith("after_settling")
               or c == "MISE_T_at_settling"]] = np.nan
    table.loc[result.diverged, table.columns[1:]] = np.nan
    return table


@dataclass(eq=False)
class MonteCarlo:
    """Both designs over the same ``runs`` realizations (run 0 is the flight's).

    Attributes
    ----------
    runs : pandas.DataFrame
        One row per (role, run): divergence, final MISE/MITSE, :func:`run_statistics`.
    bands : dict
        Role -> :func:`qsec.report.figures.metric_bands` (full resolution), for Figs. 11-13.
    seed, n_runs : int
    designs : dict
        Role -> design name.
    """

    runs: pd.DataFrame
    bands: dict
    seed: int
    n_runs: int
    designs: dict


def _final_table(result: SimulationResult) -> pd.DataFrame:
    """Per run: divergence and the final MISE/MITSE (attack columns NaN without attack states)."""
    table = result.summary()[_FINAL_COLUMNS]
    if not result.attack_states:
        table[["MISE_a", "MITSE_a"]] = np.nan
    return table


def _merge(parts: list) -> SimulationResult:
    """One trajectory-free result from chunks of runs (the per-step errors concatenated)."""
    cat = lambda name: np.concatenate([getattr(p, name) for p in parts])  # noqa: E731
    first = parts[0]
    return SimulationResult(
        setup=first.setup, design_name=first.design_name, t=first.t, xr=first.xr, fs=first.fs,
        diverged=cat("diverged"), divergence_step=cat("divergence_step"),
        tracking_sq=cat("tracking_sq"), estimation_sq=cat("estimation_sq"),
        attack_sq=cat("attack_sq"), weighted_error=cat("weighted_error"),
        disturbance_energy=cat("disturbance_energy"), reference_energy=cat("reference_energy"),
        attack_states=first.attack_states)


def monte_carlo(flight: Section5Flight, runs: int = 100, progress=None) -> MonteCarlo:
    """Both designs of ``flight`` over ``runs`` realizations of the same seed (in chunks).

    Parameters
    ----------
    flight : Section5Flight
        Gives the setup, the designs, the seed and the horizon.
    runs : int
        Monte Carlo runs per design (>= 1).
    progress : callable or None

    Returns
    -------
    MonteCarlo
    """
    runs = _check_int(runs, "runs", 1)
    say = _quiet(progress)
    setup, steps = flight.setup, flight.security.t.size - 1
    rz = _realization(setup, runs, flight.seed, steps)
    tables, bands = [], {}
    for role, (design, _) in flight.designs.items():
        say(f"[reproduce] Monte Carlo: {runs} runs of the {role} design ({design.name})")
        parts, stats = [], []
        for first in range(0, runs, _MC_CHUNK):
            res = simulate(setup, design, trajectories=True,
                           realization=rz.subset(slice(first, first + _MC_CHUNK)))
            stats.append(run_statistics(res).assign(run=lambda f, k=first: f.run + k))
            parts.append(res)
            del res
        merged = _merge(parts)
        bands[role] = metric_bands(merged)
        table = _final_table(merged).merge(pd.concat(stats, ignore_index=True), on="run")
        table.insert(0, "role", role)
        tables.append(table)
    return MonteCarlo(runs=pd.concat(tables, ignore_index=True), bands=bands, seed=flight.seed,
                      n_runs=runs, designs={r: d.name for r, (d, _) in flight.designs.items()})


def _per_role(mc: MonteCarlo) -> dict:
    """Role -> its rows of the per-run table, indexed by run."""
    return {role: g.set_index("run") for role, g in mc.runs.groupby("role", sort=False)}


def _spread(values: np.ndarray, prefix: str, stats) -> dict:
    """``<prefix>_<stat>`` -> that statistic of ``values`` (NaN when there are none)."""
    return {f"{prefix}_{k}": _SPREAD[k](values) if values.size else np.nan for k in stats}


def _summary(mc: MonteCarlo) -> pd.DataFrame:
    rows = []
    for role, table in _per_role(mc).items():
        ok = table.loc[~table["diverged"].astype(bool)]
        row = {"role": role, "design": mc.designs[role], "runs": mc.n_runs, "seed": mc.seed,
               "diverged_runs": int(table["diverged"].astype(bool).sum())}
        for col in ("MISE_T", "MISE_O"):
            row.update(_spread(ok[col].to_numpy(), col, _SPREAD))
        rows.append(row)
    ratio = _paired_ratio(mc, "MISE_T")
    frame = pd.DataFrame(rows)
    frame["paired_runs_both_converged"] = ratio.size
    for name, value in _spread(ratio, "paired_MISE_T_ratio", ("median", "p05", "p95")).items():
        frame[name] = value
    frame["paired_fraction_conventional_worse"] = (np.mean(ratio > 1.0) if ratio.size
                                                   else np.nan)
    return frame


def _paired_ratio(mc: MonteCarlo, column: str) -> np.ndarray:
    """Conventional over security, run by run, over the runs where both converged."""
    per = _per_role(mc)
    sec, conv = per["security"], per["conventional"]
    both = ~(sec["diverged"].astype(bool) | conv["diverged"].astype(bool))
    return (conv.loc[both, column] / sec.loc[both, column]).to_numpy()


def _stride(frame: pd.DataFrame) -> pd.DataFrame:
    keep = np.zeros(len(frame), dtype=bool)
    keep[::_CURVE_STRIDE] = True
    keep[-1] = True
    return frame[keep]


def monte_carlo_tables(mc: MonteCarlo) -> dict:
    """The stored form of a Monte Carlo: per-run table, summary, bands every 10th sample.

    Returns
    -------
    dict
        ``monte_carlo_runs``, ``monte_carlo_summary``, ``metric_bands`` -> DataFrame.
    """
    bands = []
    for role, band in mc.bands.items():
        part = _stride(band).copy()
        part.insert(0, "role", role)
        part.insert(1, "runs", band.attrs.get("runs", np.nan))
        bands.append(part)
    return {"monte_carlo_runs": mc.runs, "monte_carlo_summary": _summary(mc),
            "metric_bands": pd.concat(bands, ignore_index=True)}


_CLAIMS = (
    # (figure, role, what the paper says, quantity: column of the per-run table or a ratio)
    ("3", "security", "f_a,1 'can be estimated quite well'", "rms_error_f_a1_after_settling"),
    ("3", "security", "(for scale: the signal, i.e. the error of estimating zero)",
     "rms_f_a1_after_settling"),
    ("3", "security", "f_a,1: errors at the step edges", "max_abs_error_f_a1_after_settling"),
    ("3", "security", "f_s 'can be estimated quite well'", "rms_error_f_s_after_settling"),
    ("3", "security", "(for scale: the signal, i.e. the error of estimating zero)",
     "rms_f_s_after_settling"),
    ("3", "security", "f_a,2..4 (white noise) cannot be estimated",
     "max_rms_error_torque_attacks_after_settling"),
    ("4", "security", "the security design tracks the spiral",
     "max_position_tracking_error_after_settling"),
    ("4", "security", "the security design tracks the spiral",
     "max_axis_rms_position_tracking_error_after_settling"),
    ("4", "conventional", "the conventional design goes 'up-and-down' around the path",
     "max_z_above_reference"),
    ("7", "security", "position/velocity estimation errors converge (ours)",
     "max_axis_rms_position_estimation_error_after_settling"),
    ("7", "security", "position/velocity estimation errors converge (ours)",
     "max_position_estimation_error_after_settling"),
    ("9", "security", "F changes its effort to cancel f_a", "thrust_min"),
    ("9", "security", "F changes its effort to cancel f_a", "thrust_max"),
    ("9", "security", "F changes its effort to cancel f_a", "thrust_mean"),
    ("9", "security", "torques", "max_abs_torque"),
    ("10", "security", "delta Bernoulli with mean 0.05", "downlink_delayed_fraction"),
    ("10", "security", "beta Bernoulli with mean 0.05", "uplink_delayed_fraction"),
    ("11", "security", "final MISE_T (ours)", "MISE_T"),
    ("11", "conventional", "final MISE_T (conventional)", "MISE_T"),
    ("11", "both", "conventional final MISE_T 'about ten times' ours", "ratio:MISE_T"),
    ("11", "security", "ours 'almost converges to a constant at 10 s': MISE_T after 10 s",
     "increase:MISE_T"),
    ("12", "security", "final MISE_O (ours)", "MISE_O"),
    ("12", "conventional", "final MISE_O (conventional)", "MISE_O"),
    ("12", "both", "ours estimates better: conventional over ours", "ratio:MISE_O"),
    ("13", "security", "MISE_a 'almost converges' by 50 s: final MISE_a", "MISE_a"),
)


def _claim_values(mc: MonteCarlo, role: str, quantity: str) -> np.ndarray:
    """Per-run values of one claim's quantity, converged runs only, in run order."""
    if quantity.startswith("ratio:"):
        return _paired_ratio(mc, quantity.split(":", 1)[1])
    table = mc.runs[mc.runs["role"] == role].set_index("run")
    table = table.loc[~table["diverged"].astype(bool)]
    if quantity.startswith("increase:"):
        return (table[quantity.split(":", 1)[1]] - table["MISE_T_at_settling"]).to_numpy()
    return table[quantity].to_numpy(dtype=float)


def _describe(quantity: str) -> str:
    if quantity.startswith("ratio:"):
        return f"final {quantity[6:]}, conventional / security (paired runs)"
    if quantity.startswith("increase:"):
        return "MISE_T at the end of the flight - MISE_T at 10 s"
    if quantity in RUN_STATISTICS:
        return RUN_STATISTICS[quantity]
    return f"final {quantity} (running sum over the flight)"


def claims_table(mc: MonteCarlo) -> pd.DataFrame:
    """Every generic claim of Section V: the seed-0 number beside the Monte Carlo band.

    The paper shows one run; a generic claim ('tracks within ...') needs the spread over
    realizations, so each row gives run 0 (the figures' run) and the 5 %, 50 % and 95 %
    percentiles over the converged runs.

    Parameters
    ----------
    mc : MonteCarlo

    Returns
    -------
    pandas.DataFrame
        Columns figure, role, paper, quantity, measures, seed_run0, mc_runs, mc_p05,
        mc_median, mc_p95.
    """
    rows = []
    for fig, role, paper, quantity in _CLAIMS:
        values = _claim_values(mc, role if role != "both" else "security", quantity)
        rows.append({"figure": fig, "role": role, "paper": paper, "quantity": quantity,
                     "measures": _describe(quantity),
                     "seed_run0": _claim_run0(mc, role, quantity), "mc_runs": values.size,
                     **_spread(values, "mc", ("p05", "median", "p95"))})
    return pd.DataFrame(rows)


def _claim_run0(mc: MonteCarlo, role: str, quantity: str) -> float:
    per = _per_role(mc)
    if quantity.startswith("ratio:"):
        col = quantity[6:]
        return float(per["conventional"].loc[0, col] / per["security"].loc[0, col])
    row = per[role].loc[0]
    if quantity.startswith("increase:"):
        return float(row["MISE_T"] - row["MISE_T_at_settling"])
    return float(row[quantity])


def flight_monte_carlo(flight: Section5Flight) -> MonteCarlo:
    """The flight itself as a one-run :class:`MonteCarlo` (no new simulation).

    Lets :func:`claims_table` give the run-0 numbers of a flight.
    """
    tables = []
    for role, res in flight.results.items():
        table = _final_table(res).merge(run_statistics(res), on="run")
        table.insert(0, "role", role)
        tables.append(table)
    return MonteCarlo(runs=pd.concat(tables, ignore_index=True),
                      bands={role: metric_bands(res) for role, res in flight.results.items()},
                      seed=flight.seed, n_runs=1,
                      designs={r: d.name for r, (d, _) in flight.designs.items()})


def claims_view(flight: Section5Flight, stored_claims: pd.DataFrame, figure) -> pd.DataFrame:
    """The claims of one figure: run 0 of this flight beside the stored Monte Carlo band.

    Parameters
    ----------
    flight : Section5Flight
        Flown now (its run 0 is the Monte Carlo's run 0).
    stored_claims : pandas.DataFrame
        The ``claims`` table stored by ``qsec reproduce``.
    figure : str or int or sequence
        Figure number(s) as in :func:`claims_table`.

    Returns
    -------
    pandas.DataFrame
        Columns figure, role, paper, measures, run0_now, run0_stored, mc_runs, mc_p05,
        mc_median, mc_p95.
    """
    wanted = {str(f) for f in (figure if isinstance(figure, (list, tuple)) else [figure])}
    now = claims_table(flight_monte_carlo(flight))
    now = now[now["figure"].astype(str).isin(wanted)]
    stored = stored_claims.assign(figure=stored_claims["figure"].astype(str))
    view = now[["figure", "role", "paper", "quantity", "measures", "seed_run0"]].merge(
        stored[["figure", "role", "quantity", "seed_run0", "mc_runs", "mc_p05", "mc_median",
                "mc_p95"]], on=["figure", "role", "quantity"], how="left",
        suffixes=("_now", "_stored"))
    view = view.rename(columns={"seed_run0_now": "run0_now", "seed_run0_stored": "run0_stored"})
    return view.drop(columns="quantity").reset_index(drop=True)
