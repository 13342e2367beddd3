"""The lifted delayed loop of the quadrotor: the closed loop of the simulator as one system.

For fixed gains (K1, K2, L) the linear closed loop of :mod:`qsec.simulation` (controller (34),
downlink (5), sensor and uplink (4), plant (6) linearized, observer (32), reference model
(13)) at the local models is the paper's secure tracking loop of
:func:`qsec.ts.secure.secure_tracking_loop` (its module doc: the coordinates
xi = [x, X_r, e, Da, Ds, u~ lags, y~ lags] without the attack models' marginal modes, Remark 5
(ii)); this module passes it the quadrotor's matrices: the 12-state plant blocks of the
augmented models (25), E_s, A_r, G_v = h I, the Wiener term, z = [Q1^{1/2} e; Q2^{1/2}
(x - X_r)] (:class:`qsec.model.params.WeightParams`), the coefficients a_i, b_i and the delay
laws of the setup, and (33)'s gains in that function's sign (K = -(K1 + K2), K_r = -K2).

The disturbance is w = [v (12), n (6), delta_a (4), delta_s (1), r (12)] for the security
design and w = [v, n, f_a (4), f_s (1), r] for the conventional one (no attack states).
A certificate is a P > 0 and rho with, at every vertex i,

    Phi_i(P, rho) = sum_theta p_theta [A_theta B_theta]^T P [A_theta B_theta]
                    + diag(h W^T P W + C_z^T C_z - P, -rho I)  <=  -margin I,        (MS-BRL)

which gives mean-square stability and E sum_k |z(k)|^2 <= rho sum_k |w(k)|^2 from xi(0) = 0:
the mean-square analogue of the paper's (14)/(18), linear in P (no Schur copy per mode).
"""

from __future__ import annotations

import control
import numpy as np

from qsec.gains import ObserverBasedDesign
from qsec.model.augmented import AugmentedModels, augmented_models
from qsec.model.params import Setup
from qsec.model.quadrotor import sensor_attack_matrix
from qsec.ts import TSModel
from qsec.ts.lifted import LiftedLoop, vertex_matrix  # noqa: F401 (this module's public names)
from qsec.ts.secure import secure_tracking_loop

__all__ = ["INPUT_NAMES_SECURITY", "INPUT_NAMES_CONVENTIONAL", "CHANNELS", "LiftedLoop",
           "lifted_loop", "vertex_matrix", "certificate_vertices"]

_VN = tuple(f"v{i}" for i in range(12)) + tuple(f"n{i}" for i in range(6))
_R = tuple(f"r{i}" for i in range(12))
INPUT_NAMES_SECURITY = _VN + tuple(f"delta_a{i + 1}" for i in range(4)) + ("delta_s",) + _R
INPUT_NAMES_CONVENTIONAL = _VN + tuple(f"f_a{i + 1}" for i in range(4)) + ("f_s",) + _R
# the disturbance w (35 entries): v, n, delta_a (f_a), delta_s (f_s), r
CHANNELS = {"v": slice(0, 12), "n": slice(12, 18), "attack": slice(18, 23), "r": slice(23, 35)}


def _weights(setup: Setup, nb: int):
    """Q1 (n-bar) and Q2 (12) diagonals of the performance output z."""
    return setup.weights.estimation_diagonal(nb), setup.weights.tracking_diagonal()


def _gains(design: ObserverBasedDesign, name, n_rules):
    """The gains ``name`` of every rule, shape (n_rules, ...): common gains broadcast."""
    arr = getattr(design, name)
    if arr.shape[0] == 1:
        return np.broadcast_to(arr, (n_rules,) + arr.shape[1:])
    if arr.shape[0] != n_rules:
        raise ValueError(f"design.{name}: gains must be common (M = 1) or one per rule "
                         f"({n_rules}), got {arr.shape[0]}")
    return arr


def _check_models(setup: Setup, design: ObserverBasedDesign, models: AugmentedModels):
    """Step 1 of :func:`lifted_loop`: the models, the lag and the gains' size agree."""
    if models.attack_states != design.attack_states:
        raise ValueError("models.attack_states: must match design.attack_states")
    if design.attack_states and design.lag != setup.lag:
        raise ValueError(f"design.lag: design has d = {design.lag}, setup has d = {setup.lag}")
    if design.n_states != models.n_states:
        raise ValueError(f"design.L: n = {design.n_states} does not match the models' "
                         f"{models.n_states}")


