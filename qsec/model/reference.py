"""The spiral reference (40), the attitude references of Section V, the 12-entry reference
input r(kh) and the reference model (13)."""

from __future__ import annotations

import control
import numpy as np

from qsec.model.params import QuadrotorParams, ReferenceParams, Setup

__all__ = ["spiral", "attitude_reference", "reference_input", "reference_model",
           "reference_trajectory", "initial_reference_state"]


def spiral(t, ref: ReferenceParams):
    """Spiral position (40) and its first three derivatives, analytically.

    Parameters
    ----------
    t : array_like
        Time in seconds.
    ref : ReferenceParams

    Returns
    -------
    pos, vel, acc, jerk : ndarray, each shape t.shape + (3,)
    """
    t = np.asarray(t, dtype=float)
    R, w, vz = ref.radius, ref.angular_rate, ref.climb_rate
    s, c = np.sin(w * t), np.cos(w * t)
    zero = np.zeros_like(t)
    pos = np.stack([R * s, R * c, vz * t + ref.initial_altitude], axis=-1)
    vel = np.stack([R * w * c, -R * w * s, zero + vz], axis=-1)
    acc = np.stack([-R * w**2 * s, -R * w**2 * c, zero], axis=-1)
    jerk = np.stack([-R * w**3 * c, R * w**3 * s, zero], axis=-1)
    return pos, vel, acc, jerk


def attitude_reference(t, ref: ReferenceParams, quad: QuadrotorParams):
    """phi_d, theta_d of Section V and their analytic time derivatives.

    phi_d = asin(m / F_d (xdd sin psi_d - ydd cos psi_d)),
    theta_d = atan((xdd cos psi_d + ydd sin psi_d) / (zdd + g)), psi_d constant.

    Returns
    -------
    phi, phi_dot, theta, theta_dot : ndarray, each shape t.shape
    """
    _, _, acc, jerk = spiral(t, ref)
    g = quad.gravity
    sp, cp = np.sin(ref.yaw), np.cos(ref.yaw)
    a = acc[..., 0] * sp - acc[..., 1] * cp
    a_dot = jerk[..., 0] * sp - jerk[..., 1] * cp
    c = acc[..., 2] + g
    c_dot = jerk[..., 2]
    norm = np.sqrt(acc[..., 0]**2 + acc[..., 1]**2 + c**2)        # F_d / m
    norm_dot = (acc[..., 0] * jerk[..., 0] + acc[..., 1] * jerk[..., 1] + c * c_dot) / norm
    s = a / norm
    s_dot = a_dot / norm - a * norm_dot / norm**2
    phi = np.arcsin(s)
    phi_dot = s_dot / np.sqrt(1.0 - s**2)
    b = acc[..., 0] * cp + acc[..., 1] * sp
    b_dot = jerk[..., 0] * cp + jerk[..., 1] * sp
    theta = np.arctan2(b, c)
    theta_dot = (b_dot * c - b * c_dot) / (b**2 + c**2)
    return phi, phi_dot, theta, theta_dot


def reference_input(steps: int, setup: Setup) -> np.ndarray:
    """The 12-entry reference input r(kh) of (13) for k = 0..steps-1.

    r = [x_d, x_d', y_d, y_d', z_d, z_d', phi_d, phi_d', theta_d, theta_d', psi_d, 0].

    Returns
    -------
    ndarray, shape (steps, 12)
    """
    t = np.arange(steps) * setup.h
    ref, quad = setup.reference, setup.quadrotor
    pos, vel, _, _ = spiral(t, ref)
    phi, phi_dot, theta, theta_dot = attitude_reference(t, ref, quad)
    r = np.zeros((steps, 12))
    r[:, 0:6:2], r[:, 1:6:2] = pos, vel
    r[:, 6:10] = np.stack([phi, phi_dot, theta, theta_dot], axis=1)
    r[:, 10] = ref.yaw
    return r


def reference_model(setup: Setup) -> control.StateSpace:
    """Reference model (13): X_r(k+1) = A_r X_r(k) + (I - A_r) r(k), output X_r, dt = h."""
    Ar = np.array(setup.reference.reference_model_matrix)
    return control.ss(Ar, np.eye(12) - Ar, np.eye(12), np.zeros((12, 12)), dt=setup.h)


def initial_reference_state(setup: Setup) -> np.ndarray:
    """X_r(0): r(0) or zero, by ``setup.initial.reference_state`` (not printed in the paper)."""
    if setup.initial.reference_state == "zero":
        return np.zeros(12)
    return reference_input(1, setup)[0]


def reference_trajectory(r, setup: Setup, xr0=None) -> np.ndarray:
    """X_r(k), k = 0..steps, from the reference model (13) driven by r.

    Parameters
    ----------
    r : array_like, shape (steps, 12)
    setup : Setup
    xr0 : array_like, optional
        X_r(0); default :func:`initial_reference_state`.

    Returns
    -------
    ndarray, shape (steps + 1, 12)
    """
    r = np.asarray(r, dtype=float)
    Ar = np.array(setup.reference.reference_model_matrix)
    Br = np.eye(12) - Ar
    out = np.empty((r.shape[0] + 1, 12))
    out[0] = initial_reference_state(setup) if xr0 is None else xr0
    for k in range(r.shape[0]):
        out[k + 1] = Ar @ out[k] + Br @ r[k]
    return out
