"""Benchmark of ``qsec.sweep``: in-process, on a 1-worker and on a 2-worker local dask cluster.

A 2 x 2 grid (noise std x uplink delay probability) of the stored ``ours_security`` design,
``--runs`` runs a point, the paper's 6000 steps. The tables are checked to be identical bit
for bit. Prints times and ratios to the in-process sweep (the machine is shared: repeat).
Usage:  python benchmarks/bench_sweep.py [--runs 100]
"""

import argparse
import time
from pathlib import Path

import pandas as pd
from distributed import Client, LocalCluster

import qsec
from qsec.gains import load_design

ROOT = Path(__file__).resolve().parents[1]
GRID = {"noise__measurement_noise_std": [0.01, 0.03],
        "network__uplink_delay_probability": [0.05, 0.3]}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=100)
    a = ap.parse_args()
    setup = qsec.paper_setup()
    design = load_design(ROOT / "data" / "gains" / "ours_security", setup)
    qsec.simulate(setup, design, steps=10)                      # compile / load the cache
    t0 = time.perf_counter()
    serial = qsec.sweep(setup, design, GRID, a.runs, seed=0)
    rows = [("in-process", time.perf_counter() - t0)]
    for workers in (1, 2):
        with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                          host="127.0.0.1", dashboard_address=None) as cluster, \
                Client(cluster) as client:
            client.run(lambda: qsec.simulate(qsec.paper_setup(), design, steps=10))  # warm workers
            t0 = time.perf_counter()
            table = qsec.sweep(setup, design, GRID, a.runs, seed=0, client=client)
            rows.append((f"LocalCluster, {workers} worker(s)", time.perf_counter() - t0))
        pd.testing.assert_frame_equal(serial, table, check_exact=True)
    n = len(serial)
    print(f"sweep: 4 grid points x {a.runs} runs = {n} runs of 6000 steps; tables identical")
    print(f"{'where':28s} {'time [s]':>9s} {'runs/s':>8s} {'speed-up':>9s}")
    for name, t in rows:
        print(f"{name:28s} {t:9.2f} {n / t:8.1f} {rows[0][1] / t:8.2f}x")


if __name__ == "__main__":
    main()
