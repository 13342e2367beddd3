"""The named weights and levels of our designs (ours, printed nowhere in the paper).

* :data:`TRACKING_WEIGHTS`: LQR weights of the tracking controller K (both designs), and
  :data:`PREVIOUS_TRACKING_WEIGHTS`, the ones shipped before the re-screen;
* :data:`SECURITY_OBSERVER_WEIGHTS`: Kalman weights of the security observer, and
  :data:`PREVIOUS_OBSERVER_WEIGHTS`, those of the first shipped design;
* :data:`SECURITY_TARGET_FACTOR`, :data:`CONVENTIONAL_TARGET_FACTOR`: the level of the
  common-P search as a multiple of the rigorous lower bound;
* :data:`CHECKED_GRADE_MISMATCH`: the plant/observer premise-grade mismatch at which the
  certificate of ``ours_security`` is checked; :data:`LMI_GRADE_MISMATCH`, the one measured
  along the flights of ``ours_lmi``, at which its certificate is checked;
* :data:`LMI_RICCATI_TOL`: where the LMI designs' certificates stop the averaged Riccati
  iteration that starts their common-P search;
* :func:`tracking_weights`: the LQR diagonals from named weights with checked overrides.

The weight sets were chosen by a screen on the *nonlinear* plant
(``benchmarks/design_screen.py``): the gains must fly the paper's scenario.
"""

from __future__ import annotations

import numpy as np

from qsec.design import standin

__all__ = ["TRACKING_WEIGHTS", "PREVIOUS_TRACKING_WEIGHTS", "SECURITY_OBSERVER_WEIGHTS",
           "PREVIOUS_OBSERVER_WEIGHTS", "CONVENTIONAL_TARGET_FACTOR", "SECURITY_TARGET_FACTOR",
           "CHECKED_GRADE_MISMATCH", "LMI_GRADE_MISMATCH", "LMI_RICCATI_TOL", "tracking_weights"]

TRACKING_WEIGHTS = {"position": 10.2, "velocity": 326.0, "angle": 56.8, "rate": 0.807,
                    "yaw": 15.4, "thrust_input": 0.0811, "torque_input": 0.884}
"""LQR weights of the tracking controller K (ours; both shipped designs use the same K):
diagonal state weights on positions, velocities, roll/pitch, angular rates and yaw, input
weights on the thrust and the torques. Chosen, with :data:`SECURITY_OBSERVER_WEIGHTS`, by a
screen on the *nonlinear* plant in the paper's scenario (REPRODUCTION.md, 'Design'); then
re-screened alone (observer fixed, about 160 candidates, 10-30 runs each, the best 7 on 100
runs) for the x/y tracking target, which :data:`PREVIOUS_TRACKING_WEIGHTS` missed."""

PREVIOUS_TRACKING_WEIGHTS = {"position": 6.34, "velocity": 28.4, "angle": 36.0, "rate": 5.14,
                             "yaw": 15.8, "thrust_input": 0.0227, "torque_input": 1.5}
"""The tracking weights shipped before the re-screen (kept for the ablation table): x / y
tracking RMS after 10 s 0.171 / 0.164 m against the target 0.15."""

SECURITY_OBSERVER_WEIGHTS = {"disturbance_std": 0.00624, "thrust_increment_std": 0.657,
                             "torque_increment_std": 0.00088,
                             "yaw_torque_increment_std": 0.000197,
                             "sensor_increment_std": 0.00734,
                             "position_noise_std": 0.0111, "angle_noise_std": 0.00911}
"""Kalman weights of the security observer (ours): std per sample of v, of the thrust,
roll/pitch-torque and yaw-torque increments delta_a, of delta_s, and the measurement-noise
std assumed on positions and on angles. Slow torque-attack estimation keeps the measurement
noise out of the cancelled torques; the price is a large certified rho (the worst case is a
slow torque ramp): see REPRODUCTION.md, 'Design'."""

CONVENTIONAL_TARGET_FACTOR = 2.0
"""Level of the common-P search of ``conventional`` as a multiple of its rigorous lower bound
(ours). With the re-screened tracking gain, 1.25 stopped at a max scaled eigenvalue of +1.7e-6
after 3001 evaluations (130 s)."""

SECURITY_TARGET_FACTOR = 4.0
"""Level of the common-P search of ``ours_security`` as a multiple of its rigorous lower bound
(ours). At 1.25 (the default of certify_design) the search found no P in 3001 evaluations
(42 min); at 4 it finds one in about 1400 evaluations (about 3 min on one core)."""

