"""Gains scheduled on the yaw premise (ours; issue 14, item 2).

With ``FuzzyParams.yaw_points = (psi^1, psi^2)`` the T-S model has a sixth premise, the yaw, and
describes the flight from psi(0) = 0 to psi_d = pi/2 (the paper's model is frozen at one yaw).
Its local models at the two yaw points are exact rotated copies:

    A_i(psi^1) = T A_i(psi^2) T^-1,   B_i(psi^1) = T B_i(psi^2),

T the rotation of the horizontal plane by psi^1 - psi^2 acting on (x, y) and (x', y')
(:func:`yaw_rotation`; exact because the thrust tilts the body in a frame rotated by psi and
the drag is the same along x and y, checked to rounding on every rule pair). So:

* the tracking gain of each yaw point is the robust (common-gain) LMI of
  :func:`qsec.design.pdc.pdc_tracking_gains` over its roll/pitch corners, and rule i takes the
  gain of its yaw point (PDC on psi); by the symmetry K(psi^1) = K(psi^2) T^-1 up to the
  solver's accuracy (recorded);
* the observer gain is the hover H2 LMI gain at ``local_model_yaw`` (``observer='hover'``), or
  one per yaw point (``observer='yaw'``); they are not rotated copies, since the sensor attack
  direction D = [5 5 5 .5 .5 .5] is not rotation-invariant.

Measured (REPRODUCTION.md 'Yaw premise'): flown from psi(0) = 0 the design loses no run where
the frozen-yaw design loses some at the start, but no certificate over psi exists with the hover
observer (the delay-mean loop is unstable at every psi^1 vertex); with ``observer='yaw'`` the
cross pairs (plant at one yaw point, controller at the other) are unstable, their averages (the
Tanaka-Wang relaxation, :func:`relaxed_yaw_loop`) are not (:func:`yaw_vertex_bounds`).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from qsec import certify
from qsec.design.certificate import _common_P_search
from qsec.design.lmi_designs import observer_noise
from qsec.design.pdc import (LmiSolveError, design_rules, pdc_observer_gains,
                             pdc_tracking_gains)
from qsec.design.results import DesignFailure, _assemble, _judged, _progress
from qsec.design.weights import LMI_RICCATI_TOL, SECURITY_TARGET_FACTOR, tracking_weights
from qsec.gains import ObserverBasedDesign
from qsec.model import fuzzy
from qsec.model.models import DesignModels, design_models
from qsec.model.params import Setup, _jsonable, paper_setup

__all__ = ["yaw_rotation", "yaw_symmetry_residual", "yaw_scheduled_gains", "yaw_vertex_bounds",
           "relaxed_yaw_loop", "certify_yaw_design", "yaw_security_design",
           "YAW_SYMMETRY_TOLERANCE", "YAW_POINTS"]

YAW_POINTS = (0.0, 0.5 * np.pi)
"""The yaw points of :func:`yaw_security_design` (ours): the paper's psi(0) and psi_d."""

YAW_SYMMETRY_TOLERANCE = 1e-12
"""Largest |A_i(psi^1) - T A_i(psi^2) T^-1| and |B_i(psi^1) - T B_i(psi^2)|, relative to the
largest entry, that :func:`yaw_rotation` accepts (measured 1e-16: rounding)."""


def _yaw_points(setup: Setup) -> tuple:
    if setup.fuzzy.yaw_points is None:
        raise ValueError("setup: FuzzyParams.yaw_points must be set (the yaw premise) for "
                         "gains scheduled on the yaw")
    return setup.fuzzy.yaw_points


def yaw_rotation(setup: Setup) -> np.ndarray:
    """T (12, 12): the rotation by psi^1 - psi^2 of the horizontal position and velocity.

    (x, y) -> R (x, y) and (x', y') -> R (x', y') with R = [[c, -s], [s, c]] at the angle
    psi^1 - psi^2; every other state unchanged. For yaw points (0, pi/2): x -> y, y -> -x.

    Parameters
    ----------
    setup : Setup
        With ``FuzzyParams.yaw_points``.

    Returns
    -------
    ndarray (12, 12)
    """
    lo, hi = _yaw_points(setup)
    a = lo - hi
    # exact at multiples of pi/2 (cos(-pi/2) is 6e-17, not 0)
    c, s = (float(round(v)) if abs(v - round(v)) < 1e-15 else float(v)
            for v in (np.cos(a), np.sin(a)))
    T = np.eye(12)
    for p, q in ((0, 2), (1, 3)):           # (x, y), then (x', y')
        T[p, p], T[p, q], T[q, p], T[q, q] = c, -s, s, c
    return T


