"""Numerical confirmation of Theorem 3's verdict with SCS (minutes; not run in CI).

Solves the as-printed LMIs (36)-(39) for the smallest faithful instances (M = 1, hover
model): without attack states, with attack states at d = 0 and at the paper's d = 3,
plus the two synthetic instances used by the tests. Each instance runs in its own
process (so the recorded peak memory is its own) through ``python -m qsec theorem3``
and writes ``data/theorem3/scs_<name>.json``.

Usage (2 shared cores here: one thread each, in the background)::

    OMP_NUM_THREADS=1 python benchmarks/theorem3_scs.py [name ...]

names: synthetic_attack synthetic_stable no_attack d0 d3 (default: all, in this order).
"""

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "data" / "theorem3"
INSTANCES = {
    "synthetic_attack": ["--synthetic", "attack"],
    "synthetic_stable": ["--synthetic", "stable"],
    "no_attack": ["--lag", "3", "--no-attack-states"],
    "d0": ["--lag", "0"],
    "d3": ["--lag", "3"],
}


def main(names):
    OUT.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ)
    env.setdefault("OMP_NUM_THREADS", "1")
    for name in names or list(INSTANCES):
        if name not in INSTANCES:
            raise SystemExit(f"unknown instance {name!r}; choose from {list(INSTANCES)}")
        cmd = [sys.executable, "-m", "qsec", "theorem3", *INSTANCES[name],
               "--out", str(OUT / f"scs_{name}.json"), "--force"]
        print(" ".join(cmd), flush=True)
        subprocess.run(cmd, check=True, env=env, cwd=ROOT)


if __name__ == "__main__":
    main(sys.argv[1:])
