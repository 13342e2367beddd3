"""Theorem 3 as printed: the closed loop (35), the LMIs (36)-(39), their size, and why they
cannot hold for the paper's example."""

from qsec.theorem3 import core as _core

# TEMPORARY (the split of core.py replaces this with an explicit face)
globals().update({k: v for k, v in vars(_core).items() if not k.startswith('__')})
