"""Continuation of a proven common P toward the rigorous lower bound (issue 14, item 6).

:func:`continuation_common_P` starts from a proven certificate (P0, rho0) and lowers rho in
geometric steps on rho / lower_bound (a fraction ``shrink`` of log(rho_best / lower_bound),
halved after a level that is not proven). Each level warm-starts the first-order search
(:func:`qsec.certify.search.first_order_common_P`) from the previous P, and its candidate is
judged by the floating-point proof :func:`qsec.ts.proof.verify_certificate` (extended
precision, congruence P^{-1/2}) at its own level (:func:`qsec.certify.channels.channel_level`)
times 1 + slack, or at the level tried: the search's own status never decides. The result
is a bracket: the lowest proven rho (with its P) and the levels tried and not proven below it.
"""

from __future__ import annotations

import math
import time

import numpy as np

from qsec.certify.channels import channel_level
from qsec.certify.lifted import LiftedLoop
from qsec.certify.search import first_order_common_P
from qsec.ts.proof import verify_certificate

__all__ = ["continuation_common_P"]


def _check_args(loop, P0, rho0, lower_bound, shrink, min_step, max_eval, budget_seconds):
    P0 = np.asarray(P0, dtype=float)
    if P0.shape != (loop.n_states, loop.n_states) or not np.all(np.isfinite(P0)):
        raise ValueError(f"P0: must be a finite {loop.n_states}x{loop.n_states} matrix")
    if not (np.isfinite(lower_bound) and lower_bound > 0):
        raise ValueError(f"lower_bound: must be finite and > 0, got {lower_bound}")
    if not (np.isfinite(rho0) and rho0 > lower_bound):
        raise ValueError(f"rho0: must be finite and > lower_bound = {lower_bound}, got {rho0}")
    if not 0 < shrink < 1:
        raise ValueError(f"shrink: must be in (0, 1), got {shrink}")
    if not min_step > 0:
        raise ValueError(f"min_step: must be > 0, got {min_step}")
    if int(max_eval) < 1:
        raise ValueError(f"max_eval: must be >= 1, got {max_eval}")
    if not budget_seconds > 0:
        raise ValueError(f"budget_seconds: must be > 0, got {budget_seconds}")
    return 0.5 * (P0 + P0.T)


def _candidate(P_start, S):
    """P = R S R (R = P_start^{1/2}, the coordinates of the search), or None if S is not > 0."""
    S = 0.5 * (S + S.T)
    if np.linalg.eigvalsh(S)[0] <= 0:
        return None
    ev, Q = np.linalg.eigh(P_start)
    R = (Q * np.sqrt(ev)) @ Q.T
    P = R @ S @ R
    return 0.5 * (P + P.T)


def _judge_candidate(loop, P, rho, best_rho, slack, prove) -> tuple:
    """(record, proof or None): the candidate P proven at its own level times (1 + slack) if
    below ``best_rho``, failing that at the level ``rho`` tried."""
    own = float("inf") if P is None else channel_level(loop, P)
    rec = {"own_level": own, "proven": False, "proven_rho": None, "worst_relative": None}
    for level in (own * (1 + slack), rho):
        if not (np.isfinite(level) and own < level < best_rho):
            continue
        chk = prove(P, level)
        rec["worst_relative"] = chk.worst_relative()
        if chk.passed:
            rec.update(proven=bool(level <= rho), proven_rho=float(level))
            return rec, chk
    return rec, None


