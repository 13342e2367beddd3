"""Stand-in designs (ours, not the paper's): discrete LQR and Kalman gains at hover.

A named baseline: common gains (M = 1) by ``control.dlqr`` and ``control.dlqe`` on the hover
model (premises zero, psi = local_model_yaw), with weights of our choice.

* :func:`standin_security_design`: the paper's architecture, observer (32) on the augmented
  model, controller (33) cancelling the estimated actuator attack:
  U = U0 - f-hat_a(k) - K_lqr (X-hat - X_r), i.e. K1 = [0, -C_fa, 0], K2 = [-K_lqr, 0, 0];
* :func:`standin_conventional_design`: the same LQR, observer without attack states (attacks
  as disturbances), no cancellation: K1 = 0, K2 = -K_lqr.

Without ``models`` the hover models are built here (one linearization, none at the 32 operating
points). The floor of :mod:`qsec.design`: it imports no other design module.
"""

from __future__ import annotations

import control
import numpy as np

from qsec.gains import ObserverBasedDesign
from qsec.model.augmented import AugmentedModels, augmented_models
from qsec.model.models import DesignModels
from qsec.model.params import Setup

__all__ = ["lqr_tracking_gain", "standin_security_design", "standin_conventional_design",
           "DEFAULT_STATE_WEIGHTS", "DEFAULT_INPUT_WEIGHTS"]

DEFAULT_STATE_WEIGHTS = (1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 10.0, 1.0, 10.0, 1.0, 100.0, 1.0)
"""LQR state weights: positions, velocities, rates 1; roll, pitch 10; yaw 100 so that the
1.57 rad initial yaw error is removed before the position loop acts (our choice)."""
DEFAULT_INPUT_WEIGHTS = (0.1, 1.0, 1.0, 1.0)
"""LQR input weights on (F, tau_phi, tau_theta, tau_psi) (our choice)."""


def _hover_models(setup: Setup, attack_states: bool,
                  models: DesignModels | None) -> AugmentedModels:
    """The hover augmented model: from ``models`` (checked against ``setup``) or built here."""
    if models is None:
        return augmented_models(setup, attack_states=attack_states, rules="hover")
    return models.check_setup(setup).augmented(attack_states, rules="hover")


def lqr_tracking_gain(setup: Setup, state_weights=DEFAULT_STATE_WEIGHTS,
                      input_weights=DEFAULT_INPUT_WEIGHTS, *,
                      models: DesignModels | None = None) -> np.ndarray:
    """Discrete LQR gain K (4 x 12) of the hover model (I + h A_0, h B_0), via ``control.dlqr``."""
    m = _hover_models(setup, False, models)
    K, _, _ = control.dlqr(m.A[0], m.B[0], np.diag(state_weights), np.diag(input_weights))
    return np.asarray(K)


def _observer_gain(A, G, C, QN, RN):
    L, _, _ = control.dlqe(A, G, C, QN, RN)
    return np.asarray(L)


def _measurement_std(setup: Setup, measurement_std):
    """Kalman measurement-noise std per output (6,), floored at 1e-3 (well-posed Riccati)."""
    if measurement_std is None:
        measurement_std = setup.noise.measurement_noise_std
    mstd = np.broadcast_to(np.asarray(measurement_std, dtype=float), (6,)).copy()
    if not np.all(np.isfinite(mstd)) or mstd.min() < 0:
        raise ValueError("measurement_std: must be finite and >= 0 (one value or 6), got "
                         f"{measurement_std}")
    return np.maximum(mstd, 1e-3)


def standin_security_design(setup: Setup, state_weights=DEFAULT_STATE_WEIGHTS,
                            input_weights=DEFAULT_INPUT_WEIGHTS, disturbance_std: float = 0.05,
                            actuator_increment_std=(0.5, 1e-3, 1e-3, 1e-3),
                            sensor_increment_std: float = 0.05,
                            measurement_std: float | None = None, *,
                            models: DesignModels | None = None) -> ObserverBasedDesign:
    """Stand-in security design: dlqr + dlqe on the hover augmented model, attack cancelled.

    Parameters
    ----------
    setup : Setup
    state_weights, input_weights : sequences
        LQR weights (diagonal).
    disturbance_std : float
        Kalman process-noise std of v (per entry).
    actuator_increment_std : sequence of 4 floats
        Kalman std of the extrapolation error delta_a (how fast f_a may change per sample).
    sensor_increment_std : float
        Kalman std of delta_s.
    measurement_std : float or sequence of 6 floats, optional
        Kalman measurement-noise std (one, or per output x, y, z, phi, theta, psi); default
        the setup's ``measurement_noise_std``, floored at 1e-3 (a well-posed Riccati equation).
    models : DesignModels, optional
        The models of ``setup`` (their hover models are used); default built here.

    Returns
    -------
    ObserverBasedDesign
        Common gains (M = 1), status 'uncertified'.
    """
    m = _hover_models(setup, True, models)
    n = m.n_states
    K = lqr_tracking_gain(setup, state_weights, input_weights, models=models)
    K1 = np.zeros((4, n))
    K1[:, 12:16] = -np.eye(4)          # cancel f-hat_a(k) = C_fa F-hat_a(k)
    K2 = np.zeros((4, n))
    K2[:, :12] = -K
    mstd = _measurement_std(setup, measurement_std)
    QN = np.diag([disturbance_std**2] * 12 + list(np.square(actuator_increment_std))
                 + [sensor_increment_std**2])
    G = np.hstack([m.G[:, :12], m.G[:, 18:23]])
    L = _observer_gain(m.A[0], G, m.C[0], QN, np.diag(np.square(mstd)))
    return ObserverBasedDesign(
        name="standin_security", K1=K1, K2=K2, L=L, attack_states=True, lag=setup.lag,
        status="uncertified", label="stand-in (ours): dlqr/dlqe at hover, attack states, "
        "estimated actuator attack cancelled",
        info={"state_weights": list(state_weights), "input_weights": list(input_weights),
              "disturbance_std": disturbance_std,
              "actuator_increment_std": list(actuator_increment_std),
              "sensor_increment_std": sensor_increment_std, "measurement_std": mstd.tolist()})


def standin_conventional_design(setup: Setup, state_weights=DEFAULT_STATE_WEIGHTS,
                                input_weights=DEFAULT_INPUT_WEIGHTS, disturbance_std: float = 0.05,
                                measurement_std: float | None = None, *,
                                models: DesignModels | None = None) -> ObserverBasedDesign:
    """Stand-in conventional design: dlqr + dlqe on the hover plant model, no attack states.

    Parameters as :func:`standin_security_design` (``models``: their hover models are used).

    Returns
    -------
    ObserverBasedDesign
        Common gains (M = 1) on the 12-state plant, status 'uncertified'.
    """
    m = _hover_models(setup, False, models)
    K = lqr_tracking_gain(setup, state_weights, input_weights, models=models)
    mstd = _measurement_std(setup, measurement_std)
    L = _observer_gain(m.A[0], m.G[:, :12], m.C[0], disturbance_std**2 * np.eye(12),
                       np.diag(np.square(mstd)))
    return ObserverBasedDesign(
        name="standin_conventional", K1=np.zeros((4, 12)), K2=-K, L=L, attack_states=False,
        lag=setup.lag, status="uncertified",
        label="stand-in conventional (ours): dlqr/dlqe at hover, no attack states",
        info={"state_weights": list(state_weights), "input_weights": list(input_weights),
              "disturbance_std": disturbance_std, "measurement_std": mstd.tolist()})
