"""The screen that chose the shipped weights (qsec.design.TRACKING_WEIGHTS, SECURITY_OBSERVER_WEIGHTS).

Not a unit test and not run by CI (tens of minutes): a random search in log space over the LQR and
Kalman weights of the security design, scored on the *nonlinear* plant in the paper's scenario
(10 seeded runs each), followed by a local search around the best point; the winner is re-measured
on 100 runs. The score is the sum of the relative misses of the issue-8 targets
(:data:`qsec.report.scorecard.SCORECARD_TARGETS`) plus 0.05 log10 of the corner lower bound on rho
(:func:`qsec.report.ablation.corner_lower_bound`), and 10 per lost run.

Run from the repository root:

    python benchmarks/design_screen.py --random 400 --local 80 --out screen.jsonl

The session that chose the shipped weights ran it in pieces on the printed operating-point box
(about 800 random points, 60 local steps), then rounded the winner to 3 significant digits.

The tracking weights were then re-screened alone, on the shipped (widened) box, for the x/y
tracking target that the first screen's winner (qsec.design.PREVIOUS_TRACKING_WEIGHTS) missed:

    python benchmarks/design_screen.py --lqr-only --local 150 --runs 30 --out rescreen.jsonl

(local random steps in log space over the LQR weights only, observer weights fixed, started from
PREVIOUS_TRACKING_WEIGHTS; score = the largest tracking RMS plus the relative misses of the other
targets and a penalty on a corner bound above twice the start's). That session screened about 160
candidates at 10-30 runs, confirmed 7 on 100 runs and took the winner rounded to 3 digits.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

import qsec
from qsec.report import ablation, scorecard
from qsec import design

RANGES = {"position": (0.3, 30), "velocity": (0.1, 60), "angle": (1, 100), "rate": (0.1, 10),
          "yaw": (10, 1000), "thrust_input": (0.01, 1), "torque_input": (0.1, 10),
          "disturbance_std": (0.005, 0.5), "thrust_increment_std": (0.1, 10),
          "torque_increment_std": (1e-4, 0.3), "yaw_torque_increment_std": (1e-4, 0.3),
          "sensor_increment_std": (0.003, 0.5), "position_noise_std": (0.003, 0.1),
          "angle_noise_std": (0.002, 0.1)}
LQR_KEYS = tuple(design.TRACKING_WEIGHTS)


def gains(setup, point):
    """Security gains of one weight point (the code path of qsec.design.security_design)."""
    return design.kalman_security_gains(setup, {k: v for k, v in point.items() if k not in LQR_KEYS},
                                        {k: point[k] for k in LQR_KEYS})[0]


def measure(setup, point, runs):
    """Corner bound and Section V scorecard of one weight point (None: lost runs or no bound)."""
    g = gains(setup, point)
    bound = ablation.corner_lower_bound(setup, g)
    res = qsec.simulate(setup, g, runs=runs, seed=0, trajectories=True)
    sc = scorecard.scenario_scorecard(res)
    sc.pop("coverage")
    lost = 10.0 * sc["diverged"] + 5.0 if sc["diverged"] or not np.isfinite(bound) else None
    return bound, sc, lost


def score(setup, point, runs=10):
    bound, sc, lost = measure(setup, point, runs)
    if lost is not None:
        return lost, bound, sc
    keys = [k for k, _, sense in ablation.SCORECARD_ROWS if sense == "≤" and k != "diverged"]
    miss = sum(max(0.0, sc[k] / scorecard.SCORECARD_TARGETS[k] - 1.0) for k in keys)
    return miss + 0.05 * np.log10(bound), bound, sc


def tracking_score(setup, point, runs=30, start_bound=None):
    """Score of the LQR-only re-screen: largest tracking RMS + misses of the other targets."""
    bound, sc, lost = measure(setup, point, runs)
    if lost is not None:
        return lost, bound, sc
    keys = [k for k, _, sense in ablation.SCORECARD_ROWS
            if sense == "≤" and k != "diverged" and not k.startswith("tracking")]
    j = max(sc[f"tracking_rms_after_10s_{a}"] for a in "xyz")
    j += sum(max(0.0, sc[k] / scorecard.SCORECARD_TARGETS[k] - 1.0) for k in keys)
    j += 2.0 * max(0.0, scorecard.SCORECARD_TARGETS["premise_coverage_after_1s"]
                   - sc["premise_coverage_after_1s"])
    if start_bound:
        j += 0.05 * max(0.0, np.log2(bound / start_bound) - 1.0)
    return j, bound, sc


def rescreen_tracking(args, setup):
    rng = np.random.default_rng(args.seed)
    best = dict(design.PREVIOUS_TRACKING_WEIGHTS, **design.SECURITY_OBSERVER_WEIGHTS)
    b0 = ablation.corner_lower_bound(setup, gains(setup, best))
    best_j, _, _ = tracking_score(setup, best, args.runs, b0)
    with open(args.out, "a") as out:
        for _ in range(args.local):
            point = {k: float(v * np.exp(0.3 * rng.standard_normal())) if k in LQR_KEYS else v
                     for k, v in best.items()}
            j, bound, sc = tracking_score(setup, point, args.runs, b0)
            out.write(json.dumps({"point": point, "score": j, "corner_bound": bound, **sc}) + "\n")
            out.flush()
            if j < best_j:
                best, best_j = point, j
    final = {k: (float(f"{v:.3g}") if k in LQR_KEYS else v) for k, v in best.items()}
    j, bound, sc = tracking_score(setup, final, 100, b0)
    print(json.dumps({"best": final, "score_100_runs": j, "corner_bound": bound, **sc}, indent=1))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--random", type=int, default=400)
    ap.add_argument("--local", type=int, default=80)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--runs", type=int, default=30, help="runs per candidate (--lqr-only)")
    ap.add_argument("--lqr-only", action="store_true",
                    help="re-screen the tracking weights alone (observer fixed)")
    ap.add_argument("--out", default="screen.jsonl")
    args = ap.parse_args(argv)
    setup = qsec.paper_setup()
    if args.lqr_only:
        return rescreen_tracking(args, setup)
    rng = np.random.default_rng(args.seed)
    best, best_j = dict(design.TRACKING_WEIGHTS, **design.SECURITY_OBSERVER_WEIGHTS), np.inf
    with open(args.out, "a") as out:
        for it in range(args.random + args.local):
            if it < args.random:
                point = {k: float(np.exp(rng.uniform(np.log(a), np.log(b))))
                         for k, (a, b) in RANGES.items()}
            else:
                point = {k: float(v * np.exp(0.35 * rng.standard_normal())) for k, v in best.items()}
            j, bound, sc = score(setup, point)
            out.write(json.dumps({"point": point, "score": j, "corner_bound": bound, **sc}) + "\n")
            out.flush()
            if j < best_j:
                best, best_j = point, j
    final = {k: float(f"{v:.3g}") for k, v in best.items()}
    j, bound, sc = score(setup, final, runs=100)
    print(json.dumps({"best": final, "score_100_runs": j, "corner_bound": bound, **sc}, indent=1))


if __name__ == "__main__":
    main()
