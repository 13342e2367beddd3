"""What Section V's figures show, measured on a simulation: the design scorecard (ours).

The paper judges its design by figures: f_s "estimated quite well" (Fig. 3), the spiral tracked
(Figs. 4-6), errors that settle (Figs. 7-8, 11-13). :func:`scenario_scorecard` turns those into
numbers over the runs that did not diverge; :func:`premise_coverage` measures whether the
flight stays inside the operating-point box where the fuzzy model (23)-(24) and the
approximation errors of Assumption 5 hold; :func:`grade_mismatch` how far the observer's
memberships are from the plant's.
"""

from __future__ import annotations

import numpy as np

from qsec.model import fuzzy
from qsec.model.params import Setup
from qsec.simulation import SimulationResult

__all__ = ["premise_coverage", "grade_mismatch", "scenario_scorecard", "SCORECARD_TARGETS",
           "meets_target"]

SCORECARD_TARGETS = {
    "diverged": 0,
    "fs_error_ratio_after_10s": 0.25,
    "fa1_error_rms_after_10s": 3.6,
    "tracking_rms_after_10s_x": 0.15,
    "tracking_rms_after_10s_y": 0.15,
    "tracking_rms_after_10s_z": 0.15,
    "mise_t_ratio_60_10": 2.0,
    "mise_a_ratio_60_50": 1.05,
    "premise_coverage_after_1s": 0.99,
}
"""The flight targets (ours, read off the paper's figures): upper bounds, except the coverage
(a lower bound)."""


def meets_target(key: str, value: float) -> bool:
    """Whether a scorecard ``value`` meets :data:`SCORECARD_TARGETS` ``[key]``.

    Examples
    --------
    >>> meets_target("tracking_rms_after_10s_x", 0.149)
    True
    >>> meets_target("premise_coverage_after_1s", 0.98)
    False
    """
    if key not in SCORECARD_TARGETS:
        raise ValueError(f"key: one of {sorted(SCORECARD_TARGETS)}, got {key!r}")
    target = SCORECARD_TARGETS[key]
    return bool(value >= target) if key == "premise_coverage_after_1s" else bool(value <= target)


def premise_coverage(setup: Setup, x, t, after: float = 1.0) -> dict:
    """Share of samples whose premise variables lie inside the operating-point box.

    Parameters
    ----------
    setup : Setup
        Its ``fuzzy.premise_points`` define the box (Section V, or a widened box).
    x : ndarray (runs, steps + 1, 12)
        Plant states (diverged runs removed, or NaN after their divergence).
    t : ndarray (steps + 1,)
    after : float
        Only samples with t > after count (the first second is the yaw-alignment transient).

    Returns
    -------
    dict
        'all' (every premise inside), per-premise shares under their names, and
        'max_abs' (largest |premise| per premise) over the counted samples.
    """
    pts = np.asarray(setup.fuzzy.premise_points)
    z = np.asarray(x)[:, np.asarray(t) > after][..., list(fuzzy.PREMISE_INDICES)]
    z = z[np.all(np.isfinite(z), axis=-1)]
    inside = (z >= pts[:, 0]) & (z <= pts[:, 1])
    out = {"all": float(inside.all(axis=-1).mean())}
    for q, name in enumerate(fuzzy.PREMISE_NAMES):
        out[name] = float(inside[:, q].mean())
    out["max_abs"] = {name: float(np.abs(z[:, q]).max())
                      for q, name in enumerate(fuzzy.PREMISE_NAMES)}
    return out


def grade_mismatch(setup: Setup, x, xhat, t, delta=None, after=(1.0, 5.0, 10.0), *,
                   bases: fuzzy.FuzzyBases | None = None, whole_flight: bool = False) -> dict:
    """How far the observer's memberships are from the plant's along flights.

    The plant flies on h(X), the observer (32) on h(X-hat); a certificate covers this double
    sum only for a bounded mismatch |G_q(z(X)) - G_q(z(X-hat))| of the premise grades
    G_q(z) = clip((z_q - z_q^1) / (z_q^2 - z_q^1), 0, 1), which this measures.

    Parameters
    ----------
    setup : Setup
    x : ndarray (runs, steps + 1, 12)
    xhat : ndarray (runs, steps + 1, >= 12)
        Observer states (the plant estimate first).
    t : ndarray (steps + 1,)
    delta : sequence of 5 floats, optional
        Certified bounds per premise (order of :data:`qsec.fuzzy.PREMISE_NAMES`).
    after : sequence of float
        Times from which samples are counted.
    bases : FuzzyBases, optional
        The fuzzy bases of ``setup``; default built here.
    whole_flight : bool
        Also an entry ``'whole_flight'`` over every sample, the initial one included.

    Returns
    -------
    dict
        Per start time ``'after_<t>s'`` with samples (and ``'whole_flight'``): 'max' per
        premise and, with ``delta``, 'within' (the share of samples whose every premise's
        mismatch is <= its delta).
    """
    grade = (fuzzy.FuzzyBases(setup) if bases is None else bases).grades
    idx = list(fuzzy.PREMISE_INDICES)
    dg = np.abs(grade(np.asarray(x)[..., idx]) - grade(np.asarray(xhat)[..., idx]))
    out = {}
    starts = [(f"after_{a:g}s", np.asarray(t) > a) for a in after]
    if whole_flight:
        starts.append(("whole_flight", np.ones(np.shape(t), dtype=bool)))
    for key, sel in starts:
        d = dg[:, sel].reshape(-1, len(idx))
        d = d[np.all(np.isfinite(d), axis=1)]
        if d.shape[0] == 0:
            continue
        entry = {"max": {n: float(d[:, q].max()) for q, n in enumerate(fuzzy.PREMISE_NAMES)}}
        if delta is not None:
            entry["within"] = float(np.all(d <= np.asarray(delta, dtype=float), axis=1).mean())
        out[key] = entry
    return out


