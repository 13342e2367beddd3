"""Quadrotor plant: drift f(X), input matrix g(X), diffusion sigma(X), outputs C and D,
and the Euler-Maruyama step of eqs. (1)-(3) and (6).

State order (eq. (1)): X = [x, x', y, y', z, z', phi, phi', theta, theta', psi, psi'].
Input order: U = [F, tau_phi, tau_theta, tau_psi]. Every function accepts a batch:
leading axes of ``x`` are kept.
"""

from __future__ import annotations

import numpy as np

from qsec.model.params import AttackParams, QuadrotorParams

__all__ = [
    "STATE_NAMES", "INPUT_NAMES", "OUTPUT_NAMES", "OUTPUT_INDICES", "N_STATES", "N_INPUTS",
    "N_OUTPUTS", "drift", "input_matrix", "input_effect", "diffusion", "diffusion_matrix",
    "output_matrix", "output", "sensor_attack_matrix", "hover_input", "euler_maruyama_step",
]

STATE_NAMES = ("x", "x_dot", "y", "y_dot", "z", "z_dot",
               "phi", "phi_dot", "theta", "theta_dot", "psi", "psi_dot")
INPUT_NAMES = ("F", "tau_phi", "tau_theta", "tau_psi")
OUTPUT_INDICES = (0, 2, 4, 6, 8, 10)
OUTPUT_NAMES = tuple(STATE_NAMES[i] for i in OUTPUT_INDICES)
N_STATES, N_INPUTS, N_OUTPUTS = 12, 4, 6


def drift(x, quad: QuadrotorParams) -> np.ndarray:
    """Drift f(X) of eq. (1), including gravity in the z'' row.

    Parameters
    ----------
    x : array_like, shape (..., 12)
    quad : QuadrotorParams

    Returns
    -------
    ndarray, shape (..., 12)
    """
    x = np.asarray(x, dtype=float)
    m, g = quad.mass, quad.gravity
    jp, jt, js = quad.inertia
    dx, dy, dz = quad.translational_damping
    dp, dt, ds = quad.rotational_damping
    out = np.empty_like(x)
    out[..., 0] = x[..., 1]
    out[..., 1] = -dx / m * x[..., 1]
    out[..., 2] = x[..., 3]
    out[..., 3] = -dy / m * x[..., 3]
    out[..., 4] = x[..., 5]
    out[..., 5] = -g - dz / m * x[..., 5]
    out[..., 6] = x[..., 7]
    out[..., 7] = (jt - js) / jp * x[..., 9] * x[..., 11] - dp / jp * x[..., 7]
    out[..., 8] = x[..., 9]
    out[..., 9] = (js - jp) / jt * x[..., 11] * x[..., 7] - dt / jt * x[..., 9]
    out[..., 10] = x[..., 11]
    out[..., 11] = (jp - jt) / js * x[..., 7] * x[..., 9] - ds / js * x[..., 11]
    return out


def _thrust_directions(x, quad):
    phi, theta, psi = x[..., 6], x[..., 8], x[..., 10]
    cphi, sphi = np.cos(phi), np.sin(phi)
    cth, sth = np.cos(theta), np.sin(theta)
    cpsi, spsi = np.cos(psi), np.sin(psi)
    m = quad.mass
    gx = (cphi * sth * cpsi + sphi * spsi) / m
    gy = (cphi * sth * spsi - sphi * cpsi) / m
    gz = cphi * cth / m
    return gx, gy, gz


def input_matrix(x, quad: QuadrotorParams) -> np.ndarray:
    """Input matrix g(X) of eq. (1): thrust direction over m, and 1/J on the torques.

    Parameters
    ----------
    x : array_like, shape (..., 12)
    quad : QuadrotorParams

    Returns
    -------
    ndarray, shape (..., 12, 4)
    """
    x = np.asarray(x, dtype=float)
    out = np.zeros(x.shape[:-1] + (12, 4))
    for i, g in zip((1, 3, 5), _thrust_directions(x, quad)):
        out[..., i, 0] = g
    for j in range(3):
        out[..., 7 + 2 * j, 1 + j] = 1.0 / quad.inertia[j]
    return out


