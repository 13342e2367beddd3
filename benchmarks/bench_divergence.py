"""Benchmark: runs lost in a 1000-run Monte Carlo of the paper's scenario (issue 8, target 1).

Run:  python benchmarks/bench_divergence.py [--runs 1000] [--seed 0]

Flies the stored designs (``data/gains``) on the same seeded realizations and prints, per design,
how many runs the simulator declared diverged, which ones and when (target for ours_security: 0).
Not a unit test: it takes about 10-30 s per design.
"""

import argparse
from pathlib import Path

import numpy as np

import qsec
from qsec.gains import load_design

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    setup = qsec.paper_setup()
    worst = 0
    for name in ("ours_security", "conventional"):
        d = load_design(ROOT / "data" / "gains" / name, setup)
        res = qsec.simulate(setup, d, runs=args.runs, seed=args.seed)
        lost = np.flatnonzero(res.diverged)
        when = [f"run {int(r)} at {res.t[int(res.divergence_step[r])]:.2f} s" for r in lost]
        print(f"{name}: {lost.size} of {args.runs} runs lost (seed {args.seed})"
              + (": " + ", ".join(when) if lost.size else ""))
        if name == "ours_security":
            worst = lost.size
    print("target: 0 of 1000 for ours_security:", "met" if worst == 0 else f"MISSED ({worst} lost)")
    return 0 if worst == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
