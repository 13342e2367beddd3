"""Mean-square H-infinity certificate of the networked observer-based loop (ours, not the paper's).

For fixed gains the delayed, attacked closed loop of the simulator is lifted to one linear
stochastic system per local model (a "vertex", :mod:`~qsec.certify.lifted`, checked by
simulation in :mod:`~qsec.certify.trajectories`); a certificate is a P > 0 and a level rho
that satisfy the mean-square bounded-real inequality (MS-BRL) at every vertex: mean-square
stability and E sum |z|^2 <= rho sum |w|^2 from rest. :mod:`~qsec.certify.bounds` bounds rho
per vertex (Riccati, mean-system lower bound), :mod:`~qsec.certify.search` proposes one P
for all vertices, :mod:`~qsec.certify.continuation` lowers a proven level,
:mod:`~qsec.certify.blends` covers the membership mismatch and :mod:`~qsec.certify.channels`
the level of each channel; the floating-point proof judges every P.

The generic machinery lives in :mod:`qsec.ts`: the lifting itself
(:func:`qsec.ts.secure.secure_tracking_loop`, which :func:`lifted_loop` calls with the
quadrotor's matrices), :class:`LiftedLoop` and :func:`vertex_matrix` (:mod:`qsec.ts.lifted`),
the proof (:mod:`qsec.ts.proof`), the rounding constants (``qsec.ts._rounding``), the
threads (:mod:`qsec.ts.parallel`), the second-moment Lyapunov solver (:mod:`qsec.ts.lyapunov`)
and the eigenvalue re-check (:mod:`qsec.ts.check`); this package re-exports their public
names, so ``qsec.certify.verify_certificate`` and the like keep working. The layers
(pyproject.toml, contract "certify layers"): continuation > search > blends | channels >
bounds | trajectories > lifted. No cvxpy or SDP solver is imported here.
"""

from qsec.certify.blends import (BlendedLoops, mismatch_grade_vertices, relevant_premises,
                                 verify_blends)
from qsec.certify.bounds import mean_system_hinf, riccati_policy_iteration, vertex_optimum
from qsec.certify.lifted import (INPUT_NAMES_CONVENTIONAL, INPUT_NAMES_SECURITY, LiftedLoop,
                                 certificate_vertices, lifted_loop, vertex_matrix)
from qsec.certify.channels import (channel_groups, channel_level, channel_levels,
                                   restricted_loop)
from qsec.certify.search import active_set_common_P, first_order_common_P, select_vertices
from qsec.certify.continuation import continuation_common_P
from qsec.certify.trajectories import simulate_direct, simulate_lifted
from qsec.model.network import delay_modes
from qsec.ts.check import (CertificateCheck, check_certificate, distinct_rules,
                           perturbation_radius, relative_perturbation_radius)
from qsec.ts.lyapunov import SecondMomentOperator, stochastic_lyapunov
from qsec.ts.proof import (VerifiedCheck, assembly_error_bound, equilibrator, inverse_sqrt,
                           verified_positive_definite, verify_certificate)

# private helpers that qsec.design, qsec.report and notebook 03 reach through this face
# (``certify._weights``, ``certify._vertex_data``): here, but not in __all__
from qsec.certify.bounds import _vertex_data  # noqa: F401
from qsec.certify.lifted import _weights  # noqa: F401

__all__ = ["delay_modes", "LiftedLoop", "lifted_loop", "simulate_lifted", "simulate_direct",
           "vertex_matrix", "check_certificate", "CertificateCheck", "stochastic_lyapunov",
           "riccati_policy_iteration", "vertex_optimum", "mean_system_hinf",
           "first_order_common_P", "INPUT_NAMES_SECURITY", "INPUT_NAMES_CONVENTIONAL",
           "SecondMomentOperator", "perturbation_radius", "relative_perturbation_radius",
           "distinct_rules", "equilibrator", "verified_positive_definite", "assembly_error_bound",
           "VerifiedCheck", "verify_certificate", "verify_blends", "inverse_sqrt",
           "relevant_premises", "mismatch_grade_vertices", "BlendedLoops", "select_vertices",
           "active_set_common_P", "certificate_vertices", "channel_levels", "channel_level",
           "channel_groups", "restricted_loop", "continuation_common_P"]