def continuation_common_P(loop: LiftedLoop, P0, rho0: float, lower_bound: float, *,
                          judge: LiftedLoop | None = None, shrink: float = 0.5,
                          min_step: float = 0.01, max_eval: int = 600,
                          budget_seconds: float = 900.0, budget_evaluations: int | None = None,
                          relative_margin: float = 1e-10, target: float = 1e-4,
                          slack: float = 1e-3, progress=None) -> dict:
    """Lower a proven level rho0 toward ``lower_bound`` by continuation of the common P.

    The first-order search of each level starts from the last candidate with a finite own
    level (else the last proven P); a level is proven only by the proof on ``judge``.

    Parameters
    ----------
    loop : LiftedLoop
        The vertices searched on (e.g. the distinct vertices of a design).
    P0 : ndarray (N, N)
        A certificate proven at ``rho0`` on ``judge`` (checked here first).
    rho0 : float
        The proven start level; must exceed ``lower_bound``.
    lower_bound : float
        The level approached (a rigorous lower bound: no level below it can be proven).
    judge : LiftedLoop, optional
        The vertices every level is proven at (default ``loop``).
    shrink : float
        First step rho = rho_best (lower_bound / rho_best)^shrink; halved after a failure.
    min_step : float
        Stop when the next step would lower rho by less than this fraction.
    max_eval : int
        Evaluations of the first-order search per level.
    budget_seconds, budget_evaluations : float, int or None
        Of the whole continuation: no level starts after it is spent, and a level's
        evaluations are capped by what is left (L-BFGS may take one more).
    relative_margin, target : float
        Of :func:`qsec.ts.proof.verify_certificate`, resp.
        :func:`qsec.certify.search.first_order_common_P`.
    slack : float
        Relative slack above a candidate's own level at which it is proven.
    progress : callable, optional

    Returns
    -------
    dict
        'rho', 'P' (the lowest proven level and its P), 'factor' (rho / lower_bound),
        'first_unproven_rho' (highest level not proven below 'rho', or None),
        'lowest_unproven_rho' (or None), 'history' (one dict per level, the first the check
        of the start), 'evaluations', 'seconds', 'stopped' ('min_step', 'seconds' or
        'evaluations'), 'proof' (the VerifiedCheck of the returned P).

    Raises
    ------
    ValueError
        For bad arguments, naming them; ``P0`` when it is not proven at ``rho0`` on ``judge``.
    """
    t0 = time.perf_counter()
    P0 = _check_args(loop, P0, rho0, lower_bound, shrink, min_step, max_eval, budget_seconds)
    if not (np.isfinite(slack) and slack > 0):
        raise ValueError(f"slack: must be finite and > 0, got {slack}")
    judge = loop if judge is None else judge

    def prove(P, rho):
        return verify_certificate(judge, P, rho, relative_margin, congruence="P",
                                  precision="extended")

    proof = prove(P0, rho0)
    if not proof.passed:
        raise ValueError(f"P0: not proven at rho0 = {rho0:.6g} on the judge's vertices "
                         f"(worst relative eigenvalue {proof.worst_relative():.3e})")
    best_rho, best_P, start = float(rho0), P0, P0
    history = [{"rho": best_rho, "factor": best_rho / lower_bound, "evaluations": 0,
                "max_scaled_eigenvalue": float("nan"), "own_level": float("nan"),
                "proven": True, "proven_rho": best_rho, "worst_relative": proof.worst_relative(),
                "seconds": time.perf_counter() - t0}]
    n_eval, t_search, exponent, stopped = 0, 0.0, float(shrink), "min_step"
    while True:
        step = exponent * math.log(best_rho / lower_bound)
        if step < math.log1p(min_step):
            break
        left_s = budget_seconds - (time.perf_counter() - t0)
        left_e = max_eval if budget_evaluations is None else budget_evaluations - n_eval
        if left_s <= 0 or left_e <= 0:
            stopped = "seconds" if left_s <= 0 else "evaluations"
            break
        cap = min(int(max_eval), int(left_e))
        if n_eval:
            cap = min(cap, max(1, int(left_s / (t_search / n_eval))))
        rho = best_rho * math.exp(-step)
        t1 = time.perf_counter()
        res = first_order_common_P(loop, rho, start, target=target, max_eval=cap)
        t_search += time.perf_counter() - t1
        n_eval += res["evaluations"]
        P = _candidate(start, res["S"])
        rec, chk = _judge_candidate(loop, P, rho, best_rho, slack, prove)
        history.append(dict(rho=rho, factor=rho / lower_bound,
                            evaluations=int(res["evaluations"]),
                            max_scaled_eigenvalue=float(res["max_scaled_eigenvalue"]), **rec,
                            seconds=time.perf_counter() - t1))
        if progress is not None:
            progress(f"continuation: level {rho / lower_bound:.4g} x bound "
                     f"({res['evaluations']} evaluations, max scaled eigenvalue "
                     f"{res['max_scaled_eigenvalue']:.2e}): candidate's own level "
                     f"{rec['own_level'] / lower_bound:.4g} x bound; "
                     + ("nothing proven" if chk is None else
                        f"proven at {rec['proven_rho'] / lower_bound:.4g} x bound"))
        if np.isfinite(rec["own_level"]):
            start = P
        if chk is not None:
            best_rho, best_P, proof = rec["proven_rho"], P, chk
        if not rec["proven"]:
            exponent *= 0.5
    failed = [h["rho"] for h in history if not h["proven"]]
    below = [r for r in failed if r < best_rho]
    return {"rho": best_rho, "P": best_P, "factor": best_rho / lower_bound,
            "first_unproven_rho": max(below) if below else None,
            "lowest_unproven_rho": min(failed) if failed else None,
            "history": history, "evaluations": n_eval, "seconds": time.perf_counter() - t0,
            "stopped": stopped, "proof": proof}
