"""Command line: ``qsec reproduce``, ``qsec design``, ``qsec theorem3``, ``qsec observability``,
``qsec simulate``.

``qsec reproduce`` regenerates every figure of the paper (Figs. 3-13) into
``paper_figures/`` from the stored designs in ``data/gains/``, with the numbers behind
them in ``data/reproduction/``.
"""

from __future__ import annotations

import argparse
import sys


def _reproduce(args) -> int:
    from .reproduce import reproduce
    summary = reproduce(out_dir=args.out, data_dir=args.data, seed=args.seed,
                        runs_mc=args.runs_mc, recompute_designs=args.recompute_designs,
                        steps=args.steps)
    print(f"figures written to {args.out}")
    for key, value in summary.items():
        print(f"  {key}: {value}")
    return 0


def _design(argv) -> int:
    from .design import design_cli
    return int(design_cli(argv) or 0)


def _observability(args) -> int:
    from .observability import observability_report
    from .params import paper_setup
    report = observability_report(paper_setup())
    for key, value in report.summary().items():
        print(f"{key}: {value}")
    return 0


def _simulate(args) -> int:
    from . import simulate, standin
    from .params import paper_setup
    setup = paper_setup()
    design = standin.standin_security_design(setup)
    res = simulate(setup, design, runs=args.runs, seed=args.seed)
    table = res.summary()
    print(f"design: {design.label}")
    print(f"runs: {res.runs}, diverged: {int(res.diverged.sum())}")
    print(table[["MISE_T", "MISE_O", "MISE_a"]].describe().round(3).to_string())
    if args.csv:
        table.to_csv(args.csv, index=False)
    return 0


def main(argv=None) -> int:
    """Entry point of the ``qsec`` command."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "design":
        return _design(argv[1:])
    if argv and argv[0] == "sweep":
        from .sweep_cli import main as sweep_main
        return sweep_main(argv[1:])
    if argv and argv[0] == "theorem3":
        from .theorem3 import main as theorem3_main
        return int(theorem3_main(argv[1:]) or 0)
    parser = argparse.ArgumentParser(prog="qsec", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("reproduce", help="regenerate every figure (Figs. 3-13) and their numbers")
    p.add_argument("--out", default="paper_figures", help="figure directory (default paper_figures)")
    p.add_argument("--data", default="data", help="data directory (default data)")
    p.add_argument("--seed", type=int, default=0, help="seed of the realization (default 0)")
    p.add_argument("--runs-mc", type=int, default=100, help="Monte Carlo runs (default 100)")
    p.add_argument("--steps", type=int, default=None, help="steps (default: the paper's 6000)")
    p.add_argument("--recompute-designs", action="store_true",
                   help="run the design (minutes) instead of loading data/gains")
    p.set_defaults(func=_reproduce)
    sub.add_parser("design", help="design and certify the gains (see qsec design --help)")
    sub.add_parser("sweep", help="Monte Carlo sweep over a grid of Setup changes (qsec sweep --help)")
    sub.add_parser("theorem3", help="solve Theorem 3 as printed with SCS, M = 1 (see qsec theorem3 --help)")
    p = sub.add_parser("observability", help="Theorem 2 conditions and PBH test, all 32 rules")
    p.set_defaults(func=_observability)
    p = sub.add_parser("simulate", help="Monte Carlo of the stand-in design")
    p.add_argument("--runs", type=int, default=10)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--csv", default=None)
    p.set_defaults(func=_simulate)
    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
