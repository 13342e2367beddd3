"""``qsec.ts``: a small T-S fuzzy LMI toolbox in python-control's conventions.

Takes every size from the models it is given and imports no other ``qsec`` module (numpy,
scipy, control, cvxpy only). :class:`TSModel` holds local ``control.StateSpace`` models,
premises, grades and the rule table; every LMI is solved by Clarabel through
:func:`solve_lmi`, re-checked on the assembled matrices, and a failed solve raises
:class:`LmiError` naming the LMI. The paper's secure observer-based tracking loop (smoothed
attack models, cancellation, Bernoulli delays on both links) is :func:`secure_tracking_loop`,
its design :func:`secure_tracking_design`, on any T-S plant.
"""

from ._lmi import LmiError, LmiInfo, as_matrix, as_square_psd, solve_lmi, sym_block
from .model import TSModel
from .statefbk import pdc_dlqr, pdc_hinf_statefbk, pdc_lqr, pdc_stabilizing_gains
from .delayed import delayed_feedback_modes, pdc_delayed_dlqr, pdc_delayed_filter
from .stochsys import pdc_dlqe, pdc_hinf_filter, pdc_mixed_filter
from .lifted import LiftedLoop, bernoulli_delay_modes, networked_loop, vertex_matrix
from .certificate import NetworkedCertificate, lower_bound, networked_certificate
from .proof import VerifiedCheck, verified_positive_definite, verify_certificate
from .check import CertificateCheck, check_certificate
from .lyapunov import SecondMomentOperator, stochastic_lyapunov
from .networked import NetworkedDesign, networked_design
from .augment import augment_with_attacks
from .secure import cancelling_gain, secure_tracking_loop, smoothed_attack
from .networked import secure_delayed_filter, secure_tracking_design

__all__ = ["TSModel", "pdc_dlqr", "pdc_lqr", "pdc_delayed_dlqr", "pdc_delayed_filter",
           "delayed_feedback_modes", "networked_design", "NetworkedDesign",
           "augment_with_attacks", "smoothed_attack", "cancelling_gain",
           "secure_tracking_loop", "secure_delayed_filter", "secure_tracking_design",
           "pdc_hinf_statefbk", "pdc_stabilizing_gains", "pdc_dlqe",
           "pdc_hinf_filter", "pdc_mixed_filter", "LiftedLoop", "bernoulli_delay_modes",
           "networked_loop", "vertex_matrix", "NetworkedCertificate", "lower_bound",
           "networked_certificate", "VerifiedCheck", "verified_positive_definite",
           "verify_certificate", "CertificateCheck", "check_certificate", "SecondMomentOperator",
           "stochastic_lyapunov", "LmiError",
           "LmiInfo", "solve_lmi", "sym_block", "as_matrix", "as_square_psd"]
