"""Attack signals of Section V and the smoothed attack models of eqs. (7)-(10).

The smoothed model stacks the current and d past values of an attack,
F(k) = [f(k); f(k-1); ...; f(k-d)], and propagates it as
F(k+1) = A_f F(k) + M_f delta(k), where delta(k) = f(k+1) - sum_i c_i f(k-i) is the
extrapolation error. f(k) = C_f F(k).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from qsec.model.params import AttackParams

__all__ = ["SmoothedAttackModel", "smoothed_attack_model", "actuator_attack_model",
           "sensor_attack_model", "thrust_attack", "sensor_attack", "actuator_attack",
           "extrapolation_error", "stack_lags", "N_ACTUATOR_ATTACKS", "N_SENSOR_ATTACKS"]

N_ACTUATOR_ATTACKS, N_SENSOR_ATTACKS = 4, 1


@dataclass(frozen=True)
class SmoothedAttackModel:
    """A_f, M_f, C_f of a smoothed attack model (eqs. (7)-(10))."""

    A: np.ndarray
    M: np.ndarray
    C: np.ndarray

    @property
    def n_states(self) -> int:
        return self.A.shape[0]


def smoothed_attack_model(coefficients, n: int) -> SmoothedAttackModel:
    """Smoothed attack model, eqs. (7)-(10): first block row [c_0 I, ..., c_d I] (D3: the printed
    (8) ends in 0), then the shift I below the diagonal.

    Parameters
    ----------
    coefficients : sequence of float, length d + 1
        Extrapolation coefficients (a_0..a_d) or (b_0..b_d).
    n : int
        Dimension of the attack signal (n_a = 4, n_s = 1).

    Returns
    -------
    SmoothedAttackModel
        A (n(d+1) x n(d+1)), M = [I; 0; ...] (n(d+1) x n), C = [I 0 ... 0] (n x n(d+1)).

    Examples
    --------
    >>> m = smoothed_attack_model([0.5, 0.5], 1)
    >>> m.A.tolist()
    [[0.5, 0.5], [1.0, 0.0]]
    """
    c = np.asarray(coefficients, dtype=float).ravel()
    if c.size < 1:
        raise ValueError("coefficients: need at least one extrapolation coefficient")
    if int(n) != n or n < 1:
        raise ValueError(f"n: attack dimension must be a positive integer, got {n}")
    d = c.size - 1
    A = np.kron(np.eye(d + 1, k=-1), np.eye(n))           # the shift below the diagonal
    A[:n] = np.kron(c, np.eye(n))
    M = np.zeros((n * (d + 1), n))
    M[:n] = np.eye(n)
    return SmoothedAttackModel(A=A, M=M, C=M.T.copy())


def actuator_attack_model(attacks: AttackParams) -> SmoothedAttackModel:
    """A_fa, M_fa, C_fa of eqs. (7)-(8) with n_a = 4."""
    return smoothed_attack_model(attacks.actuator_coefficients, N_ACTUATOR_ATTACKS)


def sensor_attack_model(attacks: AttackParams) -> SmoothedAttackModel:
    """A_fs, M_fs, C_fs of eqs. (9)-(10) with n_s = 1."""
    return smoothed_attack_model(attacks.sensor_coefficients, N_SENSOR_ATTACKS)


def _sample_index(t_edge: float, h: float) -> int:
    """The sample of time ``t_edge``: edges are compared on the integer grid, not on k h."""
    return int(round(t_edge / h))


def thrust_attack(steps: int, h: float, attacks: AttackParams) -> np.ndarray:
    """f_a,1(kh) of Section V: pulses of 15 N on (13, 18] s and 22.5 N on (30, 35] s.

    Returns
    -------
    ndarray, shape (steps,)
    """
    k = np.arange(steps)
    out = np.zeros(steps)
    if not attacks.actuator_attack_enabled:
        return out
    for t0, t1, value in attacks.thrust_attack_pulses:
        on = (k > _sample_index(t0, h)) & (k <= _sample_index(t1, h))
        out[on] = value
    return out


def actuator_attack(steps: int, h: float, attacks: AttackParams, torque_noise) -> np.ndarray:
    """f_a(kh) = [f_a,1, f_a,2, f_a,3, f_a,4] of Section V.

    Parameters
    ----------
    steps, h, attacks
    torque_noise : array_like, shape (..., steps, 3)
        Standard normal draws; scaled by ``attacks.torque_attack_std``.

    Returns
    -------
    ndarray, shape (..., steps, 4)
    """
    torque_noise = np.asarray(torque_noise, dtype=float)
    out = np.zeros(torque_noise.shape[:-1] + (4,))
    if not attacks.actuator_attack_enabled:
        return out
    out[..., 0] = thrust_attack(steps, h, attacks)
    out[..., 1:] = torque_noise * np.asarray(attacks.torque_attack_std)
    return out


def sensor_attack(steps: int, h: float, attacks: AttackParams) -> np.ndarray:
    """f_s(kh) of Section V: 0.1 sin(5t) with offsets +-0.07 and amplitude 0.2 after 30 s.

    Returns
    -------
    ndarray, shape (steps, 1)
    """
    k = np.arange(steps)
    out = np.zeros(steps)
    segs = attacks.sensor_attack_segments if attacks.sensor_attack_enabled else ()
    for n_seg, (t0, t1, amp, off) in enumerate(segs):
        on = (k >= _sample_index(t0, h)) & ((k < _sample_index(t1, h)) | (n_seg == len(segs) - 1))
        out[on] = amp * np.sin(attacks.sensor_attack_frequency * (k * h)[on]) + off
    return out[:, None]


def stack_lags(f, d: int) -> np.ndarray:
    """F(k) = [f(k); f(k-1); ...; f(k-d)] with zeros before k = 0 (Assumption 2).

    Parameters
    ----------
    f : array_like, shape (..., steps, n)
    d : int

    Returns
    -------
    ndarray, shape (..., steps, n (d + 1))
    """
    f = np.asarray(f, dtype=float)
    parts = [np.zeros_like(f) for _ in range(d + 1)]
    for i, shifted in enumerate(parts):
        shifted[..., i:, :] = f[..., :f.shape[-2] - i, :]
    return np.concatenate(parts, axis=-1)


def extrapolation_error(f, coefficients) -> np.ndarray:
    """delta(k) = f(k+1) - sum_i c_i f(k-i) of eqs. (7), (9), for k = 0..steps-2.

    Parameters
    ----------
    f : array_like, shape (steps, n)
    coefficients : sequence, length d + 1

    Returns
    -------
    ndarray, shape (steps - 1, n)
    """
    f = np.asarray(f, dtype=float)
    c = np.asarray(coefficients, dtype=float)
    F = stack_lags(f, c.size - 1)
    n = f.shape[-1]
    pred = sum(c[i] * F[..., :-1, i * n:(i + 1) * n] for i in range(c.size))
    return f[..., 1:, :] - pred
