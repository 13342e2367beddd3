"""Unit roundoffs and gamma_k: now :mod:`qsec.ts._rounding` (generic), re-exported."""

from qsec.ts._rounding import _LD, _gamma, _gamma_ld  # noqa: F401

__all__ = []
