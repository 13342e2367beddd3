"""Our certified security design (not the paper's): synthesis, analysis, re-check.

The paper's architecture (observer (32) on the augmented model (25) with the smoothed attack
states, controller (33)-(34) cancelling the estimated actuator attack, common gains M = 1)
with our gains, certified by :func:`qsec.design.certificate.certify_design`:

* ``observer='kalman'`` (default, stored as ``ours_security``): the steady-state Kalman gain
  of the hover augmented model with :data:`~qsec.design.weights.SECURITY_OBSERVER_WEIGHTS`
  (:func:`~qsec.design.synthesis.kalman_security_gains`) x the LQR gain of
  :data:`~qsec.design.weights.TRACKING_WEIGHTS`, weights chosen by a screen on the *nonlinear*
  plant (``benchmarks/design_screen.py``): the gains must fly the paper's scenario.
* ``observer='hinf'`` (stored as ``ours_security_hinf``): the central H-infinity filter of the
  centre model for sum |Q1^{1/2} e|^2 <= rho_o sum |v-bar|^2, v-bar = [v, n, delta_a, delta_s],
  at rho_d = factor * rho_o*, regularized along the model spread (kappa), with theta = (kappa,
  factor, input_scale) minimizing the lifted delay-mean bound at the corners
  (:func:`~qsec.design.synthesis.synthesize`). Its level is far lower, but its gains diverge on
  the nonlinear plant: at the thrust-attack step its sensor-attack state absorbs the z
  innovation (REPRODUCTION.md, 'Design').

A failed step gives a :class:`~qsec.design.results.DesignFailure` (gains kept as 'uncertified'
for diagnosis), never a design marked certified.
"""

from __future__ import annotations

import time

import numpy as np

from qsec.design.certificate import certify_design
from qsec.design.results import DesignFailure, _assemble, _judged, _progress
from qsec.design.synthesis import (design_vertices, kalman_security_gains, model_spread,
                                   synthesis_objective, synthesize)
from qsec.design.weights import CHECKED_GRADE_MISMATCH, SECURITY_TARGET_FACTOR, TRACKING_WEIGHTS
from qsec.model.models import DesignModels, design_models
from qsec.model.params import Setup, _jsonable, paper_setup

__all__ = ["security_design"]