def lifted_loop(setup: Setup, design: ObserverBasedDesign, models: AugmentedModels | None = None,
                vertices=None, observer_rules=None, controller_rules=None) -> LiftedLoop:
    """Assemble the lifted loop (module docstring) for frozen gains at the given vertices.

    Parameters
    ----------
    setup : Setup
    design : ObserverBasedDesign
        Common (M = 1) or PDC gains (one per rule); with attack states the attack columns
        of K-bar = K1 + K2 sum to -I over the lags of f_a and to 0 over those of f_s.
    models : AugmentedModels, optional
        Default ``augmented_models(setup, design.attack_states, 'fuzzy')``.
    vertices : sequence of int, optional
        Rules to assemble; default all.
    observer_rules : sequence of int, optional
        The rule j of the observer's model (and of L) at each vertex (default: the plant's
        rule i). With j != i the error gains (A_i - A_j) x + (B_i - B_j)(u_p + f_a): the pairs
        (i, j) are the vertices of sum_i sum_j h_i(X) h_j(X-hat).
    controller_rules : sequence of int, optional
        The rule k of K1_k, K2_k at each vertex (default: the observer's rule j); with PDC
        gains the loop is sum_i sum_k h_i h_k of the loops at (i, i, k).

    Returns
    -------
    LiftedLoop

    Raises
    ------
    ValueError
        Gains neither common nor one per rule, a lag mismatch, or attack columns that do not
        cancel the level.
    """
    if models is None:
        models = augmented_models(setup, attack_states=design.attack_states, rules="fuzzy")
    _check_models(setup, design, models)
    r, sec, net = models.n_rules, design.attack_states, setup.network
    K1, K2, Lg = (_gains(design, name, r) for name in ("K1", "K2", "L"))
    plant = TSModel([control.ss(models.A[i][:12, :12], models.B[i][:12], models.C[0][:, :12],
                                np.zeros((6, 4)), setup.h) for i in range(r)])
    q1, q2 = _weights(setup, models.n_states)
    att = setup.attacks
    try:
        # (33) in qsec.ts's sign: u = -K X-hat + K_r X_r with K = -(K1 + K2), K_r = -K2 on x
        return secure_tracking_loop(
            plant, -(K1 + K2), -K2[:, :, :12], Lg, sensor_matrix=sensor_attack_matrix(att),
            reference_matrix=np.array(setup.reference.reference_model_matrix),
            process_gain=setup.h * np.eye(12), noise=models.E[:12, :12],
            Ce=np.diag(np.sqrt(q1)), Ct=np.diag(np.sqrt(q2)),
            smoothing=(att.actuator_coefficients, att.sensor_coefficients) if sec else None,
            downlink=(net.downlink_delay_probability, *net.downlink_delay_bounds),
            uplink=(net.uplink_delay_probability, *net.uplink_delay_bounds),
            vertices=vertices, observer_rules=observer_rules, controller_rules=controller_rules)
    except ValueError as exc:
        if str(exc).startswith("K:"):       # name the design's gains, not qsec.ts's K
            raise ValueError(f"design.K1 + design.K2 (as -K){str(exc)[1:]}") from None
        raise


def certificate_vertices(design: ObserverBasedDesign, n_rules: int, vertices=None) -> tuple:
    """The vertices a certificate of ``design`` must hold at: (plant rules, controller rules).

    Common gains: the rules (controller rules None). PDC gains: every (rule i, controller
    rule k) pair, k over the distinct controller gains; (MS-BRL) is convex in the loop
    matrices, so a P that holds at every pair holds for every grade h.

    Parameters
    ----------
    design : ObserverBasedDesign
    n_rules : int
    vertices : sequence of int, optional
        Restrict the plant rules (default all).

    Returns
    -------
    (ndarray, ndarray or None)
    """
    rules = np.arange(n_rules) if vertices is None else np.asarray(vertices, dtype=int)
    if design.K1.shape[0] == 1:
        return rules, None
    Kbar = design.K1 + design.K2
    ks = [k for k in range(Kbar.shape[0])
          if not any(np.array_equal(Kbar[k], Kbar[j]) and np.array_equal(design.K2[k], design.K2[j])
                     for j in range(k))]
    return np.repeat(rules, len(ks)), np.tile(np.array(ks, dtype=int), rules.size)
