"""Argument checks of the parameter classes (:mod:`qsec.model.params`): one ValueError naming
the class, the field and the rule."""

from __future__ import annotations

import math

import numpy as np


def _fail(owner: str, name: str, rule: str) -> None:
    raise ValueError(f"{owner}.{name}: {rule}")


def _as_tuple(value, owner: str, name: str, length: int | None = None) -> tuple:
    try:
        out = tuple(float(v) for v in np.asarray(value, dtype=float).ravel())
    except (TypeError, ValueError):
        _fail(owner, name, "must be a sequence of real numbers")
    if length is not None and len(out) != length:
        _fail(owner, name, f"must have {length} entries, got {len(out)}")
    if not all(math.isfinite(v) for v in out):
        _fail(owner, name, "entries must be finite")
    return out


def _rows(value, owner: str, name: str) -> tuple:
    """``value`` as a tuple of rows (pulses, segments); a scalar is refused by name."""
    if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
        _fail(owner, name, f"must be a sequence of rows, got {value!r}")
    return tuple(value)


def _check_finite(owner, name, value):
    # a bool is an int to Python, never a parameter value (mass=True would fly 1 kg)
    if (isinstance(value, (bool, np.bool_))
            or not isinstance(value, (int, float, np.floating, np.integer))
            or not math.isfinite(value)):
        _fail(owner, name, f"must be a finite real number, got {value!r}")


def _check_sign(owner, name, value, strict: bool = False, rule: str | None = None):
    """A finite real number > 0 (``strict``) or >= 0, else ValueError ``<rule>, got <value>``."""
    _check_finite(owner, name, value)
    if value <= 0 if strict else value < 0:
        _fail(owner, name, f"{rule or ('must be > 0' if strict else 'must be >= 0')}, got {value}")
