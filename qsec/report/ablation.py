"""The design ablation and the rho-versus-flight frontier (ours, beyond the paper).

Each row of :func:`ablation_table` changes one thing on the way from the first shipped design
to the present one and measures what Section V shows (the scorecard over a Monte Carlo of the
paper's scenario) beside a rigorous lower bound on the certified rho (the mean-system bound at
the four corner rules: any certificate over all rules is at least this). :func:`design_tables`
stores the design-level tables of ``data/design`` and :func:`design_markdown` prints them for
the ledger. The setup's models are built once per call and passed down.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from qsec import certify
from qsec import design
from qsec.gains import load_design
from qsec.model.fuzzy import FuzzyBases, approximation_errors, approximation_errors_along
from qsec.model.models import DesignModels, design_models
from qsec.model.params import FuzzyParams, Setup
from qsec.report.scorecard import (SCORECARD_TARGETS, grade_mismatch, premise_coverage,
                                   scenario_scorecard)
from qsec.report.sweeps import _sha256
from qsec.simulation import simulate

__all__ = ["ablation_designs", "corner_lower_bound", "ablation_table", "design_tables",
           "save_design_tables", "load_design_tables", "DESIGN_TABLES", "design_markdown",
           "frozen_stability", "ledger_number", "flown_grade_mismatch"]

SHIPPED_DESIGNS = ("ours_security", "conventional")
"""Stems of the shipped designs in ``<data_dir>/gains/`` that the design tables measure."""
_NAN = float("nan")


def _models(setup: Setup, models: DesignModels | None) -> DesignModels:
    """``models`` checked against ``setup``, or built from it."""
    return design_models(setup) if models is None else models.check_setup(setup)


def corner_lower_bound(setup: Setup, gains, n_freq: int = 60, *,
                       models: DesignModels | None = None) -> float:
    """Largest mean-system bound (squared H-infinity norm) over the four corner rules.

    A valid lower bound on any common-P level over all rules (the corners are among them);
    ``inf`` when the delay-mean loop is unstable at a corner. ``models``: the setup's
    :class:`~qsec.model.models.DesignModels` (default built here).
    """
    models = _models(setup, models)
    loop = certify.lifted_loop(setup, gains, models=models.augmented(gains.attack_states),
                               vertices=design.design_vertices(setup))
    return float(max(certify.mean_system_hinf(loop, v, n_freq)[0] for v in range(loop.n_vertices)))


def ablation_designs(setup: Setup, *, models: DesignModels | None = None) -> list:
    """The ablation steps: (label, gains). Gains are uncertified (analysis only)."""
    models = _models(setup, models)
    prev, new = design.PREVIOUS_OBSERVER_WEIGHTS, design.SECURITY_OBSERVER_WEIGHTS
    slow_torque = dict(prev, torque_increment_std=new["torque_increment_std"],
                       yaw_torque_increment_std=new["yaw_torque_increment_std"])

    def gains(observer_weights, lqr_weights=None):
        return design.kalman_security_gains(setup, observer_weights, lqr_weights,
                                            models=models)[0]

    return [
        ("first shipped: previous Kalman weights, stand-in LQR", gains(prev, "standin")),
        ("+ slow torque-attack estimation (torque stds of the new weights)",
         gains(slow_torque, "standin")),
        ("+ all new Kalman weights (thrust, f_s, v, per-output noise)",
         gains(new, "standin")),
        ("+ new tracking LQR (first screen)", gains(new, design.PREVIOUS_TRACKING_WEIGHTS)),
        ("+ tracking LQR re-screened for x/y tracking = shipped ours_security gains", gains(new)),
    ]


def ablation_table(setup: Setup, runs: int = 100, seed: int = 0, steps: int | None = None, *,
                   models: DesignModels | None = None):
    """One row per ablation step: Section V scorecard (Monte Carlo) and the corner lower bound.

    Parameters
    ----------
    setup : Setup
        The shipped setup (its operating-point box defines the coverage).
    runs, seed, steps
        Monte Carlo of the paper's scenario (the same draws for every row).
    models : DesignModels, optional
        The models of ``setup``; default built here.

    Returns
    -------
    pandas.DataFrame
    """
    models = _models(setup, models)
    printed = setup.with_changes(fuzzy=FuzzyParams.printed())
    rows = []
    for label, gains in ablation_designs(setup, models=models):
        res = simulate(setup, gains, runs=runs, seed=seed, steps=steps, trajectories=True)
        sc = scenario_scorecard(res)
        sc.pop("coverage")
        ok = ~res.diverged
        cov_printed = (premise_coverage(printed, res.x[ok], res.t)["all"] if ok.any()
                       else float("nan"))
        rows.append({"step": label,
                     "rho_lower_bound_corners": corner_lower_bound(setup, gains, models=models),
                     **{k: v for k, v in sc.items() if k != "fs_rms_after_10s"},
                     "premise_coverage_printed_box": cov_printed})
    return pd.DataFrame(rows)


DESIGN_TABLES = ("ablation", "scorecard", "frozen_stability")


def frozen_stability(setup: Setup, gains, pairs: bool = True, *,
                     models: DesignModels | None = None):
    """Mean-square stability of every frozen loop: each distinct rule and (plant, observer) pair.

    Decided by :meth:`qsec.certify.SecondMomentOperator.is_mean_square_stable`; necessary for a
    certificate, not sufficient (the switching loop needs one P for all of them).

    Returns
    -------
    pandas.DataFrame
        design, plant_rule, observer_rule, ms_stable, residual, min_eig_P.
    """
    augmented = _models(setup, models).augmented(gains.attack_states)
    full = certify.lifted_loop(setup, gains, models=augmented)
    first, _ = certify.distinct_rules(full)
    rules = [int(full.vertices[v]) for v in first]
    combos = [(i, i) for i in rules] + ([(i, j) for i in rules for j in rules if i != j]
                                        if pairs else [])
    loop = certify.lifted_loop(setup, gains, models=augmented, vertices=[i for i, _ in combos],
                               observer_rules=[j for _, j in combos])
    Ws = (np.sqrt(loop.h) * loop.W,)         # the Wiener term of the lifted loop, every vertex
    rows = []
    for v, (i, j) in enumerate(combos):
        ok, P, res = certify.SecondMomentOperator(loop.A[v], loop.probabilities,
                                                  Ws).is_mean_square_stable()
        rows.append({"design": gains.name, "plant_rule": i, "observer_rule": j,
                     "ms_stable": bool(ok), "residual": float(res),
                     "min_eig_P": (float(np.linalg.eigvalsh(P)[0]) if P is not None
                                   else float("nan"))})
    return pd.DataFrame(rows)


def design_tables(setup: Setup, runs: int = 100, seed: int = 0, data_dir="data",
                  progress=None, steps: int | None = None, *,
                  models: DesignModels | None = None) -> dict:
    """The design-level tables behind REPRODUCTION.md 'Design' and notebook 03.

    'ablation' (:func:`ablation_table`), 'scorecard' (the shipped designs against
    :data:`SCORECARD_TARGETS`, with the fuzzy approximation errors along the flights),
    'frozen_stability' (:func:`frozen_stability`) and 'architecture_bound'
    (:func:`qsec.design.architecture_lower_bound`, a dict).
    """
    models = _models(setup, models)
    say = progress or (lambda msg: None)
    say("design tables: ablation")
    tables = {"ablation": ablation_table(setup, runs=runs, seed=seed, steps=steps, models=models)}
    rows, shipped = [], {}
    box = approximation_errors(setup).measured
    bases = FuzzyBases(setup)
    for name in SHIPPED_DESIGNS:
        say(f"design tables: scorecard of {name}")
        shipped[name] = load_design(f"{data_dir}/gains/{name}", setup)
        rows.append(_scorecard_row(setup, name, shipped[name], runs, seed, steps, box, bases))
    say("design tables: frozen-loop mean-square stability")
    tables["frozen_stability"] = pd.concat(
        [frozen_stability(setup, shipped[n], models=models) for n in SHIPPED_DESIGNS],
        ignore_index=True)
    targets = {"design": "target", **SCORECARD_TARGETS}
    tables["scorecard"] = pd.DataFrame(rows + [targets])
    say("design tables: architecture lower bound")
    tables["architecture_bound"] = design.architecture_lower_bound(setup, models=models)
    return tables


def _scorecard_row(setup: Setup, name: str, gains, runs: int, seed: int, steps: int | None,
                   box, bases: FuzzyBases) -> dict:
    """One shipped design's row of the 'scorecard' table: a Monte Carlo of the scenario."""
    res = simulate(setup, gains, runs=runs, seed=seed, steps=steps, trajectories=True)
    sc = scenario_scorecard(res)
    cov = sc.pop("coverage")
    flown = approximation_errors_along(res.x[~res.diverged], setup).measured
    ok = ~res.diverged
    gm = grade_mismatch(setup, res.x[ok], res.xhat[ok], res.t,
                        delta=design.CHECKED_GRADE_MISMATCH, bases=bases)
    return {"design": name, **sc, **{f"coverage_{k}": v for k, v in cov.items() if k not in
                                     ("all", "max_abs")},
            "eps1_box": box[0], "eps2_box": box[1], "eps1_flown": flown[0], "eps2_flown": flown[1],
            **{f"grade_mismatch_within_{k}": v["within"] for k, v in gm.items()},
            **{f"grade_mismatch_max_{k}_{q}": m for k, v in gm.items()
               for q, m in v["max"].items() if k == "after_10s"}}


