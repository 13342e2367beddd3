"""Benchmark of the compiled engine against the numpy engine it replaced and the nlsys reference.

Cases (the paper's 60 s scenario, 6000 steps, stored ``ours_security`` design):
  1. one run, common gains (as stored);
  2. one run, 32 rule-dependent gains (K1, K2, L scaled by 1 + 1e-3 i: every entry differs);
  3./4. 1000 Monte Carlo runs (no trajectories kept) of each.
Columns: the engine; today's numpy engine of commit d57192d (``git archive`` into a temporary
directory and run in a subprocess, so the package keeps one engine); the python-control nlsys
reference (``qsec.simulation.nlsys_loop``, not batched: its Monte Carlo time is one run x runs). The old
engine's per-rule Monte Carlo is measured on ``--old-mc-runs`` runs and scaled.

Targets (issue 9): one run >= 40x the nlsys reference, 1000 runs <= 10 s, for both gain kinds.
The machine is shared: read the ratios, and repeat.
Usage:  python benchmarks/bench_simulate.py [--repeats 5] [--mc-runs 1000] [--old-commit d57192d]
"""

import argparse
import json
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

import qsec
from qsec.simulation import nlsys_loop

ROOT = Path(__file__).resolve().parents[1]

CASES = textwrap.dedent('''
    import json, statistics, sys, time
    import numpy as np
    import qsec
    from qsec.gains import ObserverBasedDesign, load_design

    def designs(root):
        setup = qsec.paper_setup()
        base = load_design(f"{root}/data/gains/ours_security", setup)
        scale = 1.0 + 1e-3 * np.arange(32)[:, None, None]
        per_rule = ObserverBasedDesign("per_rule", base.K1 * scale, base.K2 * scale,
                                       np.repeat(base.L, 32, axis=0) * scale, True, base.lag)
        return setup, {"common": base, "per_rule": per_rule}

    def timed(fn, repeats):
        out = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            fn()
            out.append(time.perf_counter() - t0)
        return statistics.median(out)

    def measure(root, repeats, mc_runs, steps):
        setup, ds = designs(root)
        rz1 = qsec.draw_realization(setup, runs=1, seed=0, steps=steps)
        qsec.simulate(setup, ds["common"], realization=rz1)          # warm-up (compilation)
        out = {}
        for name, d in ds.items():
            out[f"one/{name}"] = timed(lambda: qsec.simulate(setup, d, realization=rz1,
                                                             trajectories=True), repeats)
            runs = mc_runs[name]
            t = timed(lambda: qsec.simulate(setup, d, runs=runs, seed=0, steps=steps,
                                            trajectories=False), 1)
            out[f"mc/{name}"] = t * mc_runs["total"] / runs
        return out
''')


def old_engine_times(commit, repeats, mc_runs, steps):
    """Times of the engine at ``commit``, in a subprocess on a ``git archive`` of its package."""
    with tempfile.TemporaryDirectory() as tmp:
        archive = subprocess.run(["git", "archive", commit, "qsec"], cwd=ROOT, check=True,
                                 capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", tmp], input=archive, check=True)
        script = CASES + textwrap.dedent(f'''
            print(json.dumps(measure({str(ROOT)!r}, {repeats}, {mc_runs!r}, {steps})))
        ''')
        out = subprocess.run([sys.executable, "-c", script], cwd=tmp, check=True,
                             capture_output=True, text=True, env={"PYTHONPATH": tmp, "PATH": ""})
        return json.loads(out.stdout.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--mc-runs", type=int, default=1000)
    ap.add_argument("--old-mc-runs", type=int, default=100,
                    help="runs of the old engine's per-rule Monte Carlo (scaled to --mc-runs)")
    ap.add_argument("--old-commit", default="d57192d")
    ap.add_argument("--steps", type=int, default=None)
    a = ap.parse_args()
    setup = qsec.paper_setup()
    steps = a.steps or setup.horizon.steps
    namespace = {}
    exec(CASES, namespace)
    new = namespace["measure"](str(ROOT), a.repeats,
                               {"common": a.mc_runs, "per_rule": a.mc_runs, "total": a.mc_runs},
                               steps)
    old = old_engine_times(a.old_commit, a.repeats, {"common": a.mc_runs, "per_rule": a.old_mc_runs,
                                                     "total": a.mc_runs}, steps)
    _, designs = namespace["designs"](str(ROOT))
    rz1 = qsec.draw_realization(setup, runs=1, seed=0, steps=steps)
    ref = {}
    for name, d in designs.items():
        ref[f"one/{name}"] = namespace["timed"](lambda: nlsys_loop.simulate_nlsys(setup, d, rz1), 3)
        ref[f"mc/{name}"] = ref[f"one/{name}"] * a.mc_runs
    print(f"steps per run: {steps}; medians of {a.repeats} repeats (nlsys: 3; nlsys Monte Carlo = "
          f"one run x {a.mc_runs}; old per-rule Monte Carlo scaled from {a.old_mc_runs} runs)")
    print(f"{'case':34s} {'engine [s]':>11s} {'old [s]':>9s} {'nlsys [s]':>10s} "
          f"{'old/engine':>11s} {'nlsys/engine':>13s}")
    labels = {"one/common": "one run, common gains", "one/per_rule": "one run, 32-rule gains",
              "mc/common": f"{a.mc_runs} runs, common gains",
              "mc/per_rule": f"{a.mc_runs} runs, 32-rule gains"}
    for key, label in labels.items():
        print(f"{label:34s} {new[key]:11.3f} {old[key]:9.2f} {ref[key]:10.1f} "
              f"{old[key] / new[key]:10.1f}x {ref[key] / new[key]:12.0f}x")
    print("targets: one run >= 40x nlsys; 1000 runs <= 10 s (both gain kinds)")


if __name__ == "__main__":
    main()
