"""Designs whose gains come out of LMIs: rule-dependent (PDC) gains, certified (ours).

* :func:`pdc_security_design` (stored as ``ours_pdc``): the paper's architecture (observer (32)
  on the augmented model (25) with the smoothed attack states, controller (33)-(34) cancelling
  the estimated actuator attack) with gains from the LMIs of :mod:`qsec.design.pdc` (Clarabel):
  guaranteed-cost PDC gains K_j over the roll/pitch corners with
  :data:`~qsec.design.weights.TRACKING_WEIGHTS`, and the H2 observer gain with
  :data:`~qsec.design.weights.SECURITY_OBSERVER_WEIGHTS`, common by default
  (:data:`OBSERVER_SCHEDULE`);
* :func:`pdc_conventional_design` (stored as ``conventional_pdc``): the baseline after [43] by
  the same synthesis, without attack states (attacks are disturbances), no cancellation;
* :func:`lmi_security_design` (stored as ``ours_lmi``): common gains from the same LMIs.

All are certified by :func:`~qsec.design.certificate.certify_design` on the lifted loop with
delays: for PDC gains its vertices are the pairs (model rule i, controller rule k), since the
loop with plant and observer on the same grades h is sum_i sum_k h_i h_k of those loops and
the (MS-BRL) matrix is convex in the loop matrices. A failed solve or certificate gives a
:class:`~qsec.design.results.DesignFailure`.

The synthesis LMIs are delay-free (:data:`~qsec.design.pdc.SYNTHESIS_DELAYS`): only the
certificate depends on the delay probabilities, and :func:`pdc_gains` warns
(:class:`DelayFreeSynthesisWarning`) when they are non-zero. With ``tracking_delays='downlink'``
(default off: the stored designs) the tracking gain comes from :func:`qsec.ts.pdc_delayed_dlqr`
with the setup's downlink Bernoulli delay law in mean square (:data:`DOWNLINK_SYNTHESIS_DELAYS`).
"""

from __future__ import annotations

import time
import warnings

import numpy as np

from qsec.design import standin
from qsec.design.certificate import certify_design
from qsec.design.pdc import (SYNTHESIS_DELAYS, LmiSolveError, _checked_rules,
                             _scaled_lqr_weights, design_rules, gain_premises, gain_rule,
                             pdc_observer_gains, pdc_tracking_gains)
from qsec.design.results import DesignFailure, _assemble, _judged, _progress
from qsec.design.weights import (CONVENTIONAL_TARGET_FACTOR, LMI_GRADE_MISMATCH,
                                 LMI_RICCATI_TOL, SECURITY_OBSERVER_WEIGHTS,
                                 SECURITY_TARGET_FACTOR, _checked_weights, tracking_weights)
from qsec.model import fuzzy
from qsec.model.models import DesignModels, design_models
from qsec.model.params import Setup, _jsonable, paper_setup
from qsec.ts import LmiError, TSModel, pdc_delayed_dlqr

__all__ = ["pdc_security_design", "pdc_conventional_design", "lmi_security_design", "pdc_gains",
           "observer_noise", "DelayFreeSynthesisWarning", "TRACKING_DELAYS",
           "DOWNLINK_SYNTHESIS_DELAYS",
           "CONVENTIONAL_DISTURBANCE_STD", "OBSERVER_SCHEDULE"]

OBSERVER_SCHEDULE = "hover"
"""How the observer gain is scheduled (ours): ``'hover'``, one gain from the H2 LMI of the hover
model; ``'pdc'``, one per roll/pitch corner (:func:`qsec.design.pdc.pdc_observer_gains`). Hover,
because the estimated roll and pitch that would schedule it are noisy and mismatched with the
plant's: corner-wise gains lose flights the hover gain does not (details/design.md)."""

TRACKING_DELAYS = ("free", "downlink")
"""Values of :func:`pdc_gains`'s ``tracking_delays``: the delay-free tracking LMI (default) or
that of :func:`qsec.ts.pdc_delayed_dlqr` with the setup's downlink delay law."""

DOWNLINK_SYNTHESIS_DELAYS = ("downlink in the tracking LMI (qsec.ts.pdc_delayed_dlqr, mean "
                             "square); uplink not in the synthesis LMIs (delay-free observer "
                             "LMI); both in the certificate")
"""The record's ``delays`` with ``tracking_delays='downlink'``."""


class DelayFreeSynthesisWarning(UserWarning):
    """The setup has delays but the synthesis LMIs of :func:`pdc_gains` are delay-free.

    With ``tracking_delays='downlink'`` (:func:`qsec.ts.pdc_delayed_dlqr`: 0.57 % on the
    paper's law, REPRODUCTION.md) it names only the uplink delay (the observer LMI).

    Examples
    --------
    >>> issubclass(DelayFreeSynthesisWarning, UserWarning)
    True
    """


