"""qsec: reproduce, check and extend "Networked Security Observer-Based Reference Tracking
Control of Stochastic Quadrotor UAV System Under Cyber-Attack: T-S Fuzzy Approach".

The subpackages follow the data flow, each importing only from those before it (an
import-linter contract in ``pyproject.toml``, checked by the tests):

``model`` (parameters, plant, network, attacks, reference, T-S and augmented models,
Theorem 2) -> ``gains`` (the design type and its storage) -> ``simulation`` (the
networked, attacked loop; metrics) -> ``theorem3`` | ``certify`` (Theorem 3 as printed;
our certificate) -> ``design`` (our designs and the baselines) -> ``report`` (Section V,
figures, sweeps, the ledger) -> ``cli``.
"""

from qsec._version import __version__
from qsec.model.params import Setup, paper_setup
from qsec.simulation import simulate, draw_realization
from qsec.report.sweeps import sweep

__all__ = ["Setup", "paper_setup", "simulate", "draw_realization", "sweep", "__version__"]
