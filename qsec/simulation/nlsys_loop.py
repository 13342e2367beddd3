"""The same closed loop as :mod:`qsec.simulate`, written as a python-control ``nlsys``.

The reference the batched engine is tested against: one run, plain per-rule sums as printed
in (32) and (34), shift registers for the channel histories (4)-(5), the plain Euler-Maruyama
step and ``input_output_response``; slow by design, fed the engine's realization.

State:  [X (12), X-hat (n), X_r (12), U(k-1..k-d1M) (4 d1M), Y(k-1..k-d2M) (6 d2M)].
Input:  [n (6), dW (1), f_a (4), f_s (1), v (12), r (12), delta, tau_1, beta, tau_2] (40).
Output: [state, U(k) (4), U_p(k) (4), Y_p(k) (6)].
"""

from __future__ import annotations

import control
import numpy as np

from qsec.model import attacks as attack_signals
from qsec.model import fuzzy
from qsec.model import quadrotor
from qsec.model.augmented import augmented_models
from qsec.gains import ObserverBasedDesign
from qsec.model.params import Setup
from qsec.simulation.realization import Realization, initial_states, scenario_signals

__all__ = ["closed_loop_nlsys", "nlsys_inputs", "simulate_nlsys"]


def closed_loop_nlsys(setup: Setup, design: ObserverBasedDesign) -> control.NonlinearIOSystem:
    """Discrete-time ``control.nlsys`` (dt = h) of the networked observer-based loop.

    Parameters
    ----------
    setup : Setup
    design : ObserverBasedDesign

    Returns
    -------
    control.NonlinearIOSystem
    """
    models = augmented_models(setup, attack_states=design.attack_states)
    n = models.n_states
    quad, h = setup.quadrotor, setup.h
    d1 = setup.network.downlink_delay_bounds[1]
    d2 = setup.network.uplink_delay_bounds[1]
    Ar = np.array(setup.reference.reference_model_matrix)
    u0 = quadrotor.hover_input(quad)
    M = models.n_rules
    edges = np.cumsum([12, n, 12, 4 * d1])      # of X, X-hat, X_r, U history, Y history

    def gain(stack, j):
        return stack[j] if stack.shape[0] > 1 else stack[0]

    def signals(x, u):
        X, Xh, Xr, Uh, Yh = np.split(x, edges)
        noise, dw, fa, fs = u[0:6], u[6], u[7:11], u[11:12]
        delta, tau1, beta, tau2 = u[36], int(round(u[37])), u[38], int(round(u[39]))
        w = fuzzy.memberships(fuzzy.premise_variables(Xh), setup)
        xbar_r = np.zeros(n)
        xbar_r[:12] = Xr
        U = u0.copy()
        for j in range(M):
            U = U + w[j] * (gain(design.K1, j) @ Xh + gain(design.K2, j) @ (Xh - xbar_r))
        # history registers hold U(k-1), ..., U(k-d1); zero before k = 0
        past_U = [U] + [Uh[4 * i:4 * (i + 1)] for i in range(d1)]
        Up = (1 - delta) * U + delta * past_U[tau1]
        Y = quadrotor.output(X, noise, fs, setup.attacks)
        past_Y = [Y] + [Yh[6 * i:6 * (i + 1)] for i in range(d2)]
        Yp = (1 - beta) * Y + beta * past_Y[tau2]
        return X, Xh, Xr, Uh, Yh, w, U, Up, Y, Yp, dw, fa

    def update(t, x, u, params):
        X, Xh, Xr, Uh, Yh, w, U, Up, Y, Yp, dw, fa = signals(x, u)
        v, r = u[12:24], u[24:36]
        X_next = quadrotor.euler_maruyama_step(X, Up + fa, v, dw, quad, h)
        Yhat = sum(w[i] * models.C[i] @ Xh for i in range(M))
        Xh_next = np.zeros(n)
        for i in range(M):
            Xh_next += w[i] * (models.A[i] @ Xh + models.B[i] @ (U - u0)
                               + gain(design.L, i) @ (Yp - Yhat))
        Xr_next = Ar @ Xr + (np.eye(12) - Ar) @ r
        Uh_next = np.concatenate([U, Uh[:-4]]) if d1 else Uh
        Yh_next = np.concatenate([Y, Yh[:-6]]) if d2 else Yh
        return np.concatenate([X_next, Xh_next, Xr_next, Uh_next, Yh_next])

    def output(t, x, u, params):
        _, _, _, _, _, _, U, Up, _, Yp, _, _ = signals(x, u)
        return np.concatenate([x, U, Up, Yp])

    nstates = 12 + n + 12 + 4 * d1 + 6 * d2
    return control.nlsys(update, output, inputs=40, outputs=nstates + 14, states=nstates,
                         dt=h, name="qsec_closed_loop")


def nlsys_inputs(setup: Setup, realization: Realization, run: int = 0, steps: int | None = None):
    """The (40, steps) input array of :func:`closed_loop_nlsys` for one run of a realization."""
    steps = realization.steps if steps is None else steps
    sig = scenario_signals(setup, realization.steps)
    fa = attack_signals.actuator_attack(realization.steps, setup.h, setup.attacks,
                                        realization.torque_attack_noise[run])
    u = np.zeros((40, steps))
    u[0:6] = realization.measurement_noise[run, :steps].T
    u[6] = realization.wiener[run, :steps]
    u[7:11] = fa[:steps].T
    u[11] = sig["fs"][:steps, 0]
    u[12:24] = sig["v"][:steps].T
    u[24:36] = sig["r"][:steps].T
    u[36] = realization.downlink.delayed[run, :steps]
    u[37] = realization.downlink.effective_delay()[run, :steps]
    u[38] = realization.uplink.delayed[run, :steps]
    u[39] = realization.uplink.effective_delay()[run, :steps]
    return u


def simulate_nlsys(setup: Setup, design: ObserverBasedDesign, realization: Realization,
                   run: int = 0, steps: int | None = None) -> dict:
    """Simulate one run with ``control.input_output_response``.

    Returns
    -------
    dict with 'x' (steps, 12), 'xhat' (steps, n), 'xr' (steps, 12), 'u', 'up' (steps, 4),
    'yp' (steps, 6): samples k = 0..steps-1.
    """
    steps = realization.steps if steps is None else steps
    sys = closed_loop_nlsys(setup, design)
    n = design.n_states
    x0, xh0 = initial_states(setup, n)
    sig = scenario_signals(setup, 1)
    extra = sys.nstates - (12 + n + 12)
    X0 = np.concatenate([x0, xh0, sig["xr"][0], np.zeros(extra)])
    T = np.arange(steps) * setup.h
    resp = control.input_output_response(sys, T, nlsys_inputs(setup, realization, run, steps), X0)
    y = resp.outputs
    ns = sys.nstates
    return {"x": y[:12].T, "xhat": y[12:12 + n].T, "xr": y[12 + n:24 + n].T,
            "u": y[ns:ns + 4].T, "up": y[ns + 4:ns + 8].T, "yp": y[ns + 8:ns + 14].T}