def flown_grade_mismatch(setup: Setup, gains, runs: int = 100, seed: int = 0,
                         steps: int | None = None, delta=None,
                         after=(1.0, 5.0, 10.0)) -> dict:
    """The plant/observer premise-grade mismatch along a Monte Carlo of the scenario.

    The measurement behind a certificate's ``mismatch`` bound:
    :func:`qsec.report.scorecard.grade_mismatch` over the flying runs of the scorecard's draws.

    Returns
    -------
    dict
        'runs', 'diverged' and the entries of ``grade_mismatch`` ('after_<t>s',
        'whole_flight': 'max' per premise, with ``delta`` also 'within').
    """
    if int(runs) < 1:
        raise ValueError(f"runs: must be >= 1, got {runs}")
    res = simulate(setup, gains, runs=int(runs), seed=seed, steps=steps, trajectories=True)
    ok = ~res.diverged
    gm = grade_mismatch(setup, res.x[ok], res.xhat[ok], res.t, delta=delta, after=after,
                        whole_flight=True)
    return {"runs": int(runs), "diverged": int(res.diverged.sum()), **gm}


def save_design_tables(tables: dict, setup: Setup, out_dir="data/design") -> dict:
    """Write the tables as CSV/JSON with a manifest of sha256 digests (no pickle)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    texts = {f"{name}.csv": tables[name].to_csv(index=False, float_format="%.12g")
             for name in DESIGN_TABLES}
    texts["architecture_bound.json"] = json.dumps(tables["architecture_bound"], indent=2,
                                                  sort_keys=True) + "\n"
    digests = {}
    for fname, text in texts.items():
        (out / fname).write_text(text)
        digests[fname] = _sha256(out / fname)
    manifest = {"setup_hash": setup.hash(), "sha256": digests}
    (out / "manifest.json").write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n")
    return manifest


def load_design_tables(setup: Setup, out_dir="data/design") -> dict:
    """Load what :func:`save_design_tables` wrote, checking digests and the setup hash.

    Raises
    ------
    ValueError
        A file changed since it was written, or the tables belong to another setup.
    """
    out = Path(out_dir)
    manifest = json.loads((out / "manifest.json").read_text())
    if manifest.get("setup_hash") != setup.hash():
        raise ValueError(f"{out}: stored for another setup; regenerate with qsec design")
    for fname, digest in manifest["sha256"].items():
        if _sha256(out / fname) != digest:
            raise ValueError(f"{out / fname}: sha256 does not match the manifest")
    tables = {name: pd.read_csv(out / f"{name}.csv") for name in DESIGN_TABLES}
    bound = json.loads((out / "architecture_bound.json").read_text())
    bound["per_rule"] = {int(k): v for k, v in bound["per_rule"].items()}
    tables["architecture_bound"] = bound
    return tables


def ledger_number(value) -> str:
    """A number as the ledger prints it (3 significant digits, thousands separated, — for NaN)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        return str(value)
    if not np.isfinite(v):
        return "—"
    if abs(v) >= 1000:
        return f"{v:,.0f}"
    if v != 0 and abs(v) < 1e-3:
        return f"{v:.2e}"
    return f"{v:.3g}"