CONVENTIONAL_DISTURBANCE_STD = 0.05
"""Process std of v assumed by the conventional observer (ours; the Kalman baseline's value)."""


def _checked_tracking_delays(tracking_delays):
    if not isinstance(tracking_delays, str) or tracking_delays not in TRACKING_DELAYS:
        raise ValueError(f"tracking_delays: must be one of {TRACKING_DELAYS}, got "
                         f"{tracking_delays!r}")
    return tracking_delays


_DOWNLINK_LABEL = "; tracking LMI with the downlink delay law (qsec.ts.pdc_delayed_dlqr)"


def observer_noise(setup: Setup, attack_states: bool, observer_weights=None):
    """(process std, measurement std, weights record) the H2 observer LMI assumes.

    Security architecture: :data:`~qsec.design.weights.SECURITY_OBSERVER_WEIGHTS` (with
    ``observer_weights`` overrides) on v, delta_a, delta_s; conventional:
    :data:`CONVENTIONAL_DISTURBANCE_STD` on v and the stand-in's measurement std.
    """
    if attack_states:
        w = dict(SECURITY_OBSERVER_WEIGHTS, **(observer_weights or {}))
        t = w["torque_increment_std"]
        process = ([w["disturbance_std"]] * 12
                   + [w["thrust_increment_std"], t, t, w["yaw_torque_increment_std"],
                      w["sensor_increment_std"]])
        return process, [w["position_noise_std"]] * 3 + [w["angle_noise_std"]] * 3, w
    measurement = standin._measurement_std(setup, None).tolist()
    return ([CONVENTIONAL_DISTURBANCE_STD] * 12, measurement,
            {"disturbance_std": CONVENTIONAL_DISTURBANCE_STD, "measurement_std": measurement})