def yaw_symmetry_residual(setup: Setup, *, models: DesignModels | None = None) -> float:
    """Largest mismatch of A_i(psi^1) = T A_i(psi^2) T^-1, B_i(psi^1) = T B_i(psi^2) over the rules.

    Returns
    -------
    float
        Relative to the largest entry of the models.
    """
    models = design_models(setup) if models is None else models.check_setup(setup)
    T = yaw_rotation(setup)
    Ti = T.T                                  # orthogonal
    A, B = models.linearizations
    scale = max(np.abs(A).max(), np.abs(B).max())
    low, high = np.arange(0, A.shape[0], 2), np.arange(1, A.shape[0], 2)   # psi is bit 0
    err_a = np.abs(A[low] - T @ A[high] @ Ti).max()
    err_b = np.abs(B[low] - T @ B[high]).max()
    return float(max(err_a, err_b) / scale)


def _hover_models_at(setup: Setup, models: DesignModels, yaw: float) -> DesignModels:
    """The design models of ``setup`` with the hover model built at ``yaw`` (``models`` itself
    when that is ``local_model_yaw``: the rule models do not depend on it)."""
    if float(yaw) == setup.fuzzy.local_model_yaw:
        return models
    return design_models(setup.with_changes(fuzzy__local_model_yaw=float(yaw)))


def yaw_scheduled_gains(setup: Setup, attack_states: bool = True, *,
                        models: DesignModels | None = None, observer: str = "hover",
                        lqr_weights=None, observer_weights=None, progress=None):
    """Gains scheduled on the yaw premise from LMIs (module docstring), uncertified.

    Parameters
    ----------
    setup : Setup
        With ``FuzzyParams.yaw_points`` (64 rules).
    attack_states : bool
        Security architecture (attack states, cancellation) or the conventional one.
    models : DesignModels, optional
    observer : {'hover', 'yaw'}
        One hover H2 observer gain at ``local_model_yaw``, or one per yaw point.
    lqr_weights, observer_weights : dict, optional
        Overrides of the named weights (as :func:`qsec.design.lmi_designs.pdc_gains`).
    progress : callable(str), optional

    Returns
    -------
    (ObserverBasedDesign, dict)
        Gains of all 64 rules (status 'uncertified'; rule i takes the gains of its yaw
        point) and the synthesis record: every LMI solve, ``symmetry_residual`` of the models
        and ``gain_symmetry_residual`` = |K(psi^1) - K(psi^2) T^-1| / |K(psi^2)|.

    Raises
    ------
    ValueError
        Without the yaw premise, or ``observer`` not one of the two.
    qsec.design.pdc.LmiSolveError
        A solve that did not end accurately (no gains then).
    """
    points = _yaw_points(setup)
    if observer not in ("hover", "yaw"):
        raise ValueError(f"observer: must be 'hover' or 'yaw', got {observer!r}")
    models = design_models(setup) if models is None else models.check_setup(setup)
    t0 = time.perf_counter()
    T = yaw_rotation(setup)
    residual = yaw_symmetry_residual(setup, models=models)
    if residual > YAW_SYMMETRY_TOLERANCE:
        raise ValueError(f"setup: the local models at the two yaw points are not rotated copies "
                         f"(residual {residual:.1e} > {YAW_SYMMETRY_TOLERANCE:g}); unequal drag "
                         "along x and y breaks the symmetry")
    state_w, input_w = tracking_weights(lqr_weights)
    corners = design_rules(setup)                      # roll, pitch, yaw corners
    K, solves = {}, []
    # each LMI scaled by the hover Riccati solution at its own yaw point: then the two
    # problems are rotated copies and so are their optima
    hover = {bit: _hover_models_at(setup, models, points[bit]) for bit in (0, 1)}
    for bit in (0, 1):
        rules = [r for r in corners if r & 1 == bit]
        gains, rec = pdc_tracking_gains(hover[bit], state_w, input_w, rules, common=True)
        K[bit] = gains[rules[0]]
        solves.append(rec.as_dict())
        _progress(progress, f"synthesis: psi = {points[bit]:.4g}: {rec.problem}: {rec.status}")
    gain_residual = float(np.abs(K[0] - K[1] @ T.T).max() / np.abs(K[1]).max())
    process, measurement, obs_w = observer_noise(setup, attack_states, observer_weights)
    L = {}
    yaws = {0: points[0], 1: points[1]} if observer == "yaw" else {1: None}
    for bit, yaw in yaws.items():
        m = models if yaw is None else hover[bit]
        gains, rec = pdc_observer_gains(m, attack_states, process, measurement, "hover")
        L[bit] = gains["hover"]
        solves.append(rec.as_dict())
        _progress(progress, f"synthesis: {rec.problem} at psi = "
                            f"{setup.fuzzy.local_model_yaw if yaw is None else yaw:.4g}: "
                            f"{rec.status}")
    every = range(fuzzy.n_rules(setup))
    design = _assemble(setup, attack_states, [K[i & 1] for i in every],
                       [L[i & 1 if observer == "yaw" else 1] for i in every], "yaw_scheduled",
                       "ours (not the paper's): gains scheduled on the yaw premise from LMIs, "
                       "uncertified")
    record = {"method": "lmi", "solver": "CLARABEL", "solves": solves,
              "seconds": time.perf_counter() - t0, "yaw_points": list(points),
              "controller_schedule": "yaw", "observer_schedule": observer,
              "symmetry_residual": residual, "gain_symmetry_residual": gain_residual,
              "lqr_weights": {"state": list(state_w), "input": list(input_w)},
              "observer_weights": _jsonable(obs_w)}
    return design, record


