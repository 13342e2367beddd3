"""Theorem 3 as printed: the closed loop (35), the LMIs (36)-(39), their size, and why they
cannot hold for the paper's example.

===============  ================================================================  ================
module           holds                                                             paper
===============  ================================================================  ================
``data``         Theorem 3's matrices and scalars; our readings (INTERPRETATIONS)  (16), (18), (25)
``closed_loop``  the matrices after (35) for one rule, Delta-tilde, one step       (35), (39)
``size``         side and number of every LMI, variables, solver memory            (36)-(39)
``lmis``         (36)-(39) in cvxpy, exactly as printed, within a memory budget    (36)-(39)
``obstruction``  the solver-free infeasibility argument on the vector of (76)      App. C, (76)
``solve``        SCS on cvxpy's conic data, our re-check of its answer, record     (36)-(39)
===============  ================================================================  ================

Each module imports only from those above it in this table (an import-linter contract in
``pyproject.toml``); ``obstruction`` needs no solver, and cvxpy is imported only when a
problem is built or solved. ``qsec theorem3`` (:mod:`qsec.cli.theorem3`) runs
:func:`solve_with_scs` and writes JSON.
"""

from qsec.theorem3.closed_loop import (RuleMatrices, closed_loop_step, mean_delay_free_matrix,
                                       rule_matrices, uncertainty_structures)
from qsec.theorem3.data import (INTERPRETATIONS, Theorem3Constants, Theorem3Data,
                                paper_constants, synthetic_data, theorem3_data)
from qsec.theorem3.lmis import Theorem3Program, build_theorem3_lmis
from qsec.theorem3.obstruction import ObstructionResult, infeasibility_test
from qsec.theorem3.size import Theorem3Size, data_size, paper_size, theorem3_size
from qsec.theorem3.solve import solve_with_scs

__all__ = ["INTERPRETATIONS", "Theorem3Data", "theorem3_data", "synthetic_data",
           "Theorem3Constants", "paper_constants", "RuleMatrices", "rule_matrices",
           "uncertainty_structures", "closed_loop_step", "mean_delay_free_matrix",
           "Theorem3Size", "theorem3_size", "paper_size", "data_size", "Theorem3Program",
           "build_theorem3_lmis", "ObstructionResult", "infeasibility_test",
           "solve_with_scs"]
