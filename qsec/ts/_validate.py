"""Argument checks of :mod:`qsec.ts` (numpy only, so that building a model never imports cvxpy)."""

from __future__ import annotations

import numpy as np

__all__ = ["as_matrix", "as_square_psd"]


def as_matrix(M, name: str, shape) -> np.ndarray:
    """``M`` as a finite float array of the given shape.

    Parameters
    ----------
    M : array_like
    name : str
        Argument name, for the error message.
    shape : tuple of int
        Required shape (``None`` entries: any size).

    Returns
    -------
    ndarray

    Raises
    ------
    ValueError
        Not numeric, wrong shape or not finite, naming ``name``.

    Examples
    --------
    >>> as_matrix([[1, 2]], 'B', (1, None)).shape
    (1, 2)
    """
    try:
        A = np.array(M, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: must be a numeric array") from None
    if A.ndim != len(shape) or any(s is not None and a != s for a, s in zip(A.shape, shape)):
        raise ValueError(f"{name}: must have shape {tuple(shape)}, got {A.shape}")
    if not np.all(np.isfinite(A)):
        raise ValueError(f"{name}: must be finite")
    return A


def as_square_psd(M, name: str, n: int, definite: bool = False) -> np.ndarray:
    """``M`` as a symmetric positive semidefinite (or definite) float (n, n) array.

    Parameters
    ----------
    M : array_like
    name : str
        Argument name, for the error message.
    n : int
    definite : bool
        Require positive definite.

    Returns
    -------
    ndarray

    Raises
    ------
    ValueError
        As :func:`as_matrix`, or not symmetric, PSD (PD), naming ``name``.

    Examples
    --------
    >>> as_square_psd([[2.0]], 'R', 1, definite=True)
    array([[2.]])
    >>> as_square_psd([[-1.0]], 'Q', 1)
    Traceback (most recent call last):
    ...
    ValueError: Q: must be positive semidefinite (smallest eigenvalue -1)
    """
    A = as_matrix(M, name, (n, n))
    scale = max(float(np.max(np.abs(A))), 1e-300)
    if np.max(np.abs(A - A.T)) > 1e-10 * scale:
        raise ValueError(f"{name}: must be symmetric")
    A = 0.5 * (A + A.T)
    lo = float(np.linalg.eigvalsh(A)[0]) if n else 1.0
    if definite and lo <= 1e-14 * scale:
        raise ValueError(f"{name}: must be positive definite (smallest eigenvalue {lo:.3g})")
    if lo < -1e-12 * scale:
        raise ValueError(f"{name}: must be positive semidefinite (smallest eigenvalue {lo:.3g})")
    return A


def _sqrtm_psd(M):
    """Symmetric square root of a PSD matrix (negative rounding eigenvalues clipped)."""
    ev, V = np.linalg.eigh(0.5 * (M + M.T))
    return (V * np.sqrt(np.clip(ev, 0.0, None))) @ V.T
