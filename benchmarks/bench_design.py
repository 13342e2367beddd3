"""Benchmark: full design and certification of both designs (ours, conventional).

Run:  OMP_NUM_THREADS=1 python benchmarks/bench_design.py [--quick] [--out DIR]

Prints, per design, the wall time, the size of every problem solved (filter Riccati,
lifted loop / certificate LMI side and variables) and the outcome; at the end the total
wall time and the peak resident memory (issue 8 target: <= 5 min and <= 2 GiB together).
"""

import argparse
import resource
import sys
import time

from qsec import design
from qsec.model.params import paper_setup


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default=None, help="store the designs there (default: do not store)")
    args = ap.parse_args(argv)
    setup = paper_setup()
    t0 = time.perf_counter()

    def progress(msg):
        print(f"  [{time.perf_counter() - t0:7.1f} s] {msg}", flush=True)

    grid = design.QUICK_GRID if args.quick else None
    max_eval = 300 if args.quick else 3000
    rows = []
    for name, run in (("ours_security", lambda: design.security_design(
                          setup, grid=grid, max_eval=max_eval, progress=progress)),
                      ("conventional", lambda: design.conventional_design(
                          setup, max_eval=max_eval, progress=progress))):
        t1 = time.perf_counter()
        res = run()
        dt = time.perf_counter() - t1
        cert = res.report.get("certificate", {})
        size = cert.get("size", {})
        print(f"{name}: {dt:.1f} s; lifted loop {size.get('states')} states, "
              f"{size.get('inputs')} inputs, {size.get('outputs')} outputs, "
              f"{size.get('delay_modes')} delay modes, {size.get('vertices')} vertices; "
              f"certificate LMI side {size.get('lmi_side')}, {size.get('P_variables')} variables "
              f"in P; filter Riccati of order {12 + (20 if name == 'ours_security' else 0)}")
        if res.ok:
            print(f"  certified rho = {res.rho:.5g}, lower bound {cert['lower_bound']:.5g}, "
                  f"max eigenvalue {cert['max_eigenvalue']:.3e}")
        else:
            print(f"  FAILED ({res.stage}): {res.reason}; lower bound "
                  f"{cert.get('lower_bound', float('nan')):.5g}")
        if args.out:
            print(f"  stored {design.save_result(res, setup, args.out)}")
        rows.append((name, dt, res.ok))
    total = time.perf_counter() - t0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024 ** 2   # KiB -> GiB
    print(f"total wall time {total:.1f} s (target <= 300 s), peak memory {peak:.2f} GiB "
          f"(target <= 2 GiB)")
    return 0 if all(ok for _, _, ok in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
