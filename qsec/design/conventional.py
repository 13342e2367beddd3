"""The conventional baseline of the paper's [43] (ours): no attack states, delays ignored.

Observer without attack states (attacks are disturbances), designed without delays, no
cancellation (K1 = 0), the same LQR gain as ours; certified with delays
(:func:`conventional_design`).
"""

from __future__ import annotations

import time

from qsec.design import standin
from qsec.design.certificate import certify_design
from qsec.design.results import DesignFailure, _assemble, _judged, _progress
from qsec.design.synthesis import observer_gain, tracking_gain
from qsec.design.weights import CONVENTIONAL_TARGET_FACTOR, tracking_weights
from qsec.model.models import DesignModels, design_models
from qsec.model.params import Setup, _jsonable, paper_setup

__all__ = ["conventional_design"]


def conventional_design(setup: Setup | None = None, vertices=None, level_factor: float = 1.5,
                        max_eval: int = 3000, progress=None, observer: str = "kalman",
                        disturbance_std: float = 0.05, lqr_weights=None, certify_options=None,
                        *, models: DesignModels | None = None):
    """The conventional baseline ([43]): observer without attack states, delays ignored.

    Synthesis on the delay-free 12-state plant, no cancellation (K1 = 0), the LQR gain of
    ``lqr_weights`` (default :data:`~qsec.design.weights.TRACKING_WEIGHTS`), and an observer
    gain from

    * ``observer='kalman'`` (default): the steady-state Kalman gain with process std
      ``disturbance_std`` on v (the stand-in conventional observer); or
    * ``observer='hinf'``: the H-infinity filter of the centre model with w = [v, n, f_a, f_s]
      at ``level_factor`` times its optimum (its gains diverge on the nonlinear plant after the
      15 N thrust attack).

    Certified for the loop *with* delays against w = [v, n, f_a, f_s, r] (against delta_a,
    delta_s no finite bound exists for this loop) by
    :func:`~qsec.design.certificate.certify_design` with ``certify_options`` (default
    ``target_factor`` :data:`~qsec.design.weights.CONVENTIONAL_TARGET_FACTOR`); ``models``
    default built here, once.

    Returns
    -------
    DesignResult or DesignFailure
    """
    t0 = time.perf_counter()
    setup = paper_setup() if setup is None else setup
    if observer not in ("kalman", "hinf"):
        raise ValueError(f"observer: must be 'kalman' or 'hinf', got {observer!r}")
    models = design_models(setup) if models is None else models.check_setup(setup)
    if observer == "kalman":
        _progress(progress, "synthesis: Kalman observer (conventional, no attack states, no "
                            "delays)")
        state_w, input_w = tracking_weights(lqr_weights)
        base = standin.standin_conventional_design(setup, state_weights=state_w,
                                                   input_weights=input_w,
                                                   disturbance_std=disturbance_std,
                                                   models=models)
        K, L = base.K2[0].copy(), base.L[0].copy()
        syn = {"observer": "kalman", "disturbance_std": disturbance_std, "delays_in_design": False}
        label = ("conventional baseline after [43] (ours): Kalman observer without attack states, "
                 "LQR tracking, no cancellation, designed without delays")
    else:
        _progress(progress, "synthesis: H-infinity filter (conventional, no attack states, no "
                            "delays)")
        obs = observer_gain(setup, False, level_factor, 0.0, models=models)
        K = tracking_gain(setup, 1.0, models=models)
        if obs["L"] is None:
            return DesignFailure(name="conventional_hinf", stage="synthesis",
                                 reason="filter infeasible", report={"observer": _jsonable(obs)})
        L = obs["L"]
        syn = {"observer": "hinf", "rho_filter_opt": obs["rho_opt"],
               "rho_filter_design": obs["rho_design"], "level_factor": level_factor,
               "delays_in_design": False}
        label = ("conventional baseline after [43] (ours): H-infinity filter without attack "
                 "states, LQR tracking, no cancellation, designed without delays")
    opts = {"target_factor": CONVENTIONAL_TARGET_FACTOR, **(certify_options or {})}
    gains = _assemble(setup, False, K, L, "tmp", "tmp")
    cert = certify_design(setup, gains, vertices=vertices, max_eval=max_eval, progress=progress,
                          models=models, **opts)
    info = {"synthesis": syn,
            "certified_signals": "w = [v, n, f_a, f_s, r] (attacks as disturbances); z = "
                                 "[Q1^1/2 (X - Xhat), Q2^1/2 (X - X_r)]; mean-square, with delays"}
    name = "conventional" if observer == "kalman" else "conventional_hinf"
    return _judged(setup, name, label, gains, info, cert, t0, "common-P certificate")
