"""``qsec design``: run both designs, certify them, store the gains and ``data/design``.

``--set FIELD=VALUE`` (repeated) designs for a changed setup, which the stored manifest records
(``setup_changes``: :mod:`qsec.cli.setups`); such a design needs its own ``--name``, since a
shipped name stores only the setup it ships with.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

from qsec.cli.args import OneLineParser, int_at_least, number_at_least
from qsec.cli.paths import PathError, checked_output_dir
from qsec.cli.setups import apply_sets, checked_design_name, parse_sets, record_setup, with_lag
from qsec.design import (CONVENTIONAL_TARGET_FACTOR, QUICK_GRID, SECURITY_TARGET_FACTOR,
                         conventional_design, lmi_security_design, pdc_conventional_design,
                         save_result, security_design)
from qsec.design.yaw import YAW_POINTS, yaw_security_design
from qsec.model.params import paper_setup
from qsec.report.ablation import design_tables, save_design_tables

__all__ = ["design_cli"]


def _rule_list(text):
    """``'0,3,11'`` -> [0, 3, 11]: distinct rule indices in [0, 31]."""
    try:
        rules = [int(x) for x in text.split(",")]
    except ValueError:
        rules = None
    if rules is None or not all(0 <= r < 32 for r in rules):
        raise argparse.ArgumentTypeError(f"comma-separated integers in [0, 31], got {text!r}")
    if len(set(rules)) != len(rules):
        raise argparse.ArgumentTypeError(f"distinct rules in [0, 31], got {text!r}")
    return rules


def _parser() -> argparse.ArgumentParser:
    """The ``qsec design`` argument parser."""
    ap = OneLineParser(prog="qsec design", description="run both designs, certify them, "
                                                       "store the gains and data/design")
    ap.add_argument("--which", choices=("ours", "conventional", "both"), default="both")
    ap.add_argument("--rules", default=None, type=_rule_list,
                    help="comma-separated distinct rule indices in [0, 31] (default: all 32)")
    ap.add_argument("--lag", type=int_at_least(0), default=None,
                    help="lag order d of the attack models")
    ap.add_argument("--out", default="data/gains",
                    help="gains folder (default data/gains: stored data, needs --force)")
    ap.add_argument("--force", action="store_true",
                    help="allow writing into data/ (replacing the stored designs)")
    ap.add_argument("--quick", action="store_true", help="small grids")
    ap.add_argument("--no-save", action="store_true")
    ap.add_argument("--target-factor", type=number_at_least(1.0), default=None,
                    help="common-P search at this multiple of the rigorous lower bound (default: "
                         f"SECURITY_TARGET_FACTOR = {SECURITY_TARGET_FACTOR:g} for ours, "
                         f"CONVENTIONAL_TARGET_FACTOR = {CONVENTIONAL_TARGET_FACTOR:g} for the "
                         "conventional design)")
    ap.add_argument("--max-eval", type=int_at_least(1), default=None,
                    help="evaluation budget of the common-P search (default 3000)")
    ap.add_argument("--tables-only", action="store_true",
                    help="only recompute data/design (ablation, scorecard, bound) from the "
                         "stored gains")
    ap.add_argument("--observer", choices=("kalman", "hinf"), default="kalman",
                    help="security observer: Kalman weights that fly the nonlinear plant "
                         "(default) or the H-infinity filter grid synthesis")
    ap.add_argument("--lmi", action="store_true",
                    help="gains from LMIs (Clarabel), stored as ours_lmi (common gains) and "
                         "conventional_pdc (PDC gains) (qsec.design.lmi_designs)")
    ap.add_argument("--tracking-delays", choices=("free", "downlink"), default="free",
                    help="with --lmi: the tracking LMI delay-free (default, the stored "
                         "designs) or carrying the setup's downlink delay law "
                         "(qsec.ts.pdc_delayed_dlqr; minutes); the observer LMI stays "
                         "delay-free")
    ap.add_argument("--yaw", choices=("hover", "yaw"), default=None,
                    help="gains scheduled on the yaw premise (fuzzy.yaw_points = (0, pi/2)), "
                         "stored as ours_yaw, with the observer gain at hover or per yaw point "
                         "(qsec.design.yaw)")
    ap.add_argument("--set", action="append", metavar="FIELD=VALUE",
                    help="design for a changed setup: Setup.with_changes field and one value "
                         "(repeat; the syntax of qsec sweep --grid, e.g. quadrotor__mass=2.2)")
    ap.add_argument("--name", default=None,
                    help="store the design under this name (needed for a changed setup; a "
                         "shipped name stores only the setup it ships with); one design: "
                         "with --which ours or conventional, or --yaw")
    return ap


def _renamed(res, name: str):
    """The design result ``res`` under ``name`` (its gains' name too: the file stem is it)."""
    if res.ok:
        return dataclasses.replace(res, design=dataclasses.replace(res.design, name=name))
    gains = dict(res.gains)
    if gains.get("design") is not None:
        gains["design"] = dataclasses.replace(gains["design"], name=name)
    return dataclasses.replace(res, name=name, gains=gains)


def _max_eval(args) -> int:
    """``--max-eval``, default 300 with ``--quick``, else 3000."""
    return (300 if args.quick else 3000) if args.max_eval is None else args.max_eval


def _default_names(args) -> list[str]:
    """The names the requested designs are stored under by default."""
    if args.yaw:
        return ["ours_yaw" if args.yaw == "hover" else "ours_yaw_observer"]
    names = {"ours": "ours_lmi" if args.lmi else "ours_security",
             "conventional": "conventional_pdc" if args.lmi else "conventional"}
    return [names[w] for w in (("ours", "conventional") if args.which == "both"
                               else (args.which,))]


def design_cli(argv: list[str] | None = None) -> int:
    """``qsec design``: run the designs, print progress and results, store them.

    Parameters
    ----------
    argv : list of str, optional
        The arguments after ``design`` (``qsec design --help`` lists them).

    Returns
    -------
    int
        0 when every requested design is certified, 1 otherwise.
    """
    ap = _parser()
    args = ap.parse_args(argv)
    if args.yaw and (args.lmi or args.rules is not None or args.observer != "kalman"
                     or args.lag is not None):
        ap.error("argument --yaw: takes none of --lmi, --rules, --observer, --lag")
    if args.lmi and (args.rules is not None or args.observer != "kalman"):
        ap.error("argument --lmi: the LMI designs take neither --rules nor --observer")
    if args.tracking_delays != "free" and not args.lmi:
        ap.error("argument --tracking-delays: only the --lmi designs take it")
    if args.tracking_delays != "free" and args.name is None and not args.no_save:
        # the shipped ours_lmi / conventional_pdc are the delay-free designs
        ap.error("argument --tracking-delays: downlink gains are not the shipped designs; "
                 "give --name (with --which ours or conventional) or --no-save")
    if args.tables_only and (args.set or args.lag is not None or args.name is not None):
        ap.error("argument --tables-only: recomputes the tables of the stored designs of the "
                 "paper setup; takes no --set, --lag or --name")
    if args.name is not None and not args.yaw and args.which == "both":
        ap.error("argument --name: names one design; give --which ours or --which conventional")
    if args.rules is not None and args.which != "conventional":
        # certify_design's mismatch check blends all rules; say so now, not after minutes
        ap.error("argument --rules: ours checks the membership mismatch over all 32 rules; "
                 "--rules needs --which conventional")
    try:
        # every argument checked before minutes of work: the setup, the names it is stored
        # under, the gains folder and data/design beside it
        setup = apply_sets(paper_setup(), parse_sets(args.set))
        if args.yaw:
            setup = setup.with_changes(fuzzy__yaw_points=YAW_POINTS)
        if args.lag is not None:
            setup = with_lag(setup, args.lag)
        if not args.no_save:
            for default in _default_names(args):
                checked_design_name(args.name, default, setup)
            # the string as given: Path('') is '.', an empty --out must be seen
            for folder in (args.out, Path(args.out).parent / "design"):
                checked_output_dir(folder, "--out", force=args.force)
    except (PathError, ValueError) as exc:
        ap.error(str(exc))
    rules = args.rules
    t0 = time.perf_counter()

    def progress(msg):
        print(f"[{time.perf_counter() - t0:7.1f} s] {msg}", flush=True)

    if args.tables_only:
        tables = design_tables(setup, data_dir=Path(args.out).parent, progress=progress)
        if not args.no_save:
            save_design_tables(tables, setup, Path(args.out).parent / "design")
            print(f"  stored {Path(args.out).parent / 'design'}")
        return 0
    if args.yaw:
        return _yaw_design(args, setup, progress)
    grid = QUICK_GRID if args.quick else None
    max_eval = _max_eval(args)
    opts = {} if args.target_factor is None else {"target_factor": float(args.target_factor)}
    status = 0
    todo = ("ours", "conventional") if args.which == "both" else (args.which,)
    for which in todo:
        if args.lmi:
            design = lmi_security_design if which == "ours" else pdc_conventional_design
            res = design(setup, max_eval=max_eval, progress=progress, certify_options=opts,
                         tracking_delays=args.tracking_delays)
        elif which == "ours":
            res = security_design(setup, vertices=rules, grid=grid, max_eval=max_eval,
                                  progress=progress, observer=args.observer,
                                  certify_options=opts)
        else:
            res = conventional_design(setup, vertices=rules, max_eval=max_eval, progress=progress,
                                      observer=args.observer)
        if res.ok:
            c = res.report["certificate"]
            v = c["verified"]
            mm = c.get("mismatch")
            print(f"{res.design.name}: certified rho = {res.rho:.5g} (lower bound "
                  f"{c['lower_bound']:.5g}, ratio {c['tightness']:.3f}); proven at every rule, "
                  f"worst lambda_max / norm {v['worst_equilibrated_relative']:.2e} in P^(-1/2) "
                  f"coordinates (error bound {v['max_error_bound_relative']:.1e})"
                  + ("" if mm is None else f"; membership mismatch {mm['delta']}: "
                     f"{'covered' if mm['passed'] else 'NOT covered'} ({mm['proven_vertices']} "
                     f"of {mm['vertices']} vertices proven)"))
        else:
            print(f"{res.name}: FAILED at {res.stage}: {res.reason}")
            status = 1
        if not args.no_save:
            print(f"  stored {_store(res, setup, args)}")
    if (status == 0 and not args.no_save and args.which == "both" and args.observer == "kalman"
            and not args.lmi and setup.hash() == paper_setup().hash()):
        tables = design_tables(setup, data_dir=Path(args.out).parent, progress=progress)
        save_design_tables(tables, setup, Path(args.out).parent / "design")
        print(f"  stored {Path(args.out).parent / 'design'} (ablation, scorecard, bound)")
    return status


def _store(res, setup, args) -> Path:
    """Save ``res`` (under ``--name`` if given) with its setup recorded in the manifest."""
    if args.name is not None:
        res = _renamed(res, args.name)
    path = save_result(res, setup, args.out)
    if path.suffix == ".json" and not path.name.endswith(".failed.json"):
        record_setup(path, setup)
    return path


def _yaw_design(args, setup, progress) -> int:
    """``qsec design --yaw``: ours_yaw on the setup with the yaw premise."""
    max_eval = _max_eval(args)
    res = yaw_security_design(setup, observer=args.yaw, target_factor=args.target_factor,
                              max_eval=max_eval, progress=progress)
    if res.ok:
        print(f"{res.design.name}: certified rho = {res.rho:.5g} on the relaxed yaw loop "
              f"(lower bound {res.report['certificate']['lower_bound']:.5g})")
    else:
        print(f"{res.name}: FAILED at {res.stage}: {res.reason}")
    if not args.no_save:
        print(f"  stored {_store(res, setup, args)} (its manifest records the setup, "
              f"with fuzzy__yaw_points={YAW_POINTS})")
    return 0 if res.ok else 1