def input_effect(x, u, quad: QuadrotorParams) -> np.ndarray:
    """g(X) U without forming g: shape (..., 12). Same numbers as ``input_matrix(x) @ u``."""
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    out = np.zeros(np.broadcast_shapes(x.shape, u.shape[:-1] + (12,)))
    for i, g in zip((1, 3, 5), _thrust_directions(x, quad)):
        out[..., i] = g * u[..., 0]
    for j in range(3):
        out[..., 7 + 2 * j] = u[..., 1 + j] / quad.inertia[j]
    return out


def diffusion_matrix(quad: QuadrotorParams) -> np.ndarray:
    """E with sigma(X) = E X: the three velocities times ``wiener_gain`` (Section V)."""
    E = np.zeros((12, 12))
    for i in (1, 3, 5):
        E[i, i] = quad.wiener_gain
    return E


def diffusion(x, quad: QuadrotorParams) -> np.ndarray:
    """sigma(X) = 0.05 [0, x2, 0, x4, 0, x6, 0, ..., 0]^T of Section V, shape (..., 12)."""
    x = np.asarray(x, dtype=float)
    out = np.zeros_like(x)
    out[..., 1:6:2] = quad.wiener_gain * x[..., 1:6:2]      # the velocities x2, y2, z2
    return out


def output_matrix() -> np.ndarray:
    """C: picks x, y, z, phi, theta, psi (state indices 0, 2, 4, 6, 8, 10), Section V."""
    C = np.zeros((6, 12))
    C[np.arange(6), OUTPUT_INDICES] = 1.0
    return C


def sensor_attack_matrix(attacks: AttackParams) -> np.ndarray:
    """D = [5 5 5 0.5 0.5 0.5]^T of (6), Section V, shape (6, 1)."""
    return np.asarray(attacks.sensor_attack_gain, dtype=float).reshape(6, 1)


def output(x, noise, fs, attacks: AttackParams) -> np.ndarray:
    """Measured output Y = C(X) + n + D f_s of eq. (6), shape (..., 6)."""
    x = np.asarray(x, dtype=float)
    D = np.asarray(attacks.sensor_attack_gain)
    return x[..., OUTPUT_INDICES] + noise + D * np.asarray(fs)[..., :1]


def hover_input(quad: QuadrotorParams) -> np.ndarray:
    """Trim input U0 = [m g, 0, 0, 0] that cancels gravity at level attitude (f + g U0 = 0)."""
    return np.array([quad.mass * quad.gravity, 0.0, 0.0, 0.0])


def euler_maruyama_step(x, u, v, dw, quad: QuadrotorParams, h: float) -> np.ndarray:
    """One Euler-Maruyama step of eq. (6): X + h (f + g U + v) + sigma(X) dW.

    Parameters
    ----------
    x : array_like, shape (..., 12)
    u : array_like, shape (..., 4)
        Input reaching the actuator, U_p + f_a.
    v : array_like, shape (..., 12)
        External disturbance v(kh).
    dw : array_like, shape (...)
        Wiener increment W((k+1)h) - W(kh) ~ N(0, h).
    quad : QuadrotorParams
    h : float

    Returns
    -------
    ndarray, shape (..., 12)

    Examples
    --------
    >>> from qsec.model.params import QuadrotorParams
    >>> q = QuadrotorParams()
    >>> x = np.zeros(12)
    >>> bool(np.allclose(euler_maruyama_step(x, hover_input(q), 0, 0.0, q, 0.01), x))
    True
    """
    x = np.asarray(x, dtype=float)
    dw = np.asarray(dw, dtype=float)
    return (x + h * (drift(x, quad) + input_effect(x, u, quad) + v)
            + diffusion(x, quad) * dw[..., None])
