"""Benchmark of the batched simulator against the python-control nlsys reference.

Cases (the paper's 60 s scenario, 6000 steps, 32-rule blending of the augmented models):
  1. one run, stand-in security design (common gains);
  2. one run, per-rule gains (32 distinct K1, K2, L: every operator blended);
  3. 1000 Monte Carlo runs, stand-in security design (no trajectories kept);
each beside the nlsys reference (``qsec.nlsys_loop``, ``control.input_output_response``),
which is not batched: its Monte Carlo time is measured on a few runs and scaled.

Targets on the 2-core machine: one run <= 0.5 s, 1000 runs <= 30 s, >= 10x the nlsys.
Usage:  python benchmarks/bench_simulate.py [--repeats 3] [--mc-runs 1000] [--nlsys-runs 2]
"""

import argparse
import statistics
import time

import numpy as np

import qsec
from qsec import nlsys_loop, standin
from qsec.gains import ObserverBasedDesign


def timed(fn, repeats):
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return statistics.median(out)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--mc-runs", type=int, default=1000)
    ap.add_argument("--nlsys-runs", type=int, default=1)
    ap.add_argument("--steps", type=int, default=None)
    a = ap.parse_args()
    setup = qsec.paper_setup()
    steps = a.steps or setup.horizon.steps
    base = standin.standin_security_design(setup)
    scale = 1.0 + 1e-3 * np.arange(32)[:, None, None]
    fuzzy_gains = ObserverBasedDesign("per_rule", base.K1 * scale, base.K2 * scale,
                                      np.repeat(base.L, 32, axis=0) * scale, True, base.lag)
    rz1 = qsec.draw_realization(setup, runs=1, seed=0, steps=steps)
    rows = []
    for name, des in (("one run, common gains", base), ("one run, 32-rule gains", fuzzy_gains)):
        t_engine = timed(lambda: qsec.simulate(setup, des, realization=rz1, trajectories=True),
                         a.repeats)
        t_ref = timed(lambda: nlsys_loop.simulate_nlsys(setup, des, rz1), min(3, a.repeats))
        rows.append((name, t_engine, t_ref))
    t_mc = timed(lambda: qsec.simulate(setup, base, runs=a.mc_runs, seed=0, steps=steps,
                                       trajectories=False), 1)
    rzn = qsec.draw_realization(setup, runs=a.nlsys_runs, seed=0, steps=steps)
    t0 = time.perf_counter()
    for r in range(a.nlsys_runs):
        nlsys_loop.simulate_nlsys(setup, base, rzn, run=r)
    t_ref_mc = (time.perf_counter() - t0) / a.nlsys_runs * a.mc_runs
    rows.append((f"{a.mc_runs} Monte Carlo runs", t_mc, t_ref_mc))
    print(f"steps per run: {steps}; medians of {a.repeats} repeats (nlsys: {min(3, a.repeats)} repeats; "
          f"Monte Carlo nlsys scaled from {a.nlsys_runs} run(s))")
    print(f"{'case':32s} {'qsec [s]':>10s} {'nlsys [s]':>11s} {'ratio':>8s}")
    for name, te, tr in rows:
        print(f"{name:32s} {te:10.3f} {tr:11.2f} {tr / te:8.1f}x")
    print("targets: one run <= 0.5 s, 1000 runs <= 30 s, ratio >= 10x for one run")


if __name__ == "__main__":
    main()