SCORECARD_ROWS = (
    ("diverged", "runs lost (of 100, seed 0)", "≤"),
    ("fs_error_ratio_after_10s", "f_s RMS error / RMS of f_s, after 10 s", "≤"),
    ("fa1_error_rms_after_10s", "f_a,1 RMS error after 10 s (N)", "≤"),
    ("tracking_rms_after_10s_x", "tracking RMS after 10 s, x (m)", "≤"),
    ("tracking_rms_after_10s_y", "tracking RMS after 10 s, y (m)", "≤"),
    ("tracking_rms_after_10s_z", "tracking RMS after 10 s, z (m)", "≤"),
    ("mise_t_ratio_60_10", "MISE_T(60 s) / MISE_T(10 s), median", "≤"),
    ("mise_a_ratio_60_50", "MISE_a(60 s) / MISE_a(50 s), median", "≤"),
    ("premise_coverage_after_1s", "samples after 1 s with all premises in the box", "≥"),
)


def design_markdown(setup: Setup, data_dir="data") -> str:
    """The ledger's generated design block: targets, certificates, bounds, ablation.

    Reads ``data/design`` (:func:`load_design_tables`) and the certificate reports stored in
    the manifests of ``data/gains`` (:func:`qsec.gains.load_design`).
    """
    tables = load_design_tables(setup, f"{data_dir}/design")
    lines = (_scorecard_lines(tables["scorecard"].set_index("design")) + [""]
             + _certificate_lines(setup, data_dir) + [""]
             + _frozen_lines(tables["frozen_stability"])
             + ["", _bound_line(tables["architecture_bound"]), ""]
             + _ablation_lines(tables["ablation"]))
    return "\n".join(lines)