CHECKED_GRADE_MISMATCH = (1.0, 0.1, 0.1, 0.1, 0.1)
"""Bound delta_q on the plant/observer premise-grade mismatch |G_q(X) - G_q(X-hat)| at which
the certificate of ``ours_security`` is checked (ours; order of
:data:`qsec.fuzzy.PREMISE_NAMES`; z2 moves no local model, so any mismatch of it is immaterial:
1.0). The simulator flies the plant on h(X) and the observer on h(X-hat); the paper's proof
takes them equal. 0.1 contains every flown sample after 10 s (100 runs; the share is stored in
``data/design/scorecard.csv``). The unrestricted double sum (delta = 1) cannot be certified for
these gains: some frozen plant/observer pairs are not mean-square stable."""

LMI_GRADE_MISMATCH = (1.0, 0.09, 0.04, 0.08, 0.05)
"""Bound delta_q on the plant/observer premise-grade mismatch at which the certificate of
``ours_lmi`` is checked (ours; order and z2 as :data:`CHECKED_GRADE_MISMATCH`): the largest
|G_q(X) - G_q(X-hat)| after 10 s along its 100 flights of the paper scenario (seed 0,
:func:`qsec.report.ablation.flown_grade_mismatch`: 0.0876, 0.0361, 0.0775, 0.0408 on phi,
phi-dot, theta, theta-dot) rounded up to 0.01. Earlier samples exceed it (up to 0.45 within
the first 5 s; REPRODUCTION.md, 'LMI design')."""

LMI_RICCATI_TOL = 1e-10
"""Relative step at which the certificates of the LMI designs (``ours_lmi``,
``conventional_pdc``) stop the policy iteration of the vertex-averaged Riccati equation whose
solution scales and starts their common-P search (ours; the Kalman designs keep
:func:`~qsec.design.certificate.certify_design`'s 1e-11, from which their stored certificates
were made). Measured on ``ours_lmi``: from iteration 5 on the relative steps wander between
2e-11 and 1.2e-10, the rounding noise of the 91-state second-moment solves, so at 1e-11 all 80
iterations ran (about 300 s of one core) without changing the start beyond that noise; at 1e-10
the iteration stops after 5 (17 s). The start only scales the search: whatever P it ends at is
judged by the proof at every rule (REPRODUCTION.md, 'LMI design', time)."""

PREVIOUS_OBSERVER_WEIGHTS = {"disturbance_std": 0.05, "thrust_increment_std": 2.0,
                             "torque_increment_std": 0.1, "yaw_torque_increment_std": 0.1,
                             "sensor_increment_std": 0.05,
                             "position_noise_std": 0.01, "angle_noise_std": 0.01}
"""The weights of the first shipped design (kept for the ablation table), with the stand-in's
LQR weights :data:`qsec.standin.DEFAULT_STATE_WEIGHTS`."""


def _checked_weights(defaults: dict, overrides, field: str) -> dict:
    """``defaults`` updated by ``overrides``; unknown names and non-positive values raise."""
    w = dict(defaults)
    for key in (overrides or {}):
        if key not in w:
            raise ValueError(f"{field}.{key}: unknown; expected {sorted(w)}")
    w.update(overrides or {})
    for key, val in w.items():
        if not (np.isfinite(val) and val > 0):
            raise ValueError(f"{field}.{key}: must be finite and > 0, got {val}")
    return w


def tracking_weights(weights=None):
    """LQR (state, input) diagonals from :data:`TRACKING_WEIGHTS` with overrides (checked).

    ``weights='standin'`` gives the stand-in's :data:`qsec.standin.DEFAULT_STATE_WEIGHTS` and
    :data:`qsec.standin.DEFAULT_INPUT_WEIGHTS` (the first shipped design's controller).
    """
    if isinstance(weights, str):
        if weights != "standin":
            raise ValueError(f"lqr_weights: a dict of overrides or 'standin', got {weights!r}")
        return standin.DEFAULT_STATE_WEIGHTS, standin.DEFAULT_INPUT_WEIGHTS
    w = _checked_weights(TRACKING_WEIGHTS, weights, "tracking_weights")
    state = [w["position"], w["velocity"]] * 3 + [w["angle"], w["rate"]] * 2 + [w["yaw"], w["rate"]]
    inputs = [w["thrust_input"]] + [w["torque_input"]] * 3
    return tuple(state), tuple(inputs)
