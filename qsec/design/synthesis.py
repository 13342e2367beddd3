"""Synthesis of the common gains (steps 1-2): tracking controller K and observer gain L.

Architecture (eqs. (25), (32)-(34)): augmented state X-bar = [X; F_a; F_s] with the smoothed
attack models (7)-(10); observer (32) with a common gain L; controller (33)-(34)
U = U0 + K1 X-hat + K2 (X-hat - X-bar_r) with K1 = [0, -C_fa, 0] (cancels the estimated actuator
attack) and K2 = [K, 0, 0]. Common gains (M = 1): :func:`model_spread` measures the spread of
the 32 local models, which grows with the widened operating-point box (D18).

1. Controller: LQR gain of the hover model with :data:`~qsec.design.weights.TRACKING_WEIGHTS`.
2. Observer, Kalman: the steady-state Kalman gain of the hover augmented model with
   :data:`~qsec.design.weights.SECURITY_OBSERVER_WEIGHTS` (:func:`kalman_security_gains`).
3. Observer, H-infinity: the central filter (:func:`qsec.design.filters.hinf_filter_gain`) of
   the centre model at rho_d = factor * rho_o*, regularized by fictitious channels along the
   model spread (kappa); theta = (kappa, factor, input_scale) minimizes
   max_{i in corners} ||T_i^mean(theta)||^2 of the lifted delay-mean loop (:func:`synthesize`).
"""

from __future__ import annotations

import time

import control
import numpy as np

from qsec import certify
from qsec.design import standin
from qsec.design.filters import _filter_data, hinf_filter_gain, optimal_filter_level
from qsec.design.results import _assemble, _progress
from qsec.design.weights import SECURITY_OBSERVER_WEIGHTS, _checked_weights, tracking_weights
from qsec.gains import ObserverBasedDesign
from qsec.model import fuzzy
from qsec.model.models import DesignModels, design_models
from qsec.model.params import Setup

__all__ = ["model_spread", "design_vertices", "tracking_gain", "observer_gain",
           "synthesis_objective", "synthesize", "kalman_security_gains", "DEFAULT_GRID",
           "QUICK_GRID"]


def model_spread(setup: Setup, *, models: DesignModels | None = None) -> dict:
    """Measured spread of the 32 discrete local models (the justification of common gains).

    Returns
    -------
    dict
        'max_dA', 'max_dB' (largest entry of A_i - A_j, B_i - B_j over all pairs),
        'within_cluster_dA', 'within_cluster_dB' (the same inside the four (phi_1, theta_1)
        clusters), 'relative_dA' (max |dA| / ||hA||_max).
    """
    models = design_models(setup) if models is None else models.check_setup(setup)
    A, B = models.conventional.A, models.conventional.B

    def spread(X):
        return float(np.abs(X[:, None] - X[None]).max())

    tab = fuzzy.rule_table()
    clusters = [np.flatnonzero((tab[:, 1] == s1) & (tab[:, 3] == s2))
                for s1 in (0, 1) for s2 in (0, 1)]
    return {"max_dA": spread(A), "max_dB": spread(B),
            "within_cluster_dA": max(spread(A[idx]) for idx in clusters),
            "within_cluster_dB": max(spread(B[idx]) for idx in clusters),
            "relative_dA": float(spread(A) / np.abs(A - np.eye(12)).max())}


def design_vertices(setup: Setup) -> list:
    """The four design vertices: rules with (phi_1, theta_1) at their corners, others low."""
    tab = fuzzy.rule_table()
    return [int(i) for i in np.flatnonzero((tab[:, 0] == 0) & (tab[:, 2] == 0) & (tab[:, 4] == 0))]


def observer_gain(setup: Setup, attack_states: bool, level_factor: float,
                  robustness: float = 0.0, *, models: DesignModels | None = None):
    """Observer gain L: central H-infinity filter of the centre model at rho_d = factor rho_o*.

    With ``robustness`` = kappa > 0 the model-spread directions are added as fictitious
    channels (input kappa U, output kappa sigma V^T): the S-procedure form of the robust filter
    with a fixed multiplier, used here as a regularizer (the unweighted S-procedure, which would
    guarantee all 32 rules, is infeasible for every level: measured).

    Returns
    -------
    dict with 'L', 'rho_opt' (rho_o* of the regularized problem), 'rho_design'.
    """
    m, Ac, Bc, U, V, sigma, G, D, Cz = _filter_data(setup, attack_states, models)
    if robustness > 0 and U is not None:
        B = np.hstack([G, robustness * U])
        Dx = np.hstack([D, np.zeros((D.shape[0], U.shape[1]))])
        Czx = np.vstack([Cz, robustness * sigma * V.T])
    else:
        B, Dx, Czx = G, D, Cz
    Cm = m.C[0]
    rho_opt = optimal_filter_level(Ac, B, Cm, Dx, Czx)
    if not np.isfinite(rho_opt):
        return {"L": None, "rho_opt": rho_opt, "rho_design": np.inf}
    rd = level_factor * rho_opt
    L, why = hinf_filter_gain(Ac, B, Cm, Dx, Czx, rd)
    return {"L": L, "rho_opt": float(rho_opt), "rho_design": float(rd), "reason": why}


