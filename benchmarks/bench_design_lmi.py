"""Benchmark: LMI synthesis and certificate of both shipped LMI designs (issue 14).

Run:  OMP_NUM_THREADS=1 python benchmarks/bench_design_lmi.py [--threads N] [--out DIR]

Runs ``qsec.design.lmi_designs.lmi_security_design`` (``ours_lmi``) and
``pdc_conventional_design`` (``conventional_pdc``) one after the other in this process, as
``qsec design --lmi`` does, and prints per design: the wall time of the synthesis (every LMI:
problem, Clarabel status, iterations, seconds, PSD cone sides, scalar variables) and of the
certificate (vertices, certified rho, rigorous lower bound); at the end the total wall time and
the peak resident memory of the process (issue 14 target: both designs <= 10 min and <= 4 GiB),
with the CPU time of the process beside every wall time. ``--threads`` sets
:func:`qsec.ts.parallel.set_threads` (the certificate's independent loops on that many
threads, the numbers unchanged; default 1, the ledger's setting with one BLAS thread).
Stores nothing unless ``--out`` is given (then through ``qsec.design.save_result``); an
``--out`` inside the stored data, or one that already holds either design, is refused before
any work unless ``--force``. The exit status is 0 when both designs are certified.
"""

import argparse
import resource
import sys
import time

from qsec import design
from qsec.cli.paths import PathError, checked_output_dir
from qsec.design import lmi_designs
from qsec.model.params import paper_setup
from qsec.ts import parallel


NAMES = ("ours_lmi", "conventional_pdc")


def describe(name, res, seconds, cpu):
    """Print the synthesis and certificate records of one design result."""
    syn = res.report.get("synthesis", {})
    cert = res.report.get("certificate", {})
    print(f"{name}: {seconds:.1f} s in all (CPU {cpu:.1f} s)")
    for s in syn.get("solves", []):
        print(f"  LMI {s['problem']}: {s['status']}, {s['iterations']} iterations, "
              f"{s['seconds']:.1f} s, cones of side {list(s['cone_sides'])}, "
              f"{s['variables']} variables")
    size = cert.get("size", {})
    if res.ok:
        print(f"  certificate: {size.get('vertices')} vertices, certified rho = {res.rho:.5g}, "
              f"lower bound {cert.get('lower_bound', float('nan')):.5g}, "
              f"{cert.get('seconds', float('nan')):.1f} s")
    else:
        print(f"  FAILED ({res.stage}): {res.reason}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=None, help="store the designs there (default: do not)")
    ap.add_argument("--force", action="store_true", help="allow overwriting stored designs")
    ap.add_argument("--threads", type=int, default=1,
                    help="threads of the certificate's loops (no number changes; default 1)")
    args = ap.parse_args(argv)
    if args.threads < 1:
        ap.error(f"--threads: must be >= 1, got {args.threads}")
    parallel.set_threads(args.threads)
    if args.out:
        try:
            out = checked_output_dir(args.out, "--out", args.force)
        except PathError as exc:
            ap.error(str(exc))
        held = [n for n in NAMES if (out / f"{n}.json").exists()]
        if held and not args.force:
            ap.error(f"--out {args.out}: holds {held}; give another folder or --force")
    setup = paper_setup()
    t0, c0 = time.perf_counter(), time.process_time()

    def progress(msg):
        print(f"  [{time.perf_counter() - t0:7.1f} s] {msg}", flush=True)

    oks = []
    for name, run in (("ours_lmi", lmi_designs.lmi_security_design),
                      ("conventional_pdc", lmi_designs.pdc_conventional_design)):
        t1, c1 = time.perf_counter(), time.process_time()
        res = run(setup, progress=progress)
        describe(name, res, time.perf_counter() - t1, time.process_time() - c1)
        if args.out and res.ok:
            print(f"  stored {design.save_result(res, setup, args.out)}")
        oks.append(res.ok)
    total, cpu = time.perf_counter() - t0, time.process_time() - c0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024 ** 2   # KiB -> GiB
    print(f"total wall time {total:.1f} s (target <= 600 s), CPU {cpu:.1f} s on "
          f"{args.threads} thread(s), peak memory {peak:.2f} GiB (target <= 4 GiB)")
    return 0 if all(oks) else 1


if __name__ == "__main__":
    sys.exit(main())
