"""Unit roundoffs and the error constants gamma_k of floating-point error analysis.

u = 2^-53 for IEEE double, 2^-64 for numpy's longdouble on x86 (80-bit extended);
gamma_k = k u / (1 - k u) bounds the relative error of a sum or dot product of k terms
(Higham, 'Accuracy and Stability of Numerical Algorithms', Sec. 3.1). Used by
:mod:`qsec.ts.check` and :mod:`qsec.ts.proof`.
"""

from __future__ import annotations

import numpy as np

__all__ = []

_UNIT_ROUNDOFF = 2.0 ** -53
_LD = np.longdouble
_UNIT_ROUNDOFF_LD = float(np.finfo(np.longdouble).epsneg)   # 2^-64 on x86 (80-bit extended)


def _gamma(k: int) -> float:
    """gamma_k with the unit roundoff of double."""
    ku = k * _UNIT_ROUNDOFF
    return ku / (1.0 - ku)


def _gamma_ld(k: int) -> float:
    """gamma_k with the unit roundoff of numpy's longdouble."""
    ku = k * _UNIT_ROUNDOFF_LD
    return ku / (1.0 - ku)