def tracking_gain(setup: Setup, input_scale: float = 1.0, state_weights=None, *,
                  models: DesignModels | None = None):
    """State-feedback gain K (u = K x) of the centre plant model by ``control.dlqr``.

    Weights: the stand-in LQR weights (:data:`qsec.standin.DEFAULT_STATE_WEIGHTS`,
    :data:`~qsec.standin.DEFAULT_INPUT_WEIGHTS`), the input weights scaled by ``input_scale``.
    """
    models = design_models(setup) if models is None else models.check_setup(setup)
    m = models.conventional
    Ac = 0.5 * (m.A.max(axis=0) + m.A.min(axis=0))
    Bc = 0.5 * (m.B.max(axis=0) + m.B.min(axis=0))
    sw = standin.DEFAULT_STATE_WEIGHTS if state_weights is None else state_weights
    K, _, _ = control.dlqr(Ac, Bc, np.diag(sw),
                           input_scale * np.diag(standin.DEFAULT_INPUT_WEIGHTS))
    return -np.asarray(K)


def synthesis_objective(setup: Setup, design: ObserverBasedDesign, vertices, n_freq=200, *,
                        models: DesignModels | None = None) -> float:
    """max over the given vertices of the squared peak gain of the lifted mean system.

    This is the lower bound (:func:`qsec.certify.mean_system_hinf`) of the certified rho at
    those vertices: the quantity the synthesis grid minimizes.
    """
    models = design_models(setup) if models is None else models.check_setup(setup)
    try:
        loop = certify.lifted_loop(setup, design, models.augmented(design.attack_states),
                                   vertices=vertices)
    except ValueError:
        return np.inf
    return max(certify.mean_system_hinf(loop, v, n_freq)[0] for v in range(loop.n_vertices))


DEFAULT_GRID = {"level_factor": (1.1, 1.5, 3.0, 10.0), "robustness": (0.0, 0.3, 1.0, 3.0),
                "input_scale": (1.0,)}
QUICK_GRID = {"level_factor": (1.5, 3.0), "robustness": (0.0, 1.0), "input_scale": (1.0,)}


def synthesize(setup: Setup, attack_states: bool = True, grid=None, vertices=None,
               progress=None, *, models: DesignModels | None = None) -> dict:
    """Two-step synthesis: filter gain L (robust H-infinity filter) and LQR K, over a grid.

    The optimization written down: minimize over theta = (level_factor, robustness,
    input_scale) the largest squared H-infinity norm of the lifted mean loop over the design
    vertices (:func:`synthesis_objective`), where L(theta) is the central H-infinity filter of
    the centre model and K(theta) the LQR gain (both exact Riccati solutions).

    Returns
    -------
    dict with 'K', 'L', 'theta', 'objective', 'table' (every grid point), 'seconds'.
    """
    t0 = time.perf_counter()
    models = design_models(setup) if models is None else models.check_setup(setup)
    grid = DEFAULT_GRID if grid is None else grid
    vertices = design_vertices(setup) if vertices is None else list(vertices)
    table = []
    best = None
    Ks = {s: tracking_gain(setup, s, models=models) for s in grid["input_scale"]}
    for kappa in grid["robustness"]:
        for lf in grid["level_factor"]:
            obs = observer_gain(setup, attack_states, lf, kappa, models=models)
            for s, K in Ks.items():
                row = {"level_factor": lf, "robustness": kappa, "input_scale": s,
                       "rho_filter_opt": obs["rho_opt"], "rho_filter_design": obs["rho_design"]}
                if obs["L"] is None:
                    row["objective"] = np.inf
                else:
                    d = _assemble(setup, attack_states, K, obs["L"], "tmp", "tmp")
                    row["objective"] = synthesis_objective(setup, d, vertices, models=models)
                table.append(row)
                _progress(progress, f"synthesis: kappa={kappa:g} factor={lf:g} input_scale={s:g}"
                                    f" -> objective {row['objective']:.4g}")
                if best is None or row["objective"] < best[0]:
                    best = (row["objective"], K, obs["L"], row)
    return {"K": best[1], "L": best[2], "theta": best[3], "objective": float(best[0]),
            "table": table, "vertices": vertices, "seconds": time.perf_counter() - t0}


def kalman_security_gains(setup: Setup, kalman_weights=None, lqr_weights=None, *,
                          models: DesignModels | None = None):
    """Gains of the Kalman security design from named weights (synthesis only, uncertified).

    Parameters
    ----------
    setup : Setup
    kalman_weights : dict, optional
        Overrides of :data:`SECURITY_OBSERVER_WEIGHTS`.
    lqr_weights : dict or 'standin', optional
        See :func:`~qsec.design.weights.tracking_weights`.
    models : DesignModels, optional
        The models of ``setup``; the stand-in takes its hover models from them (default:
        the stand-in builds its hover models).

    Returns
    -------
    (ObserverBasedDesign, dict)
        The stand-in construction (``control.dlqr`` x ``control.dlqe`` on the hover models)
        with these weights, and the checked observer weights.
    """
    w = _checked_weights(SECURITY_OBSERVER_WEIGHTS, kalman_weights, "kalman_weights")
    state_w, input_w = tracking_weights(lqr_weights)
    t_std, y_std = w["torque_increment_std"], w["yaw_torque_increment_std"]
    gains = standin.standin_security_design(
        setup, state_weights=state_w, input_weights=input_w,
        actuator_increment_std=(w["thrust_increment_std"], t_std, t_std, y_std),
        disturbance_std=w["disturbance_std"], sensor_increment_std=w["sensor_increment_std"],
        measurement_std=(w["position_noise_std"],) * 3 + (w["angle_noise_std"],) * 3,
        models=models)
    return gains, w
