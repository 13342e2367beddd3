"""The certified level of each stored design beside the best certifiable (issue 14, item 6).

For every stored design: the level rho of its shipped certificate and the bracket of a
continuation from it toward the rigorous lower bound (:func:`qsec.certify.continuation_common_P`):
the lowest level proven by :func:`qsec.certify.verify_certificate` (extended precision) and the
levels tried and not proven below it. The search runs on the distinct vertices; the best P is
proven once more at every vertex of the design (``proven_all_vertices``).

``python -m qsec.report.brackets --force`` writes ``data/design/certificate_brackets.csv``, its
manifest (with each design's history of levels and the certificate's sha256) and the P's in
``certificate_brackets.npz``, about 15 minutes of one core per design; ``--update --designs
NAME ...`` recomputes those rows only.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from qsec import certify
from qsec.gains import load_certificate, load_design, read_manifest
from qsec.model.params import Setup, paper_setup
from qsec.report.sweeps import (_regenerate_cli, _regeneration_parser, load_table_arrays,
                                refuse_existing, save_table_arrays)

__all__ = ["BRACKET_TABLE", "BRACKET_DESIGNS", "BRACKET_COLUMNS", "design_bracket",
           "regenerate_brackets", "load_brackets", "main"]

BRACKET_TABLE = Path("data/design/certificate_brackets.csv")
BRACKET_DESIGNS = ("ours_security", "conventional", "ours_lmi", "conventional_pdc")
BRACKET_COLUMNS = ["design", "lower_bound", "shipped_rho", "shipped_factor", "best_proven_rho",
                   "best_factor", "first_unproven_rho", "first_unproven_factor",
                   "lowest_unproven_rho", "within_1_25", "vertices", "all_vertices",
                   "proven_all_vertices", "levels", "evaluations", "stopped", "seconds"]
TARGET_FACTOR = 1.25
"""The factor over the rigorous lower bound asked for (issue 14)."""


def design_loops(setup: Setup, design):
    """The lifted loops of a design's certificate: (all vertices, distinct vertices)."""
    plant_rules, ctl_rules = certify.certificate_vertices(design, 32)
    full = certify.lifted_loop(setup, design, vertices=plant_rules, controller_rules=ctl_rules)
    first, _ = certify.distinct_rules(full)
    return full, certify.select_vertices(full, first)


def design_bracket(setup: Setup, name: str, gains_dir="data/gains",
                   budget_seconds: float = 900.0, max_eval: int = 500,
                   progress=None) -> tuple:
    """The bracket of one stored design: (table row, best P, history).

    Parameters
    ----------
    setup : Setup
    name : str
        Stored design in ``gains_dir`` (its certificate and its manifest's ``lower_bound``).
    gains_dir : str or Path
    budget_seconds : float
        Of the continuation (:func:`qsec.certify.continuation_common_P`).
    max_eval : int
        Evaluations of the search per level.
    progress : callable, optional

    Returns
    -------
    (dict, ndarray, list of dict)
    """
    t0 = time.perf_counter()
    stem = Path(gains_dir) / name
    design = load_design(stem, setup)
    P0, rho0 = load_certificate(stem)
    lb = float(read_manifest(stem.with_suffix(".json"))["lower_bound"])
    full, loop = design_loops(setup, design)
    res = certify.continuation_common_P(loop, P0, rho0, lb, budget_seconds=budget_seconds,
                                        max_eval=max_eval, progress=progress)
    again = certify.verify_certificate(full, res["P"], res["rho"], congruence="P",
                                       precision="extended")
    fu = res["first_unproven_rho"]
    row = {"design": name, "lower_bound": lb, "shipped_rho": float(rho0),
           "shipped_factor": float(rho0) / lb, "best_proven_rho": res["rho"],
           "best_factor": res["factor"], "first_unproven_rho": np.nan if fu is None else fu,
           "first_unproven_factor": np.nan if fu is None else fu / lb,
           "lowest_unproven_rho": (np.nan if res["lowest_unproven_rho"] is None
                                   else res["lowest_unproven_rho"]),
           "within_1_25": bool(again.passed and res["factor"] <= TARGET_FACTOR),
           "vertices": int(loop.n_vertices), "all_vertices": int(full.n_vertices),
           "proven_all_vertices": bool(again.passed), "levels": len(res["history"]) - 1,
           "evaluations": int(res["evaluations"]), "stopped": res["stopped"],
           "seconds": time.perf_counter() - t0}
    history = [{k: (None if isinstance(v, float) and not np.isfinite(v) else v)
                for k, v in h.items()} for h in res["history"]]
    return row, res["P"], history


