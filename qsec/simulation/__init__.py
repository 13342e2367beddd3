"""The networked, attacked closed loop over seeded realizations (one compiled numba kernel),
results as pandas, and the metrics of Section V.

``engine`` (the batched loop (32), (34), (6)), ``metrics`` (MISE, MITSE), ``nlsys_loop`` (the
same loop as a python-control ``nlsys``, the reference of the tests). Never imports the
design or certificate machinery, nor cvxpy.
"""

from qsec.simulation.engine import (Realization, SimulationResult, draw_realization,
                                    initial_states, scenario_signals, simulate)

__all__ = ["simulate", "draw_realization", "Realization", "SimulationResult",
           "initial_states", "scenario_signals"]