def pdc_gains(setup: Setup, attack_states: bool, *, models: DesignModels | None = None,
              lqr_weights=None, observer_weights=None, rules=None, observer_schedule=None,
              controller_schedule: str = "pdc", tracking_delays: str = "free", progress=None):
    """PDC gains of one architecture from the LMIs of :mod:`qsec.design.pdc` (uncertified).

    Parameters
    ----------
    setup : Setup
    attack_states : bool
        Security architecture (attack states, cancellation) or conventional.
    models : DesignModels, optional
        The models of ``setup``; default built here.
    lqr_weights : dict, optional
        Overrides of :data:`~qsec.design.weights.TRACKING_WEIGHTS`.
    observer_weights : dict, optional
        Overrides of :data:`~qsec.design.weights.SECURITY_OBSERVER_WEIGHTS` (security only).
    rules : sequence of int, optional
        Design rules (default :func:`qsec.design.pdc.design_rules`); every rule i takes the
        gains of rule ``gain_rule(i)``, which must be among them.
    observer_schedule : {'hover', 'pdc'}, optional
        Default :data:`OBSERVER_SCHEDULE`.
    controller_schedule : {'pdc', 'common'}
        PDC tracking gains per roll/pitch corner, or one robust gain for the corners.
    tracking_delays : {'free', 'downlink'}
        ``'free'`` (default): :func:`~qsec.design.pdc.pdc_tracking_gains`. ``'downlink'``:
        :func:`qsec.ts.pdc_delayed_dlqr` with the law (p, d_min, d_max) =
        (``setup.network.downlink_delay_probability``, ``*downlink_delay_bounds``) on the same
        models, rules, scaled weights and coordinates; its objective is the cost bound
        min trace(P0^-1 P_11), not max trace(X~), and it accepts Clarabel's
        'optimal_inaccurate' after the re-check (the record's status says which). Cost and
        comparison: docs/reproduction/details/delay_aware.md (4 corners, common: 226 s).
    progress : callable(str), optional

    Returns
    -------
    (ObserverBasedDesign, dict)
        Gains of all 32 rules (status 'uncertified') and the synthesis record (solves,
        weights, seconds, ``delays``; with the downlink LMI its ``downlink_delay_law``).

    Raises
    ------
    LmiSolveError
        A solve that did not end accurately (no gains are returned then).

    Warns
    -----
    DelayFreeSynthesisWarning
        Once per call, when a delay probability of ``setup`` that the LMIs ignore is non-zero.

    Examples
    --------
    The record's ``delays`` (a solve takes seconds):

    >>> from qsec.design.pdc import SYNTHESIS_DELAYS
    >>> SYNTHESIS_DELAYS.split(";")[0]
    'not in the synthesis LMIs (delay-free controller and observer LMIs)'
    >>> DOWNLINK_SYNTHESIS_DELAYS.split(";")[0]
    'downlink in the tracking LMI (qsec.ts.pdc_delayed_dlqr, mean square)'
    """
    _checked_tracking_delays(tracking_delays)
    # checked before the models are built: an unknown or ignored key must not pass silently
    if observer_weights is not None:
        if not attack_states:
            raise ValueError("observer_weights: the conventional observer takes none (it "
                             f"assumes CONVENTIONAL_DISTURBANCE_STD), got {observer_weights!r}")
        _checked_weights(SECURITY_OBSERVER_WEIGHTS, observer_weights, "observer_weights")
    models = design_models(setup) if models is None else models.check_setup(setup)
    rules = design_rules(setup) if rules is None else [int(r) for r in rules]
    missing = sorted(set(design_rules(setup)) - set(rules))
    if missing:
        raise ValueError(f"rules: every rule takes the gains of rule (i & mask); {missing} "
                         "missing")
    schedule = OBSERVER_SCHEDULE if observer_schedule is None else observer_schedule
    if schedule not in ("hover", "pdc"):
        raise ValueError(f"observer_schedule: must be 'hover' or 'pdc', got {schedule!r}")
    if controller_schedule not in ("pdc", "common"):
        raise ValueError("controller_schedule: must be 'pdc' or 'common', got "
                         f"{controller_schedule!r}")
    net = setup.network
    downlink = tracking_delays == "downlink"
    law = (float(net.downlink_delay_probability), *(int(b) for b in net.downlink_delay_bounds))
    if downlink and net.uplink_delay_probability:
        warnings.warn("pdc_gains: the downlink delay law is in the tracking LMI "
                      "(qsec.ts.pdc_delayed_dlqr), but the observer LMI is delay-free: the "
                      f"uplink delay probability {net.uplink_delay_probability:g} enters only "
                      "the certificate", DelayFreeSynthesisWarning, stacklevel=2)
    elif not downlink and (net.downlink_delay_probability or net.uplink_delay_probability):
        warnings.warn("pdc_gains: the controller and observer LMIs are delay-free; the delay "
                      f"probabilities (downlink {net.downlink_delay_probability:g}, uplink "
                      f"{net.uplink_delay_probability:g}) enter only the certificate (a "
                      "tracking LMI that carries the downlink delay: qsec.ts.pdc_delayed_dlqr)",
                      DelayFreeSynthesisWarning, stacklevel=2)
    t0 = time.perf_counter()
    state_w, input_w = tracking_weights(lqr_weights)
    if downlink:
        K, rec_k = _delayed_tracking_gains(models, state_w, input_w, rules, law,
                                           common=controller_schedule == "common")
    else:
        K, rec_k = pdc_tracking_gains(models, state_w, input_w, rules,
                                      common=controller_schedule == "common")
    _progress(progress, f"synthesis: {rec_k.problem}: {rec_k.status}, {rec_k.iterations} "
                        f"iterations, {rec_k.seconds:.1f} s")
    process, measurement, obs_w = observer_noise(setup, attack_states, observer_weights)
    L, rec_l = pdc_observer_gains(models, attack_states, process, measurement,
                                  "hover" if schedule == "hover" else rules)
    _progress(progress, f"synthesis: {rec_l.problem}: {rec_l.status}, {rec_l.iterations} "
                        f"iterations, {rec_l.seconds:.1f} s")
    if controller_schedule == "common" and schedule == "hover":
        # common gains stored as M = 1 (certified at the rules, like the Kalman designs)
        design = _assemble(setup, attack_states, K[rules[0]], L["hover"], "tmp", "")
    else:
        own = [gain_rule(i, setup) for i in range(fuzzy.n_rules(setup))]
        design = _assemble(setup, attack_states, [K[j] for j in own],
                           [L["hover"] if schedule == "hover" else L[j] for j in own], "tmp", "")
    return design, _record(rec_k, rec_l, t0, rules, schedule, controller_schedule, state_w,
                           input_w, obs_w, setup, law if downlink else None)


