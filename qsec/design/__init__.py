"""Our designs and the baselines: weights, observer and controller gains, the conventional
design, the stand-in, results and their storage."""

from qsec.design import core as _core

# TEMPORARY (the split of core.py replaces this with an explicit face)
globals().update({k: v for k, v in vars(_core).items() if not k.startswith('__')})
