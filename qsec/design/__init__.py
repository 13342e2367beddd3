"""Our designs and the baselines: weights, gains, certificates, results and their storage.

Theorem 3 as printed cannot be satisfied (FINDINGS.md / REPRODUCTION.md), so the designs keep
the paper's architecture and replace its LMIs by a synthesis of the gains (Riccati equations or
LMIs) followed by a joint mean-square analysis of the delayed loop (:mod:`qsec.certify`) with
certificates proven in floating point. A failed step gives a :class:`DesignFailure`, never a
design marked certified. The models of a setup (:func:`qsec.model.models.design_models`) are
built once and passed down as ``models``; every entry point builds them when not given.

============================  ===============================================================
module                        contents
============================  ===============================================================
:mod:`~.security`             :func:`security_design`: ours (Kalman or H-infinity observer
                              on the augmented model, actuator attack cancelled), certified
:mod:`~.conventional`         :func:`conventional_design`: the baseline after [43] (no
                              attack states, designed without delays), certified with delays
:mod:`~.lmi_designs`          gains from LMIs (Clarabel), certified:
                              :func:`lmi_security_design` (``ours_lmi``, common gains),
                              :func:`pdc_security_design` (``ours_pdc``),
                              :func:`pdc_conventional_design` (``conventional_pdc``)
:mod:`~.pdc`                  the LMIs: :func:`pdc_tracking_gains`,
                              :func:`pdc_observer_gains`, :class:`LmiSolve` records
:mod:`~.certificate`          :func:`certify_design` (lower bounds, common P, floating-point
                              proof, mismatch and pair checks), :func:`standin_certificate`
:mod:`~.synthesis`            tracking and observer gains, the grid :func:`synthesize`,
                              :func:`kalman_security_gains`, :func:`model_spread`,
                              :func:`design_vertices`, :data:`DEFAULT_GRID`, :data:`QUICK_GRID`
:mod:`~.filters`              :func:`hinf_filter_gain`, :func:`filter_level_bracket`,
                              :func:`optimal_filter_level`, :func:`architecture_lower_bound`
:mod:`~.weights`              named weights and levels (:data:`TRACKING_WEIGHTS`,
                              :data:`SECURITY_OBSERVER_WEIGHTS`, target factors,
                              :data:`CHECKED_GRADE_MISMATCH`), :func:`tracking_weights`
:mod:`~.results`              :class:`DesignResult`, :class:`DesignFailure`,
                              :func:`save_result`
:mod:`~.standin`              the stand-in baseline: dlqr/dlqe gains at hover (the floor of
                              the subpackage: it imports no other design module)
:mod:`~.yaw`                  gains scheduled on the yaw premise (``fuzzy.yaw_points``):
                              :func:`yaw_security_design` (``ours_yaw``),
                              :func:`yaw_scheduled_gains`, :func:`relaxed_yaw_loop`
============================  ===============================================================

Layers (import-linter contract "design layers"): yaw > security, conventional, lmi_designs >
certificate, synthesis > filters, weights, results, pdc > standin.
"""

from qsec.design import standin
from qsec.design.certificate import certify_design, standin_certificate
from qsec.design.conventional import conventional_design
from qsec.design.filters import (architecture_lower_bound, filter_level_bracket,
                                 hinf_filter_gain, optimal_filter_level)
from qsec.design.lmi_designs import (lmi_security_design, pdc_conventional_design, pdc_gains,
                                     pdc_security_design)
from qsec.design.pdc import (LmiSolve, LmiSolveError, design_rules, gain_rule,
                             pdc_observer_gains, pdc_tracking_gains)
from qsec.design.results import DesignFailure, DesignResult, save_result
from qsec.design.security import security_design
from qsec.design.synthesis import (DEFAULT_GRID, QUICK_GRID, design_vertices,
                                   kalman_security_gains, model_spread, observer_gain,
                                   synthesis_objective, synthesize, tracking_gain)
from qsec.design.weights import (CHECKED_GRADE_MISMATCH, CONVENTIONAL_TARGET_FACTOR,
                                 PREVIOUS_OBSERVER_WEIGHTS, PREVIOUS_TRACKING_WEIGHTS,
                                 SECURITY_OBSERVER_WEIGHTS, SECURITY_TARGET_FACTOR,
                                 TRACKING_WEIGHTS, tracking_weights)
from qsec.design.yaw import relaxed_yaw_loop, yaw_scheduled_gains, yaw_security_design

__all__ = [
    "security_design", "conventional_design", "lmi_security_design", "pdc_security_design",
    "pdc_conventional_design", "pdc_gains", "pdc_tracking_gains", "pdc_observer_gains",
    "LmiSolve", "LmiSolveError", "design_rules", "gain_rule", "yaw_security_design",
    "yaw_scheduled_gains", "relaxed_yaw_loop", "certify_design", "standin_certificate",
    "synthesize", "synthesis_objective", "tracking_gain", "observer_gain",
    "kalman_security_gains", "model_spread", "design_vertices", "DEFAULT_GRID", "QUICK_GRID",
    "hinf_filter_gain", "optimal_filter_level", "filter_level_bracket",
    "architecture_lower_bound", "TRACKING_WEIGHTS", "PREVIOUS_TRACKING_WEIGHTS",
    "SECURITY_OBSERVER_WEIGHTS", "PREVIOUS_OBSERVER_WEIGHTS", "SECURITY_TARGET_FACTOR",
    "CONVENTIONAL_TARGET_FACTOR", "CHECKED_GRADE_MISMATCH", "tracking_weights",
    "DesignResult", "DesignFailure", "save_result", "standin",
]