def _delayed_tracking_gains(models: DesignModels, state_weights, input_weights, rules, delay,
                            common: bool = False):
    """:func:`~qsec.design.pdc.pdc_tracking_gains` (models, weights, coordinates, return) by
    :func:`qsec.ts.pdc_delayed_dlqr` (Tanaka-Wang) under the input-delay law ``delay``."""
    import control
    rules = _checked_rules(rules, models.setup)
    Q, R, P0 = _scaled_lqr_weights(models, state_weights, input_weights)
    conv = models.conventional
    h = models.setup.h
    model = TSModel([control.ss(conv.A[i], conv.B[i], np.eye(12), np.zeros((12, 4)), h)
                     for i in rules])
    try:
        K, _, info = pdc_delayed_dlqr(model, Q, R, delay=tuple(delay), common=common,
                                      relaxation="tanaka-wang", scaling=P0)
    except LmiError as exc:
        raise LmiSolveError(str(exc), exc.info) from None
    K = np.asarray(K)
    return {j: -K[0 if common else a] for a, j in enumerate(rules)}, info


def _record(rec_k, rec_l, t0, rules, schedule, controller_schedule, state_w, input_w, obs_w,
            setup=None, downlink_law=None):
    """The manifest's synthesis record; ``downlink_law`` (p, d_min, d_max) or None (delay-free)."""
    record = {"method": "lmi", "solver": "CLARABEL",
              "status": {"controller": rec_k.status, "observer": rec_l.status},
              "seconds": time.perf_counter() - t0,
              "solves": [rec_k.as_dict(), rec_l.as_dict()],
              "design_rules": rules, "gain_premises": list(gain_premises(setup)),
              "observer_schedule": schedule, "controller_schedule": controller_schedule,
              "lqr_weights": {"state": list(state_w), "input": list(input_w)},
              "observer_weights": _jsonable(obs_w)}
    aware = downlink_law is not None
    if aware:
        record.update(tracking_delays="downlink", downlink_delay_law=list(downlink_law))
    record.update(delays_in_synthesis=aware,
                  delays=DOWNLINK_SYNTHESIS_DELAYS if aware else SYNTHESIS_DELAYS,
                  lmis={"controller": rec_k.problem + (", downlink delay in mean square"
                                                       if aware else ", delay-free"),
                        "observer": f"{rec_l.problem}, delay-free"})
    return record


def _design(setup, attack_states, name, label, target_factor, certify_options, models,
            progress, lqr_weights=None, observer_weights=None, max_eval=3000,
            controller_schedule="pdc", tracking_delays="free"):
    """Synthesis (:func:`pdc_gains`) and certificate of one LMI design, judged."""
    t0 = time.perf_counter()
    if tracking_delays == "downlink":
        label += _DOWNLINK_LABEL
    setup = paper_setup() if setup is None else setup
    models = design_models(setup) if models is None else models.check_setup(setup)
    try:
        gains, syn = pdc_gains(setup, attack_states, models=models, lqr_weights=lqr_weights,
                               observer_weights=observer_weights, progress=progress,
                               controller_schedule=controller_schedule,
                               tracking_delays=tracking_delays)
    except LmiSolveError as exc:
        return DesignFailure(name=name, stage="synthesis", reason=str(exc),
                             report={"synthesis": exc.info.as_dict()})
    opts = {"target_factor": target_factor, "riccati_tol": LMI_RICCATI_TOL,
            **(certify_options or {})}
    cert = certify_design(setup, gains, max_eval=max_eval, progress=progress, models=models,
                          **opts)
    return _judged(setup, name, label, gains, {"synthesis": syn}, cert, t0)


def pdc_security_design(setup: Setup | None = None, *, models: DesignModels | None = None,
                        lqr_weights=None, observer_weights=None, certify_options=None,
                        max_eval: int = 3000, tracking_delays: str = "free", progress=None):
    """Our security design with PDC gains from LMIs (module docstring), certified.

    Parameters
    ----------
    setup : Setup, optional
        Default :func:`qsec.model.params.paper_setup`.
    models : DesignModels, optional
    lqr_weights, observer_weights : dict, optional
        Overrides of the named weights (:func:`pdc_gains`).
    certify_options : dict, optional
        Keyword arguments of :func:`~qsec.design.certificate.certify_design` (default
        ``target_factor`` :data:`~qsec.design.weights.SECURITY_TARGET_FACTOR`, ``riccati_tol``
        :data:`~qsec.design.weights.LMI_RICCATI_TOL`).
    max_eval : int
        Evaluation budget of the common-P search.
    tracking_delays : {'free', 'downlink'}
        The tracking LMI (:func:`pdc_gains`).
    progress : callable(str), optional

    Returns
    -------
    DesignResult or DesignFailure
    """
    _checked_tracking_delays(tracking_delays)
    label = ("ours (not the paper's): PDC gains from LMIs (Clarabel) scheduled on roll and "
             "pitch, observer on the augmented model (d attack lags), estimated actuator "
             "attack cancelled; certified by one common P over every (model rule, controller "
             "rule) pair and delay mode (plant and observer on the same grades)")
    return _design(setup, True, "ours_pdc", label, SECURITY_TARGET_FACTOR, certify_options,
                   models, progress, lqr_weights, observer_weights, max_eval,
                   tracking_delays=tracking_delays)


