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
"""LQR weights of the tracking controller K of both designs (ours): diagonal state and input
weights, chosen by a screen on the nonlinear plant (REPRODUCTION.md, 'Design'; notes)."""

PREVIOUS_TRACKING_WEIGHTS = {"position": 6.34, "velocity": 28.4, "angle": 36.0, "rate": 5.14,
                             "yaw": 15.8, "thrust_input": 0.0227, "torque_input": 1.5}
"""The tracking weights shipped before the re-screen (the ablation table): they missed the x/y
tracking target 0.15 m."""

SECURITY_OBSERVER_WEIGHTS = {"disturbance_std": 0.00624, "thrust_increment_std": 0.657,
                             "torque_increment_std": 0.00088,
                             "yaw_torque_increment_std": 0.000197,
                             "sensor_increment_std": 0.00734,
                             "position_noise_std": 0.0111, "angle_noise_std": 0.00911}
"""Kalman weights of the security observer (ours): std per sample of v, delta_a, delta_s and the
measurement noise; slow torque-attack estimation costs a large rho (REPRODUCTION.md, 'Design')."""

CONVENTIONAL_TARGET_FACTOR = 2.0
"""Level of the common-P search of ``conventional`` as a multiple of its rigorous lower bound
(ours; 1.25 finds no P: notes)."""

SECURITY_TARGET_FACTOR = 4.0
"""Level of the common-P search of ``ours_security`` as a multiple of its rigorous lower bound
(ours; at 1.25 the search finds no P, details/design.md)."""

CHECKED_GRADE_MISMATCH = (1.0, 0.1, 0.1, 0.1, 0.1)
"""Bound on |G_q(X) - G_q(X-hat)| (order of :data:`qsec.fuzzy.PREMISE_NAMES`; z2 moves no model:
1.0) at which ``ours_security``'s certificate is checked (ours; every flown sample after 10 s)."""

LMI_GRADE_MISMATCH = (1.0, 0.09, 0.04, 0.08, 0.05)
"""The same for ``ours_lmi`` (ours): the largest mismatch after 10 s along its 100 flights
(:func:`qsec.report.ablation.flown_grade_mismatch`), rounded up to 0.01."""

LMI_RICCATI_TOL = 1e-10
"""Where the LMI designs' certificates stop the averaged Riccati iteration that starts their
search (ours): 1e-11 lies below its rounding noise (details/design.md); the proof judges any P."""

PREVIOUS_OBSERVER_WEIGHTS = {"disturbance_std": 0.05, "thrust_increment_std": 2.0,
                             "torque_increment_std": 0.1, "yaw_torque_increment_std": 0.1,
                             "sensor_increment_std": 0.05,
                             "position_noise_std": 0.01, "angle_noise_std": 0.01}
"""The weights of the first shipped design (the ablation table), with the stand-in's LQR."""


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
