"""Simulations of the lifted loop and of the delayed, attacked loop it lifts, from zero.

:func:`simulate_lifted` runs xi(k+1) = A_theta xi + B_theta w + W xi dW, z = C_z xi of
:mod:`qsec.certify.lifted`; :func:`simulate_direct` runs the same linear loop in the original
coordinates (plant (6) linearized at one rule, controller (34), delayed down- and uplink
(5), (4), observer (32), reference model (13)). Fed the same disturbance, delays and
multiplicative noise they give the same z: the check that the lifting is right.
"""

from __future__ import annotations

import numpy as np

from qsec.certify.lifted import LiftedLoop, _weights
from qsec.gains import ObserverBasedDesign
from qsec.model.augmented import AugmentedModels
from qsec.model.params import Setup
from qsec.model.quadrotor import sensor_attack_matrix

__all__ = ["simulate_lifted", "simulate_direct"]


def simulate_lifted(loop: LiftedLoop, vertex: int, w, modes, dW):
    """Simulate the lifted loop from xi(0) = 0: returns z (steps, nz) and xi (steps+1, N)."""
    steps = w.shape[0]
    xi = np.zeros((steps + 1, loop.n_states))
    for k in range(steps):
        t = modes[k]
        xi[k + 1] = loop.A[vertex, t] @ xi[k] + loop.B[vertex, t] @ w[k] + loop.W @ xi[k] * dW[k]
    return xi @ loop.Cz.T, xi


def simulate_direct(setup: Setup, design: ObserverBasedDesign, models: AugmentedModels, rule: int,
                    w, taus, dW, observer_rule: int | None = None):
    """Direct linear simulation of the delayed, attacked loop in the original coordinates.

    X-bar(k+1) = A-bar X-bar + B-bar u_p + G-bar v-bar + E-bar X-bar dW (conventional:
    x(k+1) = A x + B (u_p + f_a) + h v, y = C x + n + D f_s), u = K-bar X-hat - K2 X_r,
    u_p = u(k - tau_1), y_p = y(k - tau_2), observer (32), reference model (13), from zero.

    Parameters
    ----------
    w : ndarray (steps, 35)
        Disturbance in the loop's input order.
    taus : ndarray (steps, 2) of int
        (tau_1, tau_2) per step.
    dW : ndarray (steps,)
    observer_rule : int, optional
        The observer's model rule (default ``rule``: plant and observer on the same model).

    Returns
    -------
    z : ndarray (steps + 1, nz)
    """
    Kbar, K2, L = design.K_total[0], design.K2[0], design.L[0]
    A, B, C, G, E = models.A[rule], models.B[rule], models.C[rule], models.G, models.E
    orule = rule if observer_rule is None else int(observer_rule)
    Ao, Bo = models.A[orule], models.B[orule]
    Ar = np.array(setup.reference.reference_model_matrix)
    sec = design.attack_states
    nb = models.n_states
    q1, q2 = _weights(setup, nb)
    steps = w.shape[0]
    Dm = sensor_attack_matrix(setup.attacks)
    X = np.zeros(nb if sec else 12)
    Xh = np.zeros(nb)
    xr = np.zeros(12)
    hist_u, hist_y, zs = [], [], []
    for k in range(steps):
        wk = w[k]
        v, n, fa_or_da, fs_or_ds, r = wk[:12], wk[12:18], wk[18:22], wk[22:23], wk[23:]
        e = X - Xh if sec else X[:12] - Xh
        zs.append(np.concatenate([np.sqrt(q1) * e, np.sqrt(q2) * (X[:12] - xr)]))
        u = Kbar @ Xh - K2[:, :12] @ xr
        hist_u.append(u)
        t1, t2 = taus[k]
        up = hist_u[k - t1] if k - t1 >= 0 else np.zeros(4)
        y = C @ X + n if sec else C @ X + n + Dm @ fs_or_ds
        hist_y.append(y)
        yp = hist_y[k - t2] if k - t2 >= 0 else np.zeros(6)
        if sec:
            vbar = np.concatenate([v, n, fa_or_da, fs_or_ds])
            Xn = A @ X + B @ up + G @ vbar + (E @ X) * dW[k]
        else:
            Xn = A @ X + B @ (up + fa_or_da) + setup.h * v + (E @ X) * dW[k]
        Xhn = Ao @ Xh + Bo @ u + L @ (yp - C @ Xh)
        xr = Ar @ xr + (np.eye(12) - Ar) @ r
        X, Xh = Xn, Xhn
    e = X - Xh if sec else X[:12] - Xh
    zs.append(np.concatenate([np.sqrt(q1) * e, np.sqrt(q2) * (X[:12] - xr)]))
    return np.array(zs)
