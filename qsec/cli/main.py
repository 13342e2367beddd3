"""Command line: ``qsec reproduce``, ``qsec design``, ``qsec theorem3``, ``qsec observability``,
``qsec simulate``.

``qsec reproduce`` regenerates every figure of the paper (Figs. 3-13) into
``paper_figures/`` from the stored designs in ``data/gains/``, with the numbers behind
them in ``data/reproduction/`` (a table is rewritten only when its values change);
``--ledger`` then rewrites the generated block of the ledger and ``--notebooks``
re-executes every numbered notebook in place.

``qsec simulate --design NAME`` flies a stored design (``data/gains/NAME``) or the
stand-in (``standin``) on the setup the design carries (the paper's for the shipped
designs), changed by ``--set FIELD=VALUE`` (the flown plant; the design keeps its models).
A simulation that would not fit in memory is refused before it starts, naming the numbers.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from qsec.cli.args import OneLineParser, int_at_least
from qsec.cli.paths import (PathError, checked_input_dir, checked_output_dir, checked_output_file,
                            inside_repository)
from qsec.cli.setups import (STANDIN_DESIGN, apply_sets, describe_setup, load_cli_design,
                              parse_sets)

_REPO = Path(__file__).resolve().parents[2]


def _fail(command: str, exc: Exception) -> int:
    print(f"qsec {command}: error: {exc}", file=sys.stderr)
    return 2


def _reproduce(args) -> int:
    # lazy: the pipeline imports the whole package; `qsec --help` should not wait for it
    from qsec.model.params import paper_setup
    from qsec.report.reproduce import execute_notebooks, refresh_ledger, reproduce
    from qsec.simulation.budget import check_simulation_size
    steps = paper_setup().horizon.steps if args.steps is None else args.steps
    try:
        # the Monte Carlo's memory first: it is the largest simulation of the pipeline
        check_simulation_size(args.runs_mc, steps, trajectories=args.runs_mc <= 20,
                              what="--runs-mc x --steps")
        checked_input_dir(args.data, "--data", must_contain=("gains",))
        checked_output_dir(args.out, "--out", force=args.force,
                           allowed=(_REPO / "paper_figures", Path("paper_figures")))
        # the stored references are the default run's: another run must not overwrite them
        changed = [f"--{name.replace('_', '-')} {value}" for name, value, default in
                   (("seed", args.seed, 0), ("runs_mc", args.runs_mc, 100),
                    ("steps", args.steps, None)) if value != default
                   and not (name == "steps" and value == steps == paper_setup().horizon.steps)]
        if changed and not args.force:
            for option, path in (("--data", args.data), ("--out", args.out)):
                if inside_repository(path):
                    raise PathError(f"{changed[0]}: not the stored run, whose tables and figures "
                                    f"{option} {path} holds; give --data and --out outside the "
                                    "repository, or --force")
    except ValueError as exc:      # PathError included
        return _fail("reproduce", exc)
    summary = reproduce(out_dir=args.out, data_dir=args.data, seed=args.seed,
                        runs_mc=args.runs_mc, recompute_designs=args.recompute_designs,
                        steps=args.steps)
    print(f"figures written to {args.out}")
    for key, value in summary.items():
        print(f"  {key}: {value}")
    root = Path(args.data).resolve().parent
    if args.ledger:
        refresh_ledger(root, data_dir=args.data)
    if args.notebooks:
        execute_notebooks(root)
    return 0


def _observability(args) -> int:
    from qsec.model.observability import observability_report
    from qsec.model.params import paper_setup
    report = observability_report(paper_setup())
    for key, value in report.summary().items():
        print(f"{key}: {value}")
    return 0


def _simulate(args) -> int:
    from qsec.simulation import simulate
    from qsec.simulation.budget import check_simulation_size
    from qsec.model.params import paper_setup
    try:
        sets = parse_sets(args.set)
        if args.name is not None and not args.name.strip():
            raise ValueError("--name '': give a label for the run")
        steps = paper_setup().horizon.steps if args.steps is None else args.steps
        check_simulation_size(args.runs, steps, what="--runs x --steps")
        csv = None if args.csv is None else checked_output_file(args.csv, "--csv", args.force)
        checked_input_dir(args.data, "--data", must_contain=("gains",))
        design, carried = load_cli_design(Path(args.data) / "gains", args.design)
        setup = apply_sets(carried, sets)
        if args.steps is None and setup.horizon.steps != steps:
            check_simulation_size(args.runs, setup.horizon.steps, what="--runs x steps")
    except ValueError as exc:
        return _fail("simulate", exc)
    label = design.name if args.name is None else args.name
    res = simulate(setup, design, runs=args.runs, seed=args.seed, steps=args.steps,
                   trajectories=False)
    table = res.summary()
    print(f"design: {design.name} ({design.status}): {design.label}")
    print(f"setup: {describe_setup(setup)}"
          + (f" (flown; the design's models: {describe_setup(carried)})" if sets else ""))
    if args.name is not None:
        print(f"name: {label}")
    print(f"runs: {res.runs}, seed: {args.seed}, steps: {res.t.size - 1}, "
          f"diverged: {int(res.diverged.sum())}")
    # a design without attack states estimates no attack: no MISE_a to show
    shown = ["MISE_T", "MISE_O"] + (["MISE_a"] if design.attack_states else [])
    print(table[shown].describe().round(3).to_string())
    if csv is not None:
        table.insert(0, "design", label)
        table.to_csv(csv, index=False)
        print(f"per-run table written to {args.csv}")
    return 0


def main(argv=None) -> int:
    """Entry point of the ``qsec`` command."""
    argv = list(sys.argv[1:] if argv is None else argv)
    # these parse their own arguments (and import their machinery only when run)
    command = argv[0] if argv else None
    if command == "design":
        from qsec.cli.design import design_cli as run
    elif command == "sweep":
        from qsec.cli.sweep import main as run
    elif command == "theorem3":
        from qsec.cli.theorem3 import main as run
    if command in ("design", "sweep", "theorem3"):
        return int(run(argv[1:]) or 0)
    parser = OneLineParser(prog="qsec", description=__doc__,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("reproduce", help="regenerate every figure (Figs. 3-13) and their numbers")
    p.add_argument("--out", default="paper_figures",
                   help="figure directory (default paper_figures)")
    p.add_argument("--data", default="data", help="data directory (default data)")
    p.add_argument("--seed", type=int_at_least(0), default=0,
                   help="seed of the realization (default 0)")
    p.add_argument("--runs-mc", type=int_at_least(1), default=100,
                   help="Monte Carlo runs (default 100)")
    p.add_argument("--steps", type=int_at_least(1), default=None,
                   help="steps (default: the paper's 6000)")
    p.add_argument("--force", action="store_true",
                   help="allow --out inside data/ or the package, and a non-default --seed, "
                        "--runs-mc or --steps with --data/--out inside the repository")
    p.add_argument("--recompute-designs", action="store_true",
                   help="run the design (minutes) instead of loading data/gains")
    p.add_argument("--ledger", action="store_true",
                   help="then rewrite the ledger's generated block and assemble REPRODUCTION.md")
    p.add_argument("--notebooks", action="store_true",
                   help="then re-execute every numbered notebook in place (needs the test extra)")
    p.set_defaults(func=_reproduce)
    sub.add_parser("design", help="design and certify the gains (see qsec design --help)")
    sub.add_parser("sweep",
                   help="Monte Carlo sweep over a grid of Setup changes (qsec sweep --help)")
    sub.add_parser("theorem3",
                   help="solve Theorem 3 as printed with SCS, M = 1 (see qsec theorem3 --help)")
    p = sub.add_parser("observability", help="Theorem 2 conditions and PBH test, all 32 rules")
    p.set_defaults(func=_observability)
    p = sub.add_parser("simulate", help="Monte Carlo of a stored design on the paper's scenario")
    p.add_argument("--design", default="ours_security",
                   help=f"stored design data/gains/NAME, or '{STANDIN_DESIGN}' "
                        "(default ours_security)")
    p.add_argument("--data", default="data", help="data directory (default data)")
    p.add_argument("--runs", type=int_at_least(1), default=10,
                   help="Monte Carlo runs (default 10)")
    p.add_argument("--seed", type=int_at_least(0), default=0, help="seed (default 0)")
    p.add_argument("--steps", type=int_at_least(1), default=None,
                   help="steps (default: the paper's 6000)")
    p.add_argument("--csv", default=None,
                   help="write the per-run table to this new CSV file (not inside data/)")
    p.add_argument("--force", action="store_true",
                   help="allow --csv over an existing file or inside data/")
    p.add_argument("--set", action="append", metavar="FIELD=VALUE",
                   help="fly a changed plant: Setup.with_changes field and one value (repeat; "
                        "the syntax of qsec sweep --grid, e.g. quadrotor__mass=2.2); the design "
                        "keeps the models of the setup it carries")
    p.add_argument("--name", default=None,
                   help="label of this run in the output and the CSV (default: the design's name)")
    p.set_defaults(func=_simulate)
    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
