"""qsec: reproduce, check and extend "Networked Security Observer-Based Reference Tracking
Control of Stochastic Quadrotor UAV System Under Cyber-Attack: T-S Fuzzy Approach".

Data flows one way: parameters -> plant and network -> T-S models -> augmented models
-> design -> simulation -> metrics -> figures.
"""

from .params import Setup, paper_setup
from .simulate import simulate, draw_realization
from .sweeps import sweep

__version__ = "0.1.0"
__all__ = ["Setup", "paper_setup", "simulate", "draw_realization", "sweep", "__version__"]