def _md_row(cells) -> str:
    """One markdown table row of ``cells``."""
    return "| " + " | ".join(str(c) for c in cells) + " |"


def _scorecard_lines(sc) -> list:
    """The scorecard against the targets, the measured epsilons and the grade mismatch."""
    lines = [_md_row(["quantity (flight target)", "target", "`ours_security`", "`conventional`",
                      "met (ours)"]), "|---|---|---|---|---|"]
    for key, text, sense in SCORECARD_ROWS:
        tgt = float(sc.loc["target", key])
        ours = float(sc.loc["ours_security", key])
        conv = float(sc.loc["conventional", key])
        met = ours <= tgt if sense == "≤" else ours >= tgt
        lines.append(_md_row([text, f"{sense} {ledger_number(tgt)}", ledger_number(ours),
                              ledger_number(conv), "yes" if met else "**no**"]))
    rows = [("eps1_box", "ε1 over the box (paper 0.05)"),
            ("eps1_flown", "ε1 along the 100 flights"),
            ("eps2_box", "ε2 over the box (paper 0.08)"),
            ("eps2_flown", "ε2 along the 100 flights")]
    rows += [(f"grade_mismatch_within_after_{a}s", f"samples after {a} s with plant/observer "
              f"grade mismatch within the checked δ = {list(design.CHECKED_GRADE_MISMATCH)}")
             for a in ("1", "5", "10") if f"grade_mismatch_within_after_{a}s" in sc.columns]
    for key, text in rows:
        lines.append(_md_row([text, "—", ledger_number(sc.loc["ours_security", key]),
                              ledger_number(sc.loc["conventional", key]), "—"]))
    return lines


