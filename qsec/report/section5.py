"""Section V in numbers: the two designs flown on the paper's scenario, the tables behind
Figs. 3-13, a Monte Carlo of both designs and the generic claims set against it.

The steps, each public (the notebooks 04-08 and :func:`qsec.reproduce.reproduce` call them):

1. :func:`load_designs` -- the two stored designs (``data/gains/ours_security`` and
   ``data/gains/conventional``, checked against the setup by :func:`qsec.gains.load_design`),
   or -- loudly -- the stand-ins of :mod:`qsec.standin` for a design that is not stored;
2. :func:`fly_section5` -- both designs on the *same* seeded realization of the paper's
   scenario (a :class:`Section5Flight`);
3. :func:`flight_tables` -- the numbers behind Figs. 3-13 of that flight;
4. :func:`monte_carlo` and :func:`monte_carlo_tables` -- both designs over ``runs``
   realizations: per-run statistics (:func:`run_statistics`), their summary and the 5-95 %
   bands of the MISE/MITSE curves; :func:`claims_table` sets every generic claim of Section V
   beside the seed-0 number and the Monte Carlo band.

Nothing here writes files; storing and comparing with the stored tables is
:mod:`qsec.reproduce`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from qsec.report import figures
from qsec.gains import ObserverBasedDesign, load_design
from qsec.model.params import Setup, paper_setup
from qsec.model.quadrotor import INPUT_NAMES, STATE_NAMES
from qsec.model.network import ChannelRealization
from qsec.simulation.engine import Realization, SimulationResult, draw_realization, simulate

__all__ = ["load_designs", "fly_section5", "Section5Flight", "flight_tables", "monte_carlo",
           "MonteCarlo", "monte_carlo_tables", "run_statistics", "claims_table", "significant",
           "DESIGN_FILES", "SETTLING_TIME_S", "PAPER_MISE_RATIO", "RUN_STATISTICS"]

DESIGN_FILES = {"security": "ours_security", "conventional": "conventional"}
"""Role -> stem of the stored design in ``<data_dir>/gains/``."""

SETTLING_TIME_S = 10.0
"""Start of the 'after the transient' window of the error statistics: the paper says the
MISE of its design 'almost converges to a constant at 10 s' (Sec. V, Fig. 11)."""

PAPER_MISE_RATIO = 10.0
"""Sec. V, Fig. 11(a): the conventional final MISE_T is 'about the ten times' the proposed one."""

_CURVE_STRIDE = 10          # metric curves stored every 10 samples (0.1 s at h = 0.01)
_MC_CHUNK = 50              # runs simulated together with trajectories (about 170 MB a chunk)


# ----------------------------------------------------------------------------- helpers

def _check_int(value, field: str, minimum: int):
    if isinstance(value, bool) or int(value) != value or value < minimum:
        raise ValueError(f"{field}: must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _quiet(progress):
    if progress is not None and not callable(progress):
        raise ValueError("progress: must be callable (e.g. print) or None")
    return progress if progress is not None else (lambda _msg: None)


def load_designs(setup: Setup | None = None, data_dir="data", recompute_designs: bool = False,
                 progress=None) -> dict:
    """The security and the conventional design of Section V, stored or recomputed.

    Parameters
    ----------
    setup : Setup, optional
        Default :func:`qsec.paper_setup`; a stored design must have been made for it.
    data_dir : str or Path
        Holds ``gains/<stem>.npz/.json`` for the stems of :data:`DESIGN_FILES`.
    recompute_designs : bool
        Run :func:`qsec.design.security_design` and :func:`qsec.design.conventional_design`
        (minutes) instead of loading; nothing is stored, a failed design raises ``RuntimeError``.
    progress : callable or None
        Receives one line per design (None: silent).

    Returns
    -------
    dict
        Role (``security``, ``conventional``) -> (design, provenance dict with ``source``
        'stored', 'stand-in' or 'recomputed', ``path``, ``npz_sha256``).
    """
    setup = paper_setup() if setup is None else setup
    say = _quiet(progress)
    if recompute_designs:
        return _recompute_designs(setup, say)
    from qsec.design import standin
    fallbacks = {"security": standin.standin_security_design,
                 "conventional": standin.standin_conventional_design}
    out = {}
    for role, stem in DESIGN_FILES.items():
        path = Path(data_dir) / "gains" / stem
        if path.with_suffix(".json").exists() or path.with_suffix(".npz").exists():
            design = load_design(path, setup)
            manifest = json.loads(path.with_suffix(".json").read_text())
            prov = {"source": "stored", "path": path.as_posix(),
                    "npz_sha256": manifest["npz_sha256"]}
            say(f"[reproduce] {role}: stored design {path} ({design.name}, {design.status})")
        else:
            design = fallbacks[role](setup)
            prov = {"source": "stand-in", "path": "", "npz_sha256": ""}
            say(f"[reproduce] STAND-IN USED for the {role} design: {path}.npz/.json not found; "
                f"using qsec.standin.{fallbacks[role].__name__} ({design.label})")
        if role == "security" and not design.attack_states:
            raise ValueError(f"{path}: the security design must have attack states")
        out[role] = (design, prov)
    return out


def _recompute_designs(setup: Setup, say) -> dict:
    try:
        from qsec import design as design_step
    except ImportError as exc:  # pragma: no cover - depends on the design floor
        raise NotImplementedError(f"recompute_designs: qsec.design is not importable ({exc})")
    out = {}
    for role, func_name in (("security", "security_design"),
                            ("conventional", "conventional_design")):
        func = getattr(design_step, func_name, None)
        if func is None:
            raise NotImplementedError(f"recompute_designs: qsec.design.{func_name} does not exist "
                                      "yet; store the designs in data/gains and load them")
        say(f"[reproduce] recomputing the {role} design (qsec.design.{func_name}); minutes")
        result = func(setup)
        if not getattr(result, "ok", False):
            raise RuntimeError(f"recompute_designs: the {role} design failed at stage "
                               f"{getattr(result, 'stage', '?')}: {getattr(result, 'reason', '?')}")
        out[role] = (result.design, {"source": "recomputed", "path": "", "npz_sha256": ""})
    return out


def _realization(setup: Setup, runs: int, seed: int, steps: int | None) -> Realization:
    """Draws of the paper's horizon, cut to ``steps``: a short flight is a prefix of the long one.

    (Drawing ``steps`` samples directly would give other noise: the generator fills arrays of
    the horizon's length one after the other.)
    """
    full = draw_realization(setup, runs=runs, seed=seed)
    if steps is None or steps == full.steps:
        return full
    if steps > full.steps:
        return draw_realization(setup, runs=runs, seed=seed, steps=steps)
    cut = slice(0, steps)
    return Realization(seed=full.seed, runs=full.runs, steps=steps,
                       measurement_noise=full.measurement_noise[:, cut],
                       wiener=full.wiener[:, cut],
                       torque_attack_noise=full.torque_attack_noise[:, cut],
                       downlink=ChannelRealization(full.downlink.delayed[:, cut],
                                                   full.downlink.delay[:, cut]),
                       uplink=ChannelRealization(full.uplink.delayed[:, cut],
                                                 full.uplink.delay[:, cut]))


def _legend_label(role: str, design: ObserverBasedDesign) -> str:
    text = design.label or design.name
    return f"{role} design [{design.name}, {design.status}]: {text}"


def _window(t: np.ndarray, start: float) -> np.ndarray:
    return t >= start - 1e-12


# ------------------------------------------------------------------------------ flight

@dataclass(eq=False)
class Section5Flight:
    """Both designs flown on one seeded realization of the paper's scenario (run 0).

    Attributes
    ----------
    setup : Setup
    designs : dict
        Role -> (design, provenance), as :func:`load_designs`.
    results : dict
        Role -> :class:`qsec.simulate.SimulationResult` with trajectories and realization.
    seed : int
        Seed of the realization.
    """

    setup: Setup
    designs: dict
    results: dict
    seed: int
    _frames: dict = field(default_factory=dict, repr=False)

    @property
    def security(self) -> SimulationResult:
        """Result of the security design (the paper's proposed architecture, our gains)."""
        return self.results["security"]

    @property
    def conventional(self) -> SimulationResult:
        """Result of the conventional design (after [43])."""
        return self.results["conventional"]

    @property
    def labels(self) -> tuple:
        """Legend labels (security, conventional) naming whose gains flew."""
        return tuple(_legend_label(role, self.designs[role][0])
                     for role in ("security", "conventional"))

    def frame(self, role: str) -> pd.DataFrame:
        """Run 0 of one design as :meth:`SimulationResult.to_pandas` (cached)."""
        if role not in self.results:
            raise ValueError(f"role: must be one of {sorted(self.results)}, got {role!r}")
        if role not in self._frames:
            self._frames[role] = self.results[role].to_pandas(0)
        return self._frames[role]


def fly_section5(data_dir="data", seed: int = 0, steps: int | None = None,
                 recompute_designs: bool = False, progress=None,
                 setup: Setup | None = None) -> Section5Flight:
    """Fly the security and the conventional design on the same realization of Section V.

    Parameters
    ----------
    data_dir : str or Path
        Where ``gains/`` holds the stored designs (see :func:`load_designs`).
    seed : int
        Seed of the realization (run 0 of ``SeedSequence(seed)``).
    steps : int, optional
        Horizon in samples; default the paper's 6000 (T = 60 s). A shorter flight uses the
        first ``steps`` draws of the paper-length realization, so it is the start of the
        60 s flight.
    recompute_designs : bool
        Recompute the designs (minutes) instead of loading them.
    progress : callable or None
    setup : Setup, optional
        Default :func:`qsec.paper_setup`.

    Returns
    -------
    Section5Flight

    Raises
    ------
    ValueError
        If a run diverged (no figure or table is made from a diverged run).
    """
    seed = _check_int(seed, "seed", 0)
    if steps is not None:
        steps = _check_int(steps, "steps", 2)
    say = _quiet(progress)
    setup = paper_setup() if setup is None else setup
    designs = load_designs(setup, data_dir, recompute_designs, say)
    rz = _realization(setup, 1, seed, steps)
    say(f"[reproduce] simulating both designs on realization seed={seed}, {rz.steps} steps")
    results = {role: simulate(setup, d, realization=rz, trajectories=True)
               for role, (d, _) in designs.items()}
    for role, res in results.items():
        if res.diverged[0]:
            raise ValueError(f"{role}: design '{res.design_name}' diverged at step "
                             f"{int(res.divergence_step[0])} on realization seed={seed}; "
                             "refusing to draw figures of a diverged run")
    return Section5Flight(setup=setup, designs=designs, results=results, seed=seed)


# ---------------------------------------------------------------------------- tables

def _final_metrics(results: dict, designs: dict, t_settle: float) -> pd.DataFrame:
    rows = []
    for role, res in results.items():
        curves = figures.metric_curves(res, 0)
        row = {"role": role, "design": designs[role][0].name}
        for col in figures.METRIC_COLUMNS:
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


def _errors(frames: dict, t_settle: float) -> pd.DataFrame:
    rows = []
    for role, df in frames.items():
        t = df["t"].to_numpy()
        late = _window(t, t_settle)
        for name in STATE_NAMES:
            e_track = (df[name] - df[f"{name}_ref"]).to_numpy()
            e_est = (df[name] - df[f"{name}_hat"]).to_numpy()
            rows.append({
                "role": role, "state": name,
                "max_abs_tracking_error": np.max(np.abs(e_track)),
                "max_abs_tracking_error_after_settling": (np.max(np.abs(e_track[late]))
                                                          if late.any() else np.nan),
                "rms_tracking_error_after_settling": (np.sqrt(np.mean(e_track[late]**2))
                                                      if late.any() else np.nan),
                "max_abs_estimation_error": np.max(np.abs(e_est)),
                "max_abs_estimation_error_after_settling": (np.max(np.abs(e_est[late]))
                                                            if late.any() else np.nan),
                "rms_estimation_error_after_settling": (np.sqrt(np.mean(e_est[late]**2))
                                                        if late.any() else np.nan),
            })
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
        rms_late = np.sqrt(np.mean(err[late]**2)) if late.any() else np.nan
        signal_late = np.sqrt(np.mean(true[late]**2)) if late.any() else np.nan
        rows.append({"signal": name, "rms_signal": np.sqrt(np.mean(true**2)),
                     "max_abs_error": np.max(np.abs(err)), "rms_error": np.sqrt(np.mean(err**2)),
                     "settling_time_s": t_settle,
                     "max_abs_error_after_settling": (np.max(np.abs(err[late]))
                                                      if late.any() else np.nan),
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
                     "delayed_samples": int(flags.sum()), "delayed_fraction": flags.mean(),
                     "mean_delay_when_delayed": delay[flags].mean() if flags.any() else np.nan,
                     "max_delay": int(delay[flags].max()) if flags.any() else 0})
    return pd.DataFrame(rows)


def _metric_curves_table(results: dict) -> pd.DataFrame:
    parts = []
    for role, res in results.items():
        curves = figures.metric_curves(res, 0)
        keep = np.zeros(len(curves), dtype=bool)
        keep[::_CURVE_STRIDE] = True
        keep[-1] = True
        part = curves[keep].copy()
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

# ------------------------------------------------------------------------- Monte Carlo

_POSITIONS = [STATE_NAMES.index(n) for n in ("x", "y", "z")]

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
        for name in ("rms_f_a1_after_settling", "rms_error_f_a1_after_settling",
                     "max_abs_error_f_a1_after_settling", "rms_f_s_after_settling",
                     "rms_error_f_s_after_settling", "max_rms_error_torque_attacks_after_settling"):
            stats[name] = nan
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
        Role -> :func:`qsec.figures.metric_bands` (full resolution), for Figs. 11-13.
    seed, n_runs : int
    designs : dict
        Role -> design name.
    """

    runs: pd.DataFrame
    bands: dict
    seed: int
    n_runs: int
    designs: dict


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
    """Both designs of ``flight`` over ``runs`` realizations of the same seed.

    Runs are simulated in chunks with trajectories (for :func:`run_statistics`), so memory
    stays near 170 MB whatever ``runs`` is.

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
        bands[role] = figures.metric_bands(merged)
        table = merged.summary()
        if not design.attack_states:
            table[["MISE_a", "MITSE_a"]] = np.nan
        table = table[["run", "diverged", "divergence_step", "MISE_T", "MITSE_T", "MISE_O",
                       "MITSE_O", "MISE_a", "MITSE_a"]]
        table = table.merge(pd.concat(stats, ignore_index=True), on="run")
        table.insert(0, "role", role)
        tables.append(table)
    return MonteCarlo(runs=pd.concat(tables, ignore_index=True), bands=bands, seed=flight.seed,
                      n_runs=runs, designs={r: d.name for r, (d, _) in flight.designs.items()})


def _summary(mc: MonteCarlo) -> pd.DataFrame:
    per = {role: g.set_index("run") for role, g in mc.runs.groupby("role", sort=False)}
    rows = []
    for role, table in per.items():
        ok = table.loc[~table["diverged"].astype(bool)]
        row = {"role": role, "design": mc.designs[role], "runs": mc.n_runs, "seed": mc.seed,
               "diverged_runs": int(table["diverged"].astype(bool).sum())}
        for col in ("MISE_T", "MISE_O"):
            vals = ok[col].to_numpy()
            row.update({f"{col}_mean": vals.mean() if vals.size else np.nan,
                        f"{col}_p05": np.percentile(vals, 5) if vals.size else np.nan,
                        f"{col}_median": np.median(vals) if vals.size else np.nan,
                        f"{col}_p95": np.percentile(vals, 95) if vals.size else np.nan,
                        f"{col}_max": vals.max() if vals.size else np.nan})
        rows.append(row)
    ratio = _paired_ratio(mc, "MISE_T")
    frame = pd.DataFrame(rows)
    frame["paired_runs_both_converged"] = ratio.size
    frame["paired_MISE_T_ratio_median"] = np.median(ratio) if ratio.size else np.nan
    frame["paired_MISE_T_ratio_p05"] = np.percentile(ratio, 5) if ratio.size else np.nan
    frame["paired_MISE_T_ratio_p95"] = np.percentile(ratio, 95) if ratio.size else np.nan
    frame["paired_fraction_conventional_worse"] = (np.mean(ratio > 1.0) if ratio.size
                                                   else np.nan)
    return frame


def _paired_ratio(mc: MonteCarlo, column: str) -> np.ndarray:
    """Conventional over security, run by run, over the runs where both converged."""
    per = {role: g.set_index("run") for role, g in mc.runs.groupby("role", sort=False)}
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


# ----------------------------------------------------------------------------- claims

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
        run0 = _claim_run0(mc, role, quantity)
        rows.append({"figure": fig, "role": role, "paper": paper, "quantity": quantity,
                     "measures": _describe(quantity), "seed_run0": run0,
                     "mc_runs": values.size,
                     "mc_p05": np.percentile(values, 5) if values.size else np.nan,
                     "mc_median": np.median(values) if values.size else np.nan,
                     "mc_p95": np.percentile(values, 95) if values.size else np.nan})
    return pd.DataFrame(rows)


def _claim_run0(mc: MonteCarlo, role: str, quantity: str) -> float:
    per = {r: g.set_index("run") for r, g in mc.runs.groupby("role", sort=False)}
    if quantity.startswith("ratio:"):
        col = quantity[6:]
        return float(per["conventional"].loc[0, col] / per["security"].loc[0, col])
    row = per[role].loc[0]
    if quantity.startswith("increase:"):
        return float(row["MISE_T"] - row["MISE_T_at_settling"])
    return float(row[quantity])


def significant(frame: pd.DataFrame, digits: int = 3) -> pd.DataFrame:
    """A copy with every float rounded to ``digits`` significant digits, for printing.

    Printed numbers then do not move with the last digits of the floating point (BLAS
    builds, summation order), so nbval can compare them.

    Parameters
    ----------
    frame : pandas.DataFrame
    digits : int

    Returns
    -------
    pandas.DataFrame
    """
    digits = _check_int(digits, "digits", 1)
    out = frame.copy()
    for col in out.columns:
        if pd.api.types.is_float_dtype(out[col]):
            out[col] = [float(f"{v:.{digits}g}") if np.isfinite(v) else v for v in out[col]]
    return out


# ------------------------------------------------------------------- notebook helpers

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
        Instants in seconds; each is taken at the sample k = round(t / h), so no
        floating-point comparison of k h decides which sample is shown.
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


def flight_monte_carlo(flight: Section5Flight) -> MonteCarlo:
    """The flight itself as a one-run :class:`MonteCarlo` (no new simulation).

    Lets :func:`claims_table` give the run-0 numbers of a flight.
    """
    tables = []
    for role, res in flight.results.items():
        table = res.summary()[["run", "diverged", "divergence_step", "MISE_T", "MITSE_T",
                               "MISE_O", "MITSE_O", "MISE_a", "MITSE_a"]]
        if not res.attack_states:
            table[["MISE_a", "MITSE_a"]] = np.nan
        table = table.merge(run_statistics(res), on="run")
        table.insert(0, "role", role)
        tables.append(table)
    return MonteCarlo(runs=pd.concat(tables, ignore_index=True),
                      bands={role: figures.metric_bands(res) for role, res in flight.results.items()},
                      seed=flight.seed, n_runs=1,
                      designs={r: d.name for r, (d, _) in flight.designs.items()})


def claims_view(flight: Section5Flight, stored_claims: pd.DataFrame, figure) -> pd.DataFrame:
    """The claims of one figure: run 0 of this flight beside the stored Monte Carlo band.

    Parameters
    ----------
    flight : Section5Flight
        Flown now (its run 0 is the Monte Carlo's run 0).
    stored_claims : pandas.DataFrame
        The ``claims`` table stored by ``qsec reproduce`` (:func:`qsec.reproduce.load_table`).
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