def yaw_vertex_bounds(setup: Setup, design: ObserverBasedDesign, plant_rules, controller_rules,
                      *, models: DesignModels | None = None, n_freq: int = 120) -> np.ndarray:
    """Rigorous lower bounds (delay-mean H-infinity^2) at (plant rule, controller rule) pairs.

    ``inf`` where the delay-mean loop is unstable (no common P can certify such a vertex).

    Parameters
    ----------
    setup : Setup
    design : ObserverBasedDesign
    plant_rules, controller_rules : sequence of int
        Paired entry by entry (plant and observer on rule i, controller on rule k).
    models : DesignModels, optional
    n_freq : int

    Returns
    -------
    ndarray
    """
    models = design_models(setup) if models is None else models.check_setup(setup)
    am = models.augmented(design.attack_states)
    loop = certify.lifted_loop(setup, design, am, vertices=list(plant_rules),
                               controller_rules=list(controller_rules))
    return np.array([certify.mean_system_hinf(loop, v, n_freq)[0]
                     for v in range(loop.n_vertices)])


def relaxed_yaw_loop(setup: Setup, design: ObserverBasedDesign, *,
                     models: DesignModels | None = None):
    """The lifted loop at the vertices of the relaxed double sum over the yaw premise.

    With plant, observer and controller on the same grades, the loop at grades h is
    sum_i sum_k h_i h_k M_ik (plant and observer on rule i, controller on rule k). For gains
    that depend on the yaw bit only, write i = (j, a), k = (j', b) with a, b the yaw bits; the
    controller sees only b, so per remaining rule j

        sum_{a,b} g_a g_b M_(j,a),b = g_0^2 M_(j,0),0 + g_1^2 M_(j,1),1
                                      + 2 g_0 g_1 (M_(j,0),1 + M_(j,1),0) / 2,

    a convex combination (weights g_0^2, g_1^2, 2 g_0 g_1 sum to 1) of the two frozen loops and
    the average of the two cross loops (the relaxation of Tanaka & Wang, 2001, Theorem 2.2).
    (MS-BRL) is convex in the loop matrices of every delay mode at once, so a P that holds at
    these three vertices per j holds for every grade. Rules j with z2 at its lower point only
    (z2 moves no local model).

    Returns
    -------
    qsec.certify.LiftedLoop
        3 V vertices: the V frozen loops at psi^1, then the V at psi^2, then the V averaged
        cross loops; ``vertices`` numbers them 0 .. 3 V - 1.
    """
    _yaw_points(setup)
    models = design_models(setup) if models is None else models.check_setup(setup)
    K = design.K1 + design.K2
    if K.shape[0] != fuzzy.n_rules(setup) or any(
            not np.array_equal(K[i], K[i & 1]) or not np.array_equal(design.K2[i], design.K2[i & 1])
            for i in range(K.shape[0])):
        raise ValueError("design: controller gains must be per rule and depend on the yaw bit "
                         "only (yaw_scheduled_gains)")
    z2_bit = 1 << (len(fuzzy.premise_names(setup)) - 1)
    base = [j for j in range(0, fuzzy.n_rules(setup), 2) if not j & z2_bit]
    plant, ctl = [], []
    for j in base:
        plant += [j, j + 1, j, j + 1]
        ctl += [j, j + 1, j + 1, j]
    loop = certify.lifted_loop(setup, design, models.augmented(design.attack_states),
                               vertices=plant, controller_rules=ctl)
    V = len(base)
    A = loop.A.reshape((V, 4) + loop.A.shape[1:])
    B = loop.B.reshape((V, 4) + loop.B.shape[1:])
    return dataclasses.replace(
        loop, A=np.concatenate([A[:, 0], A[:, 1], 0.5 * (A[:, 2] + A[:, 3])]),
        B=np.concatenate([B[:, 0], B[:, 1], 0.5 * (B[:, 2] + B[:, 3])]),
        vertices=np.arange(3 * V))


