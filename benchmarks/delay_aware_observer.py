"""The delay-aware observer (``qsec.ts.pdc_delayed_filter``) on the quadrotor (issue 23).

Run::

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/delay_aware_observer.py

The 12-state plant models of ``design_models(paper_setup()).conventional`` at the four
roll/pitch corners of the shipped design (rules 0, 2, 8, 10), the six measured outputs, the
stored ``ours_lmi`` tracking gain as K (u = -K x-hat, K = -K2 on the plant states), the
disturbance weights of ``benchmarks/bench_ts_lmi.py`` (process 0.3 I, sensor 0.1 I) and the
performance output z = x. For each delay law (both links; the paper's (0.05, 0, 2) and larger
uplink probabilities), two common observer gains:

* delay-free: ``pdc_hinf_filter`` from w to e (the default start of the delay-aware design);
* delay-aware: ``pdc_delayed_filter`` at that law.

Per gain and law: the common-P MS-BRL level rho (the certificate's LMI, ``networked_certificate``'s
``rho_lmi``; inf when the loop is not mean-square stable), the worst vertex mean-square spectral
radius, and the design's wall time and number of level SDPs. Prints JSON (progress on stderr);
writes nothing. Results: docs/reproduction/details/delay_aware.md.

``--plant seeded``: instead, the 5-state, 4-rule system of notebook 13
(``qsec.ts.examples.seeded_five_state``, K = ``pdc_dlqr(Q = I, R = I)``, the same w and z = x) at
notebook 13's laws ((0.1, 1, 1) on both links) and at uplink (0.2, 1, 2): the levels of the
``pdc_dlqe`` gain (G = I, QN = 0.1 I, RN = 0.01 I), the ``pdc_hinf_filter`` gain, the gain that
``pdc_delayed_filter`` finds for the loop without delays, and the delay-aware gain.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import control
import numpy as np

import qsec
from qsec.design.pdc import design_rules
from qsec.gains import load_design
from qsec.model.models import design_models
from qsec.ts import LmiError, TSModel, networked_loop, pdc_delayed_filter, pdc_hinf_filter
from qsec.ts.certificate import _level


def _assess(model, K, L, law):
    """(common-P level, worst vertex ms radius) of the loop with gains (K, L)."""
    loop = networked_loop(model, K, L, **law)
    radius = max(float(max(abs(np.linalg.eigvals(sum(
        q * np.kron(a, a) for q, a in zip(loop.probabilities, loop.A[v]))))))
        for v in range(loop.n_vertices))
    try:
        rho = _level(loop, range(loop.n_vertices), "level")[0]
    except LmiError:
        rho = float("inf")
    return rho, radius


def seeded():
    """The table of the 5-state system (module docstring)."""
    from qsec.ts import pdc_dlqe, pdc_dlqr
    from qsec.ts.examples import seeded_five_state
    plant = seeded_five_state()
    K = pdc_dlqr(plant, np.eye(5), np.eye(2))[0]
    w = dict(Bw=np.hstack([0.3 * np.eye(5), np.zeros((5, 2))]),
             Dw=np.hstack([np.zeros((2, 5)), 0.1 * np.eye(2)]), Cz=np.eye(5))
    gains = {"pdc_dlqe": pdc_dlqe(plant, np.eye(5), 0.1 * np.eye(5), 0.01 * np.eye(2))[0],
             "pdc_hinf_filter": pdc_hinf_filter(plant, w["Bw"], w["Dw"], np.eye(5))[0]}
    L, gamma, _, _ = pdc_delayed_filter(plant, K, **w)
    gains["loop-optimal at zero delay"] = L
    out = {"zero-delay level": gamma ** 2, "laws": {}}
    for key, down, up in (("(0.1, 1, 1) both", (0.1, 1, 1), (0.1, 1, 1)),
                          ("downlink (0.1, 1, 1), uplink (0.2, 1, 2)", (0.1, 1, 1), (0.2, 1, 2))):
        law = dict(w, downlink=down, uplink=up)
        row = {k: _assess(plant, K, g, law)[0] for k, g in gains.items()}
        t0 = time.perf_counter()
        try:
            _, gamma, _, info = pdc_delayed_filter(plant, K, **law)
            row["delay-aware"] = dict(rho=gamma ** 2, seconds=time.perf_counter() - t0,
                                      sdps=len(info))
        except LmiError as exc:
            row["delay-aware"] = {"error": str(exc)}
        out["laws"][key] = row
        print(key, json.dumps(row, default=float), file=sys.stderr)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--uplink", default="0.2,0.5",
                    help="uplink delay probabilities besides the paper's (comma list)")
    ap.add_argument("--max-steps", type=int, default=20, help="descent steps per law")
    ap.add_argument("--plant", default="quadrotor", choices=("quadrotor", "seeded"))
    args = ap.parse_args(argv)
    if args.plant == "seeded":
        print(json.dumps(seeded(), indent=1, default=float))
        return
    setup = qsec.paper_setup()
    net = setup.network
    conv = design_models(setup).conventional
    rules = design_rules(setup)
    model = TSModel([control.ss(conv.A[i], conv.B[i], conv.C[i], np.zeros((6, 4)), setup.h)
                     for i in rules])
    K = -load_design("data/gains/ours_lmi", setup).K2[0, :, :12][None]
    n, p = 12, 6
    w = dict(Bw=np.hstack([0.3 * np.eye(n), np.zeros((n, p))]),
             Dw=np.hstack([np.zeros((p, n)), 0.1 * np.eye(p)]), Cz=np.eye(n))
    down = (net.downlink_delay_probability, *net.downlink_delay_bounds)
    ups = [net.uplink_delay_probability] + [float(q) for q in args.uplink.split(",") if q]
    t0 = time.perf_counter()
    L_free = pdc_hinf_filter(model, w["Bw"], w["Dw"], np.eye(n), common=True)[0]
    out = {"rules": rules, "h": setup.h, "downlink": list(down),
           "delay_free_seconds": time.perf_counter() - t0, "laws": {}}
    for q in ups:
        law = dict(w, downlink=down, uplink=(q, *net.uplink_delay_bounds))
        key = f"uplink p={q:g} in {list(net.uplink_delay_bounds)}"
        row = {"delay-free": dict(zip(("rho", "ms_radius"), _assess(model, K, L_free, law)))}
        t0 = time.perf_counter()
        try:
            L, gamma, _, info = pdc_delayed_filter(model, K, common=True,
                                                   max_steps=args.max_steps, **law)
        except LmiError as exc:
            row["delay-aware"] = {"error": str(exc)}
        else:
            row["delay-aware"] = dict(zip(("rho", "ms_radius"), _assess(model, K, L, law)),
                                      seconds=time.perf_counter() - t0, sdps=len(info),
                                      levels=[i.objective for i in info],
                                      sdp_seconds=[i.seconds for i in info],
                                      lifted_side=int(networked_loop(model, K, L, **law).n_states),
                                      gain_change=float(np.linalg.norm(L - L_free)
                                                        / np.linalg.norm(L_free)))
        out["laws"][key] = row
        print(key, json.dumps(row, default=float), file=sys.stderr)
    print(json.dumps(out, indent=1, default=float))


if __name__ == "__main__":
    main()
