"""The networked, attacked closed loop over seeded realizations (one compiled numba kernel),
results as pandas, and the metrics of Section V.

``realization`` (the seeded draws of the channels (4)-(5) and the plant (6), the scenario's
deterministic signals, initial states), ``kernel`` (the compiled plant step, blended
operators and step loop (32), (34), (6)), ``engine`` (:func:`simulate`, the driver),
``results`` (:class:`SimulationResult`, pandas views), ``metrics`` (MISE, MITSE),
``nlsys_loop`` (the same loop as a python-control ``nlsys``, the reference of the tests).
Imports only :mod:`qsec.model` and :mod:`qsec.gains`: never the design or certificate
machinery, nor cvxpy.
"""

from qsec.simulation.engine import flight_model_setup, simulate
from qsec.simulation.realization import (Realization, draw_realization, initial_states,
                                         scenario_signals)
from qsec.simulation.results import SimulationResult

__all__ = ["simulate", "flight_model_setup", "draw_realization", "Realization", "SimulationResult",
           "initial_states", "scenario_signals"]
