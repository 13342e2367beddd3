"""Bernoulli delay channels of eqs. (4)-(5) with bounded random delays (Assumption 1).

Downlink (controller to ZOH), eq. (5):  U_p(k) = (1 - delta(k)) U(k) + delta(k) U(k - tau_1(k)).
Uplink (sensor to observer), eq. (4):   Y_p(k) = (1 - beta(k)) Y(k) + beta(k) Y(k - tau_2(k)).
delta, beta are Bernoulli with means delta-bar, beta-bar; tau in [d_m, d_M] samples, uniform.
Signals before k = 0 are zero (Assumption 2).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from qsec.ts.lifted import bernoulli_delay_modes

__all__ = ["ChannelRealization", "draw_channel", "apply_channel", "delay_modes"]


@dataclass(frozen=True)
class ChannelRealization:
    """One channel's draws: ``delayed`` (bool) and ``delay`` (samples), shape (..., steps)."""

    delayed: np.ndarray
    delay: np.ndarray

    def effective_delay(self) -> np.ndarray:
        """Delay actually applied at each step: ``delay`` where delayed, else 0."""
        return np.where(self.delayed, self.delay, 0)


def draw_channel(rng: np.random.Generator, probability: float, bounds: tuple,
                 shape) -> ChannelRealization:
    """Draw a Bernoulli delay channel: occurrences with P = probability, delays uniform in bounds.

    Parameters
    ----------
    rng : numpy.random.Generator
    probability : float
        delta-bar or beta-bar of eqs. (4)-(5).
    bounds : (int, int)
        (d_m, d_M) in samples (Assumption 1).
    shape : int or tuple

    Returns
    -------
    ChannelRealization
    """
    if not isinstance(rng, np.random.Generator):
        raise ValueError("rng: must be a numpy.random.Generator (seeded)")
    delayed = rng.random(shape) < probability
    delay = rng.integers(bounds[0], bounds[1] + 1, size=shape, dtype=np.int64)
    return ChannelRealization(delayed=delayed, delay=delay)


def apply_channel(signal, channel: ChannelRealization) -> np.ndarray:
    """Received sequence of eqs. (4)/(5) for a whole open-loop signal, zero before k = 0.

    Parameters
    ----------
    signal : array_like, shape (steps, n)
    channel : ChannelRealization with arrays of shape (steps,)

    Returns
    -------
    ndarray, shape (steps, n)

    Examples
    --------
    >>> ch = ChannelRealization(np.array([False, True, True]), np.array([0, 2, 2]))
    >>> apply_channel(np.array([[1.0], [2.0], [3.0]]), ch).ravel().tolist()   # k=1 reaches k=-1
    [1.0, 0.0, 1.0]
    """
    signal = np.asarray(signal, dtype=float)
    k = np.arange(signal.shape[0])
    src = k - channel.effective_delay()
    return np.where((src >= 0)[:, None], signal[np.clip(src, 0, None)], 0.0)


def delay_modes(setup):
    """The i.i.d. delay modes theta = (tau_1, tau_2) of eqs. (4)-(5) and their probabilities.

    Parameters
    ----------
    setup : Setup

    Returns
    -------
    list of (tau_1, tau_2, probability)
        Probabilities sum to 1; modes of probability 0 are dropped. Each link's law is
        :func:`qsec.ts.lifted.bernoulli_delay_modes`.
    """
    net = setup.network
    d1 = bernoulli_delay_modes(net.downlink_delay_probability, *net.downlink_delay_bounds)
    d2 = bernoulli_delay_modes(net.uplink_delay_probability, *net.uplink_delay_bounds)
    return [(t1, t2, q1 * q2) for t1, q1 in d1 for t2, q2 in d2]