def regenerate_brackets(path=BRACKET_TABLE, gains_dir="data/gains", force: bool = False,
                        designs=None, budget_seconds: float = 900.0, max_eval: int = 500,
                        update: bool = False, progress=None) -> Path:
    """Recompute the stored bracket table, its P's (.npz) and its manifest (about an hour).

    Parameters
    ----------
    path : str or Path
    gains_dir : str or Path
    force : bool
        Overwrite an existing table.
    designs : sequence of str, optional
        The designs to compute, each stored in ``gains_dir`` (default: those of
        :data:`BRACKET_DESIGNS` that are stored there).
    budget_seconds, max_eval : float, int
        Of each design's continuation.
    update : bool
        Recompute only ``designs`` and keep the other stored rows (the budget must be the
        stored one).
    progress : callable(str), optional

    Raises
    ------
    ValueError
        ``force``: when ``path`` exists and ``force`` is False (nothing is computed);
        ``update``: no stored table, or a budget other than the stored one; ``designs``: a
        named design not stored in ``gains_dir``.
    """
    import pandas as pd
    path = refuse_existing(path, force)
    refuse_existing(path.with_suffix(".npz"), force)
    setup = paper_setup()
    rows, Ps, histories, npz_sha, cert_sha = {}, {}, {}, {}, {}
    if update:
        if not path.exists():
            raise ValueError(f"update: {path} does not exist; regenerate it whole")
        table, old, arrays = load_table_arrays(path)
        if (old["budget_seconds"], old["max_eval_per_level"]) != (float(budget_seconds),
                                                                  int(max_eval)):
            raise ValueError(f"update: budget ({budget_seconds}, {max_eval}) differs from the "
                             f"stored ({old['budget_seconds']}, {old['max_eval_per_level']})")
        for rec in table.to_dict("records"):
            name = rec["design"]
            rows[name] = rec
            Ps[f"P_{name}"], Ps[f"rho_{name}"] = arrays[f"P_{name}"], arrays[f"rho_{name}"]
            histories[name] = old["histories"][name]
            npz_sha[name] = old["design_npz_sha256"][name]
            cert_sha[name] = old.get("certificate_sha256", {}).get(name)
    missing = [d for d in designs or () if not (Path(gains_dir) / f"{d}.json").exists()]
    if missing:
        raise ValueError(f"designs: {missing} not stored in {gains_dir}")
    todo = [d for d in (designs or BRACKET_DESIGNS) if (Path(gains_dir) / f"{d}.json").exists()]
    for name in todo:
        if progress is not None:
            progress(f"brackets: {name}")
        row, P, hist = design_bracket(setup, name, gains_dir, budget_seconds, max_eval,
                                      progress)
        manifest = read_manifest(Path(gains_dir) / f"{name}.json")
        rows[name], histories[name] = row, hist
        Ps[f"P_{name}"], Ps[f"rho_{name}"] = P, np.array(row["best_proven_rho"])
        npz_sha[name], cert_sha[name] = manifest["npz_sha256"], manifest["certificate_sha256"]
    order = [d for d in BRACKET_DESIGNS if d in rows] + [d for d in rows
                                                          if d not in BRACKET_DESIGNS]
    manifest = {"setup_hash": setup.hash(), "designs": order,
                "design_npz_sha256": {d: npz_sha[d] for d in order},
                "certificate_sha256": {d: cert_sha[d] for d in order},
                "budget_seconds": float(budget_seconds), "max_eval_per_level": int(max_eval),
                "target_factor": TARGET_FACTOR, "histories": {d: histories[d] for d in order},
                "method": "continuation from the shipped certificate: geometric steps on "
                          "rho / lower_bound (half the log gap, halved on failure), L-BFGS "
                          "warm-started at the last proven P, each level proven by "
                          "verify_certificate (extended precision) at the distinct vertices; "
                          "the best P proven again at every vertex"}
    table = pd.DataFrame([rows[d] for d in order], columns=BRACKET_COLUMNS)
    return save_table_arrays(table, path, manifest, Ps)


def load_brackets(path=BRACKET_TABLE):
    """The stored table, its manifest and its P's, checked against the manifest.

    Returns
    -------
    (pandas.DataFrame, dict, dict)
        The table, the manifest, and {design: (P, rho)} read without pickle.

    Raises
    ------
    ValueError
        As :func:`qsec.report.sweeps.load_table_arrays`.
    """
    table, manifest, arrays = load_table_arrays(path)
    Ps = {d: (arrays[f"P_{d}"], float(arrays[f"rho_{d}"])) for d in manifest["designs"]}
    return table, manifest, Ps


def main(argv=None) -> int:
    """``python -m qsec.report.brackets --force``: regenerate the stored table."""
    ap = _regeneration_parser("brackets", BRACKET_TABLE)
    ap.add_argument("--designs", nargs="*", default=None)
    ap.add_argument("--budget-seconds", type=float, default=900.0)
    ap.add_argument("--max-eval", type=int, default=500,
                    help="evaluations of the search per level (the stored table: 500)")
    ap.add_argument("--update", action="store_true",
                    help="recompute only --designs, keep the other stored rows")
    args = ap.parse_args(argv)
    if args.update and not args.designs:
        ap.error("argument --update: name the designs to recompute with --designs")
    return _regenerate_cli("brackets", args.out, lambda: regenerate_brackets(
        args.out, args.gains_dir, force=args.force, designs=args.designs,
        budget_seconds=args.budget_seconds, max_eval=args.max_eval, update=args.update,
        progress=lambda m: print(m, flush=True)))


if __name__ == "__main__":
    raise SystemExit(main())