def _certificate_lines(setup: Setup, data_dir) -> list:
    """One row per shipped design from the certificate report stored in its manifest."""
    lines = ["| design | certified ρ (one P) | rigorous lower bound (mean system) | ρ / bound | "
             "paper | proof at the 32 rules: worst λ_max / ‖Φ‖ in P^(-1/2) coordinates "
             "(error bound) | membership mismatch covered | unrestricted double sum "
             "(δ = 1) | max eigenvalue / ‖Φ‖, original "
             "coordinates | survives ‖ΔP‖ / ‖P‖ ≤ |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for name in SHIPPED_DESIGNS:
        c = load_design(f"{data_dir}/gains/{name}", setup).info.get("certificate", {})
        if not c.get("ok"):
            mm = c.get("mismatch")
            mtxt = (f"δ = {mm['delta']}: {mm['proven_vertices']} of {mm['vertices']} vertices "
                    "proven" if mm and mm.get("proven_vertices") is not None else "—")
            lines.append(_md_row([f"`{name}`", f"not certified: {c.get('reason', '?')}",
                                  ledger_number(c.get("lower_bound", _NAN)), "—", 10, "—", mtxt,
                                  "—", "—", "—"]))
            continue
        lines.append(_certified_line(name, c))
    return lines


def _certified_line(name: str, c: dict) -> str:
    """The certificate row of a certified design (its stored report ``c``)."""
    pairs = c.get("pairs", {})
    ptxt = (f"{pairs.get('proven', '?')} of {pairs['count']} pairs proven "
            f"(max eigenvalue {ledger_number(pairs['max_eigenvalue'])})" if pairs else "—")
    pert = c.get("perturbation", {})
    ver = c.get("verified", {})
    vtxt = (f"{'proven' if ver.get('passed') else 'NOT proven'}: "
            f"{ledger_number(ver.get('worst_equilibrated_relative', _NAN))} "
            f"({ledger_number(ver.get('max_error_bound_relative', _NAN))})" if ver else "—")
    mm = c.get("mismatch")
    mtxt = (f"δ = {mm['delta'][1:]} (φ, φ̇, θ, θ̇): "
            f"{'covered' if mm['passed'] else '**not covered**'}, "
            f"{mm['proven_vertices']} of {mm['vertices']} vertices proven" if mm else
            "not checked (plant and observer on the same rule only)")
    return _md_row([f"`{name}`", ledger_number(c["rho"]), ledger_number(c["lower_bound"]),
                    f"{c['rho'] / c['lower_bound']:.3f}", 10, vtxt, mtxt, ptxt,
                    ledger_number(c.get("max_eigenvalue_relative_to_norm", _NAN)),
                    f"{ledger_number(pert.get('relative', _NAN))} normwise; −r P ⪯ ΔP ⪯ r P for "
                    f"r = {ledger_number(pert.get('relative_to_P', _NAN))}"])


def _frozen_lines(fz) -> list:
    """One bullet per design: its frozen loops that are mean-square stable."""
    lines = []
    for name, grp in fz.groupby("design", sort=False):
        same = grp[grp.plant_rule == grp.observer_rule]
        mixed = grp[grp.plant_rule != grp.observer_rule]
        lines.append(f"- `{name}`: frozen loops mean-square stable (decided, residual ≤ "
                     f"{ledger_number(grp.residual.max())}) at "
                     f"{int(same.ms_stable.sum())}/{len(same)} distinct rules and "
                     f"{int(mixed.ms_stable.sum())}/{len(mixed)} plant/observer pairs "
                     "(necessary for a certificate, not sufficient).")
    return lines


def _bound_line(ab: dict) -> str:
    """The architecture's lower bound on rho, valid for every gain."""
    return (f"**Every-gain** lower bound on ρ — {ab['scope']}: "
            f"ρ ≥ {ledger_number(ab['lower_bound'])} (rule {ab['argmax_rule']}), against the "
            f"paper's ρ = 10.")


def _ablation_lines(abl) -> list:
    """The ablation table: one row per step."""
    lines = ["| ablation step (100 runs, seed 0, shipped box) | ρ lower bound (corners) | lost | "
             "tracking RMS x / y / z (m) | f_s err / RMS | f_a,1 err (N) | MISE_T 60/10 | "
             "MISE_a 60/50 | coverage (shipped box / printed box) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in abl.itertuples():
        rms = (r.tracking_rms_after_10s_x, r.tracking_rms_after_10s_y, r.tracking_rms_after_10s_z)
        lines.append(_md_row([
            r.step, ledger_number(r.rho_lower_bound_corners), int(r.diverged),
            " / ".join(ledger_number(v) for v in rms), ledger_number(r.fs_error_ratio_after_10s),
            ledger_number(r.fa1_error_rms_after_10s), ledger_number(r.mise_t_ratio_60_10),
            ledger_number(r.mise_a_ratio_60_50), f"{ledger_number(r.premise_coverage_after_1s)} / "
            f"{ledger_number(r.premise_coverage_printed_box)}"]))
    return lines