def security_design(setup: Setup | None = None, vertices=None, grid=None, max_eval: int = 3000,
                    progress=None, observer: str = "kalman", kalman_weights=None,
                    lqr_weights=None, name: str | None = None, certify_options=None, *,
                    models: DesignModels | None = None):
    """Our certified security design (module docstring): synthesis, analysis, re-check.

    Parameters
    ----------
    setup : Setup, optional
        Default :func:`qsec.model.params.paper_setup`.
    vertices : sequence of int, optional
        Rules to certify (default all 32); the synthesis uses
        :func:`~qsec.design.synthesis.design_vertices` restricted to them.
    grid : dict, optional
        Synthesis grid of the 'hinf' observer (default
        :data:`~qsec.design.synthesis.DEFAULT_GRID`).
    max_eval : int
        Evaluation budget of each first-order common-P search.
    progress : callable(str), optional
    observer : {'kalman', 'hinf'}
        The observer synthesis (module docstring).
    kalman_weights : dict, optional
        Overrides of :data:`SECURITY_OBSERVER_WEIGHTS` (e.g. :data:`PREVIOUS_OBSERVER_WEIGHTS`).
    lqr_weights : dict or 'standin', optional
        Overrides of :data:`TRACKING_WEIGHTS`, or 'standin' for the stand-in's LQR weights.
    name : str, optional
        Stored name (default 'ours_security' / 'ours_security_hinf').
    certify_options : dict, optional
        Keyword arguments of :func:`~qsec.design.certificate.certify_design` (e.g.
        ``target_factor``, ``vertex_bisection``).
    models : DesignModels, optional
        The models of ``setup`` (default built here, once).

    Returns
    -------
    DesignResult or DesignFailure
    """
    t0 = time.perf_counter()
    setup = paper_setup() if setup is None else setup
    dv = design_vertices(setup)
    if vertices is not None:
        dv = [v for v in dv if v in set(int(x) for x in vertices)] or [int(vertices[0])]
    if observer not in ("kalman", "hinf"):
        raise ValueError(f"observer: must be 'kalman' or 'hinf', got {observer!r}")
    models = design_models(setup) if models is None else models.check_setup(setup)
    if observer == "kalman":
        K, L, syn, label = _kalman_synthesis(setup, dv, kalman_weights, lqr_weights, progress,
                                             models)
    else:
        syn = _hinf_synthesis(setup, dv, grid, progress, models)
        if isinstance(syn, DesignFailure):
            return syn
        K, L, syn, label = syn
    name = name or ("ours_security" if observer == "kalman" else "ours_security_hinf")
    opts = {"target_factor": SECURITY_TARGET_FACTOR, "mismatch": CHECKED_GRADE_MISMATCH,
            **(certify_options or {})}
    gains = _assemble(setup, True, K, L, "tmp", "tmp")
    cert = certify_design(setup, gains, vertices=vertices, max_eval=max_eval, progress=progress,
                          models=models, **opts)
    info = {"synthesis": {"theta": _jsonable(syn["theta"]), "objective": syn["objective"],
                          "table": _jsonable(syn["table"]), "design_vertices": dv,
                          "seconds": syn["seconds"]},
            "model_spread": model_spread(setup, models=models),
            "certified_signals": "w = [v, n, delta_a, delta_s, r]; z = [Q1^1/2 (Xbar - Xhat), "
                                 "Q2^1/2 (X - X_r)]; mean-square, zero initial state, Bernoulli "
                                 "delays on both channels, Wiener term, every listed rule"}
    return _judged(setup, name, label, gains, info, cert, t0, "common-P certificate")


def _kalman_synthesis(setup, dv, kalman_weights, lqr_weights, progress, models):
    """Synthesis of ``observer='kalman'``: (K, L, synthesis record, label)."""
    ts = time.perf_counter()
    base, weights = kalman_security_gains(setup, kalman_weights, lqr_weights, models=models)
    _progress(progress, f"synthesis: Kalman observer (dlqe, hover augmented model) {weights}"
                        " x LQR (dlqr)")
    K, L = base.K2[0][:, :12].copy(), base.L[0].copy()
    syn = {"theta": {"observer": "kalman", **weights,
                     "lqr": lqr_weights if lqr_weights == "standin" else
                     dict(TRACKING_WEIGHTS, **(lqr_weights or {}))},
           "seconds": time.perf_counter() - ts,
           "objective": synthesis_objective(setup, base, dv, models=models), "table": []}
    label = ("ours (not the paper's): Kalman observer on the augmented model (d attack lags),"
             " LQR tracking, estimated actuator attack cancelled; common gains certified by"
             " one common P over all rules and delay modes (plant and observer on the same"
             " rule; membership mismatch checked, see the certificate report)")
    return K, L, syn, label


def _hinf_synthesis(setup, dv, grid, progress, models):
    """Synthesis of ``observer='hinf'``: (K, L, synthesis record, label), or a failure."""
    _progress(progress, "synthesis: H-infinity filter x LQR grid (security, attack states)")
    syn = synthesize(setup, True, grid=grid, vertices=dv, progress=progress, models=models)
    if syn["L"] is None or not np.isfinite(syn["objective"]):
        return DesignFailure(name="ours_security_hinf", stage="synthesis",
                             reason="no grid point gave a mean-square stable loop",
                             report={"synthesis": _jsonable(syn["table"])})
    label = ("ours (not the paper's): robust H-infinity filter on the augmented model "
             "(d attack lags), LQR tracking, estimated actuator attack cancelled; "
             "common gains certified by one common P over all rules and delay modes")
    return syn["K"], syn["L"], syn, label