def certify_yaw_design(setup: Setup, design: ObserverBasedDesign, *,
                       target_factor: float = SECURITY_TARGET_FACTOR,
                       max_eval: int = 3000, models: DesignModels | None = None,
                       progress=None) -> dict:
    """One common P over the vertices of :func:`relaxed_yaw_loop`, proven, or a failed record.

    The steps of :func:`qsec.design.certificate.certify_design` on that loop: rigorous
    delay-mean lower bounds at every vertex (``inf`` ends it), the common-P search at rho =
    ``target_factor`` x the largest bound (Riccati start stopped at
    :data:`~qsec.design.weights.LMI_RICCATI_TOL`), and the proof in extended precision at every
    vertex (:func:`qsec.certify.verify_certificate`).

    Parameters
    ----------
    setup, design, target_factor, max_eval, models, progress
        As :func:`yaw_security_design`; ``design`` from :func:`yaw_scheduled_gains`.

    Returns
    -------
    dict
        'ok', 'rho', 'P' (None unless proven), 'lower_bound', 'lower_bounds' (per vertex),
        'history' (of the search), 'vertices', 'seconds'.
    """
    t0 = time.perf_counter()
    loop = relaxed_yaw_loop(setup, design, models=models)
    lbs = np.array([certify.mean_system_hinf(loop, v, 120)[0] for v in range(loop.n_vertices)])
    out = {"ok": False, "rho": float("nan"), "P": None, "lower_bound": float(lbs.max()),
           "lower_bounds": lbs.tolist(), "vertices": int(loop.n_vertices), "history": []}
    _progress(progress, f"analysis: relaxed yaw loop, {loop.n_vertices} vertices, lower bound "
                        f"{lbs.max():.6g}")
    if not np.all(np.isfinite(lbs)):
        out.update(reason="the delay-mean loop is unstable at some vertex",
                   seconds=time.perf_counter() - t0)
        return out
    data = certify._vertex_data(loop, None, 1e-6)
    rho = target_factor * float(lbs.max())
    best, history = _common_P_search(loop, loop, data, rho, max_eval, 1e-9, 1e-10, progress,
                                     LMI_RICCATI_TOL)
    out["history"] = _jsonable(history)
    if best is None:
        out.update(reason=f"no common P passed the proof at rho = {rho:.5g}",
                   seconds=time.perf_counter() - t0)
        return out
    out.update(ok=True, rho=float(best[0]), P=best[1], verified=best[3].passed,
               seconds=time.perf_counter() - t0)
    return out


def yaw_security_design(setup: Setup | None = None, *, observer: str = "hover",
                        models: DesignModels | None = None, target_factor: float | None = None,
                        max_eval: int = 3000, progress=None):
    """Our security design scheduled on the yaw premise (``ours_yaw`` / ``ours_yaw_observer``).

    :func:`yaw_scheduled_gains` (default setup: the paper's with ``fuzzy.yaw_points`` =
    :data:`YAW_POINTS`), then :func:`certify_yaw_design`. With the hover observer (default: it
    flies best) no P exists (module docstring): the result is a
    :class:`~qsec.design.results.DesignFailure` carrying the uncertified gains.

    Parameters
    ----------
    setup : Setup, optional
        With ``FuzzyParams.yaw_points``.
    observer : {'hover', 'yaw'}
    models : DesignModels, optional
    target_factor : float, optional
        Default :data:`~qsec.design.weights.SECURITY_TARGET_FACTOR`.
    max_eval : int
    progress : callable(str), optional

    Returns
    -------
    DesignResult or DesignFailure
    """
    t0 = time.perf_counter()
    setup = paper_setup().with_changes(fuzzy__yaw_points=YAW_POINTS) if setup is None else setup
    models = design_models(setup) if models is None else models
    name = "ours_yaw" if observer == "hover" else "ours_yaw_observer"
    label = ("ours (not the paper's): gains scheduled on the yaw premise from LMIs (Clarabel): "
             "the robust tracking LMI per yaw point, the H2 observer LMI "
             + ("at hover" if observer == "hover" else "per yaw point")
             + "; 64-rule model with psi a premise; estimated actuator attack cancelled")
    try:
        gains, syn = yaw_scheduled_gains(setup, True, models=models, observer=observer,
                                         progress=progress)
    except LmiSolveError as exc:
        return DesignFailure(name=name, stage="synthesis", reason=str(exc),
                             report={"synthesis": exc.info.as_dict()})
    factor = SECURITY_TARGET_FACTOR if target_factor is None else float(target_factor)
    cert = certify_yaw_design(setup, gains, target_factor=factor, max_eval=max_eval,
                              models=models, progress=progress)
    cert["method"] = "relaxed double sum over the yaw premise (relaxed_yaw_loop)"
    return _judged(setup, name, label, gains, {"synthesis": syn}, cert, t0)
