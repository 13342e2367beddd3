"""One-command reproduction of Section V: Figs. 3-13, the numbers behind them, a Monte Carlo.

:func:`reproduce` loads the two stored designs (``data/gains/ours_security`` and
``data/gains/conventional``, checked against the setup by :func:`qsec.gains.load_design`),
falls back -- loudly -- to the stand-in designs of :mod:`qsec.standin` for a design that is
not stored, simulates both on the *same* seeded realization of the paper's scenario,
writes the eleven figures as PNG, the numbers behind them as CSV in
``data/reproduction/`` with a JSON manifest (setup hash, design provenance, sha256 of
every CSV), and a Monte Carlo summary of both designs on the same realizations.

Stored tables are read back only through :func:`load_table`, which checks the
manifest's sha256 (CSV and JSON only, no pickle). Outputs contain no timings, so the
same inputs give byte-identical CSVs on the same machine and library versions.
"""

from __future__ import annotations

import hashlib
import json
import platform
from pathlib import Path

import numpy as np
import pandas as pd

from . import __version__, figures
from .gains import ObserverBasedDesign, load_design
from .params import Setup, paper_setup
from .quadrotor import INPUT_NAMES, STATE_NAMES
from .simulate import draw_realization, simulate

__all__ = ["reproduce", "load_table", "verify_reproduction", "DESIGN_FILES",
           "SETTLING_TIME_S", "PAPER_MISE_RATIO", "MANIFEST_NAME", "TABLE_NAMES"]

DESIGN_FILES = {"security": "ours_security", "conventional": "conventional"}
"""Role -> stem of the stored design in ``<data_dir>/gains/``."""

SETTLING_TIME_S = 10.0
"""Start of the 'after the transient' window of the error statistics: the paper says the
MISE of its design 'almost converges to a constant at 10 s' (Sec. V, Fig. 11)."""

PAPER_MISE_RATIO = 10.0
"""Sec. V, Fig. 11(a): the conventional final MISE_T is 'about the ten times' the proposed one."""

MANIFEST_NAME = "manifest.json"
TABLE_NAMES = ("designs", "final_metrics", "comparison", "errors", "attack_estimation",
               "control_inputs", "network", "metric_curves", "monte_carlo_runs",
               "monte_carlo_summary")
"""Stems of the CSV files written to ``<data_dir>/reproduction/``."""

_CSV_FORMAT = "%.10g"
_CURVE_STRIDE = 10          # metric curves stored every 10 samples (0.1 s at h = 0.01)


# ----------------------------------------------------------------------------- helpers

def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _write_csv(frame: pd.DataFrame, path: Path) -> str:
    frame.to_csv(path, index=False, float_format=_CSV_FORMAT, lineterminator="\n")
    return _sha256(path)


def _versions() -> dict:
    import matplotlib
    import scipy
    return {"python": platform.python_version(), "numpy": np.__version__,
            "scipy": scipy.__version__, "pandas": pd.__version__,
            "matplotlib": matplotlib.__version__, "qsec": __version__}


