"""Our certificate: the lifted delayed loop, lower bounds, the common-P search and the
floating-point proof."""

from qsec.certify import core as _core

# TEMPORARY (the split of core.py replaces this with an explicit face)
globals().update({k: v for k, v in vars(_core).items() if not k.startswith('__')})
