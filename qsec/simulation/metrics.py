"""MISE and MITSE of Section V (discrete ISE / ITSE, sums over samples as printed).

    MISE(T)  = sum_{k=0}^{T/h} e(kh)^T e(kh)
    MITSE(T) = sum_{k=0}^{T/h} kh e(kh)^T e(kh)

with e = X - X_r (tracking, 'T'), X - X-hat (state estimation, 'O', the 12 plant
states) and F_att - F-hat_att (attack estimation, 'a', F_att = [F_a; F_s]).
The functions return the running sums (a curve over k), as Figs. 11-13 plot them.
"""

from __future__ import annotations

import numpy as np

__all__ = ["squared_error", "mise", "mitse", "mise_mitse"]


def squared_error(error) -> np.ndarray:
    """e(kh)^T e(kh) over the last axis."""
    e = np.asarray(error, dtype=float)
    return np.einsum("...i,...i->...", e, e)


def mise(squared, axis: int = -1) -> np.ndarray:
    """Running MISE: cumulative sum of e^T e over samples (along ``axis``).

    Examples
    --------
    >>> mise(np.array([1.0, 2.0, 3.0])).tolist()
    [1.0, 3.0, 6.0]
    """
    return np.cumsum(np.asarray(squared, dtype=float), axis=axis)


def mitse(squared, h: float, axis: int = -1) -> np.ndarray:
    """Running MITSE: cumulative sum of k h e^T e over samples (along ``axis``).

    Examples
    --------
    >>> mitse(np.array([1.0, 2.0, 3.0]), 0.5).tolist()
    [0.0, 1.0, 4.0]
    """
    sq = np.moveaxis(np.asarray(squared, dtype=float), axis, -1)
    t = np.arange(sq.shape[-1]) * h
    return np.moveaxis(np.cumsum(sq * t, axis=-1), -1, axis)


def mise_mitse(error, h: float):
    """(MISE, MITSE) running curves of an error sequence of shape (..., steps, n)."""
    sq = squared_error(error)
    return mise(sq), mitse(sq, h)