def pdc_conventional_design(setup: Setup | None = None, *, models: DesignModels | None = None,
                            lqr_weights=None, certify_options=None, max_eval: int = 3000,
                            tracking_delays: str = "free", progress=None):
    """The conventional baseline ([43]) by the same LMI synthesis, certified with delays.

    No attack states (attacks are disturbances), no cancellation (K1 = 0), gains from the
    delay-free LMIs of :mod:`qsec.design.pdc`; certified against w = [v, n, f_a, f_s, r].
    Parameters as :func:`pdc_security_design` (default ``target_factor`` =
    :data:`~qsec.design.weights.CONVENTIONAL_TARGET_FACTOR`).

    Returns
    -------
    DesignResult or DesignFailure
    """
    _checked_tracking_delays(tracking_delays)
    label = ("conventional baseline after [43] (ours): PDC gains from LMIs (Clarabel), "
             "observer without attack states, no cancellation, "
             + ("observer " if tracking_delays == "downlink" else "") + "designed without delays")
    return _design(setup, False, "conventional_pdc", label, CONVENTIONAL_TARGET_FACTOR,
                   certify_options, models, progress, lqr_weights, None, max_eval,
                   tracking_delays=tracking_delays)


def _checked_mismatch(mismatch):
    """``mismatch`` as a tuple of 5 grade bounds in [0, 1] (or None); ValueError otherwise."""
    if mismatch is None:
        return None
    n = len(fuzzy.PREMISE_NAMES)
    try:
        delta = np.asarray(mismatch, dtype=float)
    except (TypeError, ValueError):
        delta = None
    if delta is None or delta.shape != (n,) or not np.all((delta >= 0) & (delta <= 1)):
        raise ValueError(f"mismatch: must be {n} grade bounds in [0, 1] (order of "
                         f"PREMISE_NAMES) or None, got {mismatch!r}")
    return tuple(float(x) for x in delta)


def lmi_security_design(setup: Setup | None = None, *, models: DesignModels | None = None,
                        lqr_weights=None, observer_weights=None, certify_options=None,
                        max_eval: int = 3000, mismatch=LMI_GRADE_MISMATCH,
                        mismatch_rounds: int = 1, tracking_delays: str = "free",
                        progress=None):
    """Our security design with common gains from LMIs (stored as ``ours_lmi``), certified.

    The robust (common-gain) tracking LMI over the four roll/pitch corners and the hover H2
    observer LMI of :mod:`qsec.design.pdc`; certified at the 32 rules and checked at the
    membership-mismatch vertices of ``mismatch``. (The certificate of its PDC sibling
    :func:`pdc_security_design` was not found: REPRODUCTION.md, 'LMI design'.) Other
    parameters as :func:`pdc_security_design`.

    Parameters
    ----------
    mismatch : sequence of 5 float or None
        Bound on |G_q(X) - G_q(X-hat)| (default :data:`~qsec.design.weights.LMI_GRADE_MISMATCH`);
        the manifest's ``mismatch_covered`` says whether P proves it. None: the rules only.
    mismatch_rounds : int
        Rounds of the active-set search (:func:`qsec.certify.active_set_common_P`); 1 only
        checks the rules' P at the vertices (seconds), more cost minutes each.
    tracking_delays : {'free', 'downlink'}
        The tracking LMI (:func:`pdc_gains`; default the delay-free one, the stored gains).

    Returns
    -------
    DesignResult or DesignFailure
    """
    mismatch = _checked_mismatch(mismatch)
    _checked_tracking_delays(tracking_delays)
    if int(mismatch_rounds) < 1:
        raise ValueError(f"mismatch_rounds: must be >= 1, got {mismatch_rounds}")
    opts = {"mismatch": mismatch, "mismatch_rounds": int(mismatch_rounds),
            **(certify_options or {})}
    label = ("ours (not the paper's): common gains from LMIs (Clarabel): the robust tracking "
             "LMI over the roll/pitch corners and the hover H2 observer LMI on the augmented "
             "model (d attack lags), estimated actuator attack cancelled; certified by one "
             "common P over all rules and delay modes")
    return _design(setup, True, "ours_lmi", label, SECURITY_TARGET_FACTOR, opts,
                   models, progress, lqr_weights, observer_weights, max_eval,
                   controller_schedule="common", tracking_delays=tracking_delays)