def _check_int(value, field: str, minimum: int):
    if isinstance(value, bool) or int(value) != value or value < minimum:
        raise ValueError(f"{field}: must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _load_designs(setup: Setup, data_dir: Path, recompute: bool, say) -> dict:
    """Role -> (design, provenance dict). Stored designs first, stand-ins otherwise."""
    from . import standin
    if recompute:
        return _recompute_designs(setup, say)
    fallbacks = {"security": standin.standin_security_design,
                 "conventional": standin.standin_conventional_design}
    out = {}
    for role, stem in DESIGN_FILES.items():
        path = data_dir / "gains" / stem
        if path.with_suffix(".json").exists() or path.with_suffix(".npz").exists():
            design = load_design(path, setup)
            manifest = json.loads(path.with_suffix(".json").read_text())
            prov = {"source": "stored", "path": str(path), "npz_sha256": manifest["npz_sha256"]}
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
    """Run :func:`qsec.design.security_design` and :func:`qsec.design.conventional_design`.

    Nothing is written to ``data/gains``; a failed design raises ``RuntimeError`` (no
    stand-in is substituted for a design that was asked to be recomputed).
    """
    try:
        from . import design as design_step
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


def _legend_label(role: str, design: ObserverBasedDesign) -> str:
    text = design.label or design.name
    return f"{role} design [{design.name}, {design.status}]: {text}"


def _window(t: np.ndarray, start: float) -> np.ndarray:
    return t >= start - 1e-12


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
    t = df["t"].to_numpy()[:-1]
    late = _window(t, t_settle)
    rows = []
    for name in ("f_s", "f_a1", "f_a2", "f_a3", "f_a4"):
        true = df[name].to_numpy()[:-1]
        err = true - df[f"{name}_hat"].to_numpy()[:-1]
        rows.append({"signal": name, "rms_signal": np.sqrt(np.mean(true**2)),
                     "max_abs_error": np.max(np.abs(err)), "rms_error": np.sqrt(np.mean(err**2)),
                     "settling_time_s": t_settle,
                     "max_abs_error_after_settling": (np.max(np.abs(err[late]))
                                                      if late.any() else np.nan),
                     "rms_error_after_settling": (np.sqrt(np.mean(err[late]**2))
                                                  if late.any() else np.nan)})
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


def _monte_carlo(setup, designs, runs, seed, steps, say):
    rz = draw_realization(setup, runs=runs, seed=seed, steps=steps)
    per_run, summary = [], []
    finals = {}
    for role, (design, _) in designs.items():
        say(f"[reproduce] Monte Carlo: {runs} runs of the {role} design ({design.name})")
        res = simulate(setup, design, realization=rz, trajectories=False)
        table = res.summary()
        div = res.diverged
        for col in ("MISE_T", "MITSE_T", "MISE_O", "MITSE_O", "MISE_a", "MITSE_a"):
            table.loc[div, col] = np.nan          # partial sums of diverged runs mean nothing
        if not design.attack_states:
            table[["MISE_a", "MITSE_a"]] = np.nan
        table.insert(0, "role", role)
        per_run.append(table[["role", "run", "diverged", "divergence_step", "MISE_T", "MITSE_T",
                              "MISE_O", "MITSE_O", "MISE_a", "MITSE_a"]])
        finals[role] = table.set_index("run")
        ok = table.loc[~div]
        row = {"role": role, "design": design.name, "runs": runs, "seed": seed,
               "diverged_runs": int(div.sum())}
        for col in ("MISE_T", "MISE_O"):
            vals = ok[col].to_numpy()
            row.update({f"{col}_mean": vals.mean() if vals.size else np.nan,
                        f"{col}_p05": np.percentile(vals, 5) if vals.size else np.nan,
                        f"{col}_median": np.median(vals) if vals.size else np.nan,
                        f"{col}_p95": np.percentile(vals, 95) if vals.size else np.nan,
                        f"{col}_max": vals.max() if vals.size else np.nan})
        summary.append(row)
    both = ~(finals["security"]["diverged"] | finals["conventional"]["diverged"])
    ratio = (finals["conventional"].loc[both, "MISE_T"]
             / finals["security"].loc[both, "MISE_T"]).to_numpy()
    summary_frame = pd.DataFrame(summary)
    summary_frame["paired_runs_both_converged"] = int(both.sum())
    summary_frame["paired_MISE_T_ratio_median"] = np.median(ratio) if ratio.size else np.nan
    summary_frame["paired_MISE_T_ratio_p05"] = np.percentile(ratio, 5) if ratio.size else np.nan
    summary_frame["paired_MISE_T_ratio_p95"] = np.percentile(ratio, 95) if ratio.size else np.nan
    summary_frame["paired_fraction_conventional_worse"] = (np.mean(ratio > 1.0) if ratio.size
                                                           else np.nan)
    return pd.concat(per_run, ignore_index=True), summary_frame


# -------------------------------------------------------------------------- reproduce

def reproduce(out_dir="paper_figures", data_dir="data", seed: int = 0, runs_mc: int = 100,
              recompute_designs: bool = False, steps: int | None = None, progress=print,
              dpi: int = 110) -> dict:
    """Reproduce Figs. 3-13 of Section V and write the numbers behind them.

    Parameters
    ----------
    out_dir : str or Path
        Directory of the PNG figures (``fig03_attacks.png`` ... ``fig13_attack_mise_mitse.png``,
        see :data:`qsec.figures.FIGURE_FILE_NAMES`).
    data_dir : str or Path
        Holds ``gains/`` (read: :data:`DESIGN_FILES`) and ``reproduction/`` (written: CSV
        tables :data:`TABLE_NAMES` and ``manifest.json``).
    seed : int
        Seed of the realization; the figures show run 0, the Monte Carlo runs 0..runs_mc-1
        of the same seed (so its run 0 is the figures' run).
    runs_mc : int
        Monte Carlo runs per design (same realizations for both); 0 skips the Monte Carlo.
    recompute_designs : bool
        Run :func:`qsec.design.security_design` and :func:`qsec.design.conventional_design`
        (minutes) instead of loading ``data/gains``; nothing is stored, a failed design raises
        ``RuntimeError``.
    steps : int, optional
        Horizon in samples; default the paper's (6000, T = 60 s). Short horizons are for tests.
    progress : callable or None
        Receives one line of text per stage (``print`` by default; None for silence).
    dpi : int
        Resolution of the PNGs.

    Returns
    -------
    dict
        ``stand_ins_used`` (bool), ``designs`` (role -> name, status, source),
        ``final_MISE_T`` / ``final_MISE_O`` (role -> value), ``MISE_T_ratio``
        (conventional / security), ``paper_MISE_T_ratio``, ``monte_carlo`` (role ->
        diverged runs, median final MISE_T) or None, ``figures`` (paths), ``manifest`` (path).

    Raises
    ------
    ValueError
        Bad arguments, a stored design that does not match the setup, or a run of the
        figures' realization that diverged (nothing is plotted from a diverged run).
    RuntimeError
        A design asked for with ``recompute_designs`` failed.
    """
    seed = _check_int(seed, "seed", 0)
    runs_mc = _check_int(runs_mc, "runs_mc", 0)
    dpi = _check_int(dpi, "dpi", 10)
    if steps is not None:
        steps = _check_int(steps, "steps", 2)
    if progress is not None and not callable(progress):
        raise ValueError("progress: must be callable (e.g. print) or None")
    say = progress if progress is not None else (lambda _msg: None)
    out_dir, data_dir = Path(out_dir), Path(data_dir)
    setup = paper_setup()
    designs = _load_designs(setup, data_dir, recompute_designs, say)
    stand_ins = any(p["source"] == "stand-in" for _, p in designs.values())

    rz = draw_realization(setup, runs=1, seed=seed, steps=steps)
    say(f"[reproduce] simulating both designs on realization seed={seed}, {rz.steps} steps")
    results = {role: simulate(setup, d, realization=rz, trajectories=True)
               for role, (d, _) in designs.items()}
    for role, res in results.items():
        if res.diverged[0]:
            raise ValueError(f"{role}: design '{res.design_name}' diverged at step "
                             f"{int(res.divergence_step[0])} on realization seed={seed}; "
                             "refusing to draw figures of a diverged run")
    labels = tuple(_legend_label(role, designs[role][0]) for role in ("security", "conventional"))

    out_dir.mkdir(parents=True, exist_ok=True)
    figs = figures.paper_figures(results["security"], results["conventional"], labels=labels)
    fig_paths = []
    for stem, fig in figs.items():
        path = out_dir / f"{stem}.png"
        fig.savefig(path, dpi=dpi, metadata={"Software": None})
        fig_paths.append(str(path))
    say(f"[reproduce] wrote {len(fig_paths)} figures to {out_dir}")

    frames = {role: res.to_pandas(0) for role, res in results.items()}
    final = _final_metrics(results, designs, SETTLING_TIME_S)
    tables = {
        "designs": pd.DataFrame([{"role": role, "design": d.name, "status": d.status,
                                  "attack_states": d.attack_states, "rules_K": d.K1.shape[0],
                                  "rules_L": d.L.shape[0], "label": d.label, **prov}
                                 for role, (d, prov) in designs.items()]),
        "final_metrics": final,
        "comparison": _comparison(final),
        "errors": _errors(frames, SETTLING_TIME_S),
        "attack_estimation": _attack_estimation(frames["security"], SETTLING_TIME_S),
        "control_inputs": _control_inputs(frames),
        "network": _network(frames["security"], seed),
        "metric_curves": _metric_curves_table(results),
    }
    mc_summary = None
    if runs_mc > 0:
        tables["monte_carlo_runs"], tables["monte_carlo_summary"] = _monte_carlo(
            setup, designs, runs_mc, seed, steps, say)
        mc_summary = tables["monte_carlo_summary"]

    rep_dir = data_dir / "reproduction"
    rep_dir.mkdir(parents=True, exist_ok=True)
    for stale in TABLE_NAMES:                       # no leftovers from an earlier call
        if stale not in tables and (rep_dir / f"{stale}.csv").exists():
            (rep_dir / f"{stale}.csv").unlink()
    hashes = {f"{name}.csv": _write_csv(frame, rep_dir / f"{name}.csv")
              for name, frame in tables.items()}
    manifest = {
        "setup_hash": setup.hash(), "seed": seed, "steps": rz.steps, "runs_mc": runs_mc,
        "settling_time_s": SETTLING_TIME_S, "stand_ins_used": stand_ins,
        "designs": {role: {"name": d.name, "label": d.label, "status": d.status, **prov}
                    for role, (d, prov) in designs.items()},
        "tables": hashes, "figures": sorted(Path(p).name for p in fig_paths),
        "figures_dir": str(out_dir), "versions": _versions(),
    }
    manifest_path = rep_dir / MANIFEST_NAME
    manifest_path.write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n")
    say(f"[reproduce] wrote {len(hashes)} tables and {manifest_path}")

    cmp_ = tables["comparison"].set_index("quantity")
    summary = {
        "stand_ins_used": stand_ins,
        "designs": {role: {"name": d.name, "status": d.status, "source": prov["source"]}
                    for role, (d, prov) in designs.items()},
        "final_MISE_T": {r: float(v) for r, v in zip(final["role"], final["final_MISE_T"])},
        "final_MISE_O": {r: float(v) for r, v in zip(final["role"], final["final_MISE_O"])},
        "MISE_T_ratio": float(cmp_.loc["final_MISE_T", "ratio_conventional_over_security"]),
        "paper_MISE_T_ratio": PAPER_MISE_RATIO,
        "monte_carlo": None if mc_summary is None else {
            row.role: {"runs": int(row.runs), "diverged_runs": int(row.diverged_runs),
                       "MISE_T_median": float(row.MISE_T_median)}
            for row in mc_summary.itertuples()},
        "figures": fig_paths,
        "manifest": str(manifest_path),
    }
    if stand_ins:
        say("[reproduce] NOTE: stand-in designs were used; these are not the stored designs")
    return summary


# ----------------------------------------------------------------------------- loading

def _manifest(data_dir) -> tuple[Path, dict]:
    rep_dir = Path(data_dir) / "reproduction"
    path = rep_dir / MANIFEST_NAME
    if not path.exists():
        raise ValueError(f"data_dir: no {path}; run reproduce() first")
    return rep_dir, json.loads(path.read_text())


def load_table(name: str, data_dir="data") -> pd.DataFrame:
    """Read one stored reproduction table after checking its sha256 against the manifest.

    Parameters
    ----------
    name : str
        Table stem, one of :data:`TABLE_NAMES` (with or without ``.csv``).
    data_dir : str or Path

    Returns
    -------
    pandas.DataFrame

    Raises
    ------
    ValueError
        If the manifest does not list the table or the file's hash differs from it.
    """
    rep_dir, manifest = _manifest(data_dir)
    file = name if name.endswith(".csv") else f"{name}.csv"
    if file not in manifest["tables"]:
        raise ValueError(f"name: {file} is not in {rep_dir / MANIFEST_NAME} "
                         f"(tables: {sorted(manifest['tables'])})")
    path = rep_dir / file
    if not path.exists():
        raise ValueError(f"name: {path} is listed in the manifest but missing")
    digest = _sha256(path)
    if digest != manifest["tables"][file]:
        raise ValueError(f"{path}: sha256 {digest[:12]}... does not match the manifest's "
                         f"{manifest['tables'][file][:12]}...; the file was changed")
    return pd.read_csv(path)


def verify_reproduction(data_dir="data", setup: Setup | None = None) -> dict:
    """Check every table of the manifest (and the setup hash); return the manifest.

    Raises
    ------
    ValueError
        On a changed or missing table, or when the manifest's setup hash differs from
        ``setup.hash()`` (default :func:`qsec.paper_setup`).
    """
    _, manifest = _manifest(data_dir)
    setup = paper_setup() if setup is None else setup
    if manifest["setup_hash"] != setup.hash():
        raise ValueError(f"data_dir: reproduction made for setup {manifest['setup_hash'][:12]}..., "
                         f"current setup is {setup.hash()[:12]}...; rerun reproduce()")
    for file in manifest["tables"]:
        load_table(file, data_dir)
    return manifest