def scenario_scorecard(result: SimulationResult) -> dict:
    """The numbers behind Section V's claims for one batched simulation (with trajectories).

    Parameters
    ----------
    result : SimulationResult
        From :func:`qsec.simulate` with ``trajectories=True``.

    Returns
    -------
    dict
        'runs', 'diverged'; means over the flying runs of: 'fs_error_rms_after_10s',
        'fs_rms_after_10s' (the signal itself: an estimate is worse than estimating zero
        when the error exceeds it), 'fs_error_ratio_after_10s', 'fa1_error_rms_after_10s',
        'tracking_rms_after_10s_x/y/z'; medians over runs of 'mise_t_ratio_60_10'
        (MISE_T(T) / MISE_T(10 s)) and 'mise_a_ratio_60_50'; 'premise_coverage_after_1s'
        (:func:`premise_coverage`, all premises) and the per-premise 'coverage'.
        Attack entries are NaN for a design without attack states.

    Examples
    --------
    >>> import qsec
    >>> from qsec.design import standin
    >>> s = qsec.paper_setup()
    >>> res = qsec.simulate(s, standin.standin_security_design(s), runs=2, steps=1500)
    >>> sorted(scenario_scorecard(res))[:3]
    ['coverage', 'diverged', 'fa1_error_rms_after_10s']
    """
    if result.x is None:
        raise ValueError("result: needs trajectories (simulate(..., trajectories=True))")
    setup, t = result.setup, result.t
    ok = ~result.diverged
    out = {"runs": int(result.runs), "diverged": int(result.diverged.sum())}
    nan_keys = ("fs_error_rms_after_10s", "fs_rms_after_10s", "fs_error_ratio_after_10s",
                "fa1_error_rms_after_10s", "tracking_rms_after_10s_x", "tracking_rms_after_10s_y",
                "tracking_rms_after_10s_z", "mise_t_ratio_60_10", "mise_a_ratio_60_50",
                "premise_coverage_after_1s")
    if not ok.any():
        out.update({k: float("nan") for k in nan_keys})
        out["coverage"] = {}
        return out
    x = result.x[ok]
    late = t > 10.0
    err = x[:, late][..., [0, 2, 4]] - result.xr[late][:, [0, 2, 4]]
    rms = np.sqrt((err ** 2).mean(axis=1)).mean(axis=0)
    out.update({f"tracking_rms_after_10s_{axis}": float(v) for axis, v in zip("xyz", rms)})
    sig_late = late[:-1]                      # signals exist for k < steps
    fs = result.fs[:, 0]
    fs_rms = float(np.sqrt(np.mean(fs[sig_late] ** 2))) if sig_late.any() else float("nan")
    out["fs_rms_after_10s"] = fs_rms
    if result.attack_states:
        na = 4 * (setup.lag + 1)
        fs_hat = result.xhat[ok][:, :-1, 12 + na]
        fs_err = float(np.sqrt(((fs_hat[:, sig_late] - fs[sig_late]) ** 2).mean(axis=1)).mean())
        fa_hat = result.xhat[ok][:, :-1, 12]
        fa = result.fa[ok][:, :, 0]
        fa_err = float(np.sqrt(((fa_hat[:, sig_late] - fa[:, sig_late]) ** 2).mean(axis=1)).mean())
        out.update(fs_error_rms_after_10s=fs_err, fs_error_ratio_after_10s=fs_err / fs_rms,
                   fa1_error_rms_after_10s=fa_err)
    else:
        out.update(fs_error_rms_after_10s=float("nan"), fs_error_ratio_after_10s=float("nan"),
                   fa1_error_rms_after_10s=float("nan"))
    k10 = int(round(10.0 / setup.h))
    k50 = int(round(50.0 / setup.h))
    mt = result.mise("tracking")[ok]
    out["mise_t_ratio_60_10"] = (float(np.median(mt[:, -1] / mt[:, k10]))
                                 if mt.shape[1] > k10 else float("nan"))
    if result.attack_states and mt.shape[1] > k50:
        ma = result.mise("attack")[ok]
        out["mise_a_ratio_60_50"] = float(np.median(ma[:, -1] / ma[:, k50]))
    else:
        out["mise_a_ratio_60_50"] = float("nan")
    cov = premise_coverage(setup, x, t, after=1.0)
    out["premise_coverage_after_1s"] = cov["all"]
    out["coverage"] = cov
    return out
