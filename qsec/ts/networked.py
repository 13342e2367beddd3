"""The observer-based design of a networked T-S loop, delays of both links in the synthesis.

:func:`networked_design` chains the toolbox the way Theorem 3 of the paper means its design
(controller and observer gains that carry the Bernoulli delays of both links, then a
certificate of the whole loop), each step a ``qsec.ts`` function: the controller from
:func:`~qsec.ts.delayed.pdc_delayed_dlqr` (downlink law), the observer from
:func:`~qsec.ts.delayed.pdc_delayed_filter` at that controller (both laws), the certificate
from :func:`~qsec.ts.certificate.networked_certificate`. Where a delay-aware step fails, its
delay-free counterpart (:func:`~qsec.ts.statefbk.pdc_dlqr`,
:func:`~qsec.ts.stochsys.pdc_hinf_filter`) is used and the record names it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._lmi import LmiError
from .certificate import NetworkedCertificate, networked_certificate
from ._validate import as_matrix
from .delayed import _descend_observer, pdc_delayed_dlqr, pdc_delayed_filter
from .lifted import _stack, networked_loop
from .model import TSModel
from .secure import _Loop, _checked_plant, cancelling_gain, secure_tracking_loop
from .statefbk import pdc_dlqr
from .stochsys import pdc_hinf_filter

__all__ = ["NetworkedDesign", "networked_design", "secure_delayed_filter",
           "secure_tracking_design"]


@dataclass(frozen=True, eq=False)
class NetworkedDesign:
    """Result of :func:`networked_design`.

    Attributes
    ----------
    K : ndarray (r, m, n) or (1, m, n)
        Controller gains, u = -sum_j h_j K_j x-hat.
    L : ndarray (r, n, p) or (1, n, p)
        Observer gains.
    certificate : NetworkedCertificate or None
        The proven level of the loop (None when its level LMI is infeasible: ``reason``).
    delays : dict
        Which LMI made each gain: ``{'controller': ..., 'observer': ...}``, each
        ``'delay-aware'`` or ``'delay-free (<why>)'``.
    reason : str
        Why there is no certificate ('' when there is one).
    """

    K: np.ndarray
    L: np.ndarray
    certificate: NetworkedCertificate | None
    delays: dict
    reason: str = ""

    @property
    def proven(self) -> bool:
        """The loop's level is proven (a certificate exists and passed its proof)."""
        return self.certificate is not None and self.certificate.proven


def networked_design(model: TSModel, Q, R, *, Bw, Dw, Cz, downlink=(0.0, 0, 0),
                     uplink=(0.0, 0, 0), common: bool = False) -> NetworkedDesign:
    """Controller, observer and certificate of a networked T-S loop with Bernoulli delays.

    1. K: :func:`~qsec.ts.delayed.pdc_delayed_dlqr` (guaranteed cost of the applied input,
       weights Q, R, the ``downlink`` law); if it raises, :func:`~qsec.ts.statefbk.pdc_dlqr`.
    2. L: :func:`~qsec.ts.delayed.pdc_delayed_filter` at that K (the mean-square H-infinity
       level of the loop from w to z = Cz xi, both laws); if it raises,
       :func:`~qsec.ts.stochsys.pdc_hinf_filter` from w to e (delay-free).
    3. The certificate of the loop (:func:`~qsec.ts.certificate.networked_certificate`).

    Parameters
    ----------
    model : TSModel
        Discrete-time, D = 0, one output matrix C for all rules.
    Q, R : array_like
        State and applied-input weights of the controller (as :func:`pdc_delayed_dlqr`).
    Bw, Dw, Cz : array_like
        Disturbance, its feedthrough to y and the performance output (as
        :func:`~qsec.ts.lifted.networked_loop`).
    downlink, uplink : (p, d_min, d_max)
        Delay laws of the two links.
    common : bool
        One controller and one observer gain for all rules.

    Returns
    -------
    NetworkedDesign

    Raises
    ------
    ValueError
        Bad arguments, naming the argument.
    LmiError
        If even a delay-free step is infeasible (named).

    Examples
    --------
    Half the measurements of x+ = 1.5 x + u one or two samples late:

    >>> import control
    >>> m = TSModel([control.ss([[1.5]], [[1.0]], [[1.0]], [[0.0]], 1.0)])
    >>> d = networked_design(m, [[1.0]], [[1.0]], Bw=[[1.0, 0.0]], Dw=[[0.0, 0.1]],
    ...                      Cz=[[1.0]], uplink=(0.5, 1, 2))
    >>> d.delays, d.proven
    ({'controller': 'delay-aware', 'observer': 'delay-aware'}, True)
    """
    delays = {}
    K = _controller(model, Q, R, downlink, common, delays)
    net = dict(Bw=Bw, Dw=Dw, Cz=Cz, downlink=downlink, uplink=uplink)
    try:
        L = pdc_delayed_filter(model, K, common=common, **net)[0]
        delays["observer"] = "delay-aware"
    except LmiError as exc:
        L = pdc_hinf_filter(model, Bw, Dw, np.eye(model.n_states), common=common)[0]
        delays["observer"] = f"delay-free ({exc})"
    return _certified(lambda: networked_loop(model, K, L, **net), K, L, delays)


def _controller(model, Q, R, downlink, common, delays):
    """Step 1 of both designs: the delay-aware guaranteed-cost gain, else the delay-free one
    (``delays['controller']`` names which)."""
    try:
        K = pdc_delayed_dlqr(model, Q, R, downlink, common=common)[0]
        delays["controller"] = "delay-aware"
    except LmiError as exc:
        K = pdc_dlqr(model, Q, R, common=common)[0]
        delays["controller"] = f"delay-free ({exc})"
    return K


def _certified(lift, K, L, delays):
    """The last step of both designs: the certificate of the lifted loop, or why there is none."""
    try:
        cert = networked_certificate(lift())
    except LmiError as exc:
        return NetworkedDesign(K, L, None, delays, reason=str(exc))
    return NetworkedDesign(K, L, cert, delays,
                           reason="" if cert.proven else cert.reason or "not proven")


def _secure_setup(plant, smoothing, sensor_matrix, process_gain, downlink, uplink):
    """The checked layout of the secure loop, its observer's model and G-bar."""
    _checked_plant(plant)
    lp = _Loop(plant, smoothing, sensor_matrix, downlink, uplink)
    obs, Gbar = lp.observer_model(plant, as_matrix(process_gain, "process_gain",
                                                   (lp.n, lp.n)))
    return lp, obs, Gbar


def _hinf_start(lp, obs, Gbar, common):
    """The delay-free H-infinity filter of the observer's model from (v, n, delta_a, delta_s)
    to the whole estimation error."""
    cols = slice(0, lp.w["r"].start)
    Dw = np.zeros((lp.p, cols.stop))
    Dw[:, lp.w["n"]] = np.eye(lp.p)
    return pdc_hinf_filter(obs, Gbar[:, cols], Dw, np.eye(lp.nb), common=common)[0]


def _secure_innovations(lp, C, Cbar, loop):
    """Vertex labels (i, i) and [I_x, I_w] per delay mode of a secure loop (its observer's
    rule is the plant's at every vertex; the innovation does not depend on the gains)."""
    return ([(int(v), int(v)) for v in loop.vertices],
            [np.hstack(lp.innovation(C, Cbar, t2)) for _, t2 in loop.modes])


def secure_delayed_filter(plant: TSModel, K, Kr, *, smoothing, sensor_matrix, reference_matrix,
                          process_gain, Ce, Ct, noise=None, downlink=(0.0, 0, 0),
                          uplink=(0.0, 0, 0), common: bool = False, L0=None,
                          max_steps: int = 20, rtol: float = 1e-4):
    """Observer gains of the paper's secure tracking loop, delays of both links in mean square.

    :func:`~qsec.ts.delayed.pdc_delayed_filter` on the loop of
    :func:`~qsec.ts.secure.secure_tracking_loop`: the gains L_i of the observer of the
    augmented model (25) that lower the common-P mean-square H-infinity level rho of the
    lifted loop from w = [v, n, delta_a, delta_s, r] to z = [C_e e; C_t (x - X_r)], by
    gradient descent on the level SDP with its duals and continuation in the delay
    probabilities (as ``pdc_delayed_filter``). The observer's rule at each vertex is the
    plant's. A local method: the answer is a gain and the LMI level of its loop, not a proof
    (:func:`~qsec.ts.certificate.networked_certificate` proves one).

    Parameters
    ----------
    plant : TSModel
        As ``secure_tracking_loop``.
    K, Kr : array_like
        Controller gains on X-hat and X_r (e.g. :func:`~qsec.ts.secure.cancelling_gain`).
    smoothing, sensor_matrix, reference_matrix, process_gain, Ce, Ct, noise, downlink, uplink
        As ``secure_tracking_loop``.
    common : bool
        One gain for all rules (shape (1, n-bar, p)).
    L0 : array_like (r, n-bar, p) or (1, n-bar, p), optional
        The start; default the delay-free H-infinity filter
        (:func:`~qsec.ts.stochsys.pdc_hinf_filter`) of the observer's model from
        (v, n, delta_a, delta_s) to the whole estimation error.
    max_steps, rtol
        As ``pdc_delayed_filter``.

    Returns
    -------
    L : ndarray (r, n-bar, p) or (1, n-bar, p)
    gamma : float
        sqrt of the loop's common-P LMI level at L.
    P : ndarray
        Its Lyapunov matrix of xi (``secure_tracking_loop``'s layout).
    info : tuple of LmiInfo
        Every level SDP solved.

    Raises
    ------
    ValueError
        Bad arguments, naming the argument.
    LmiError
        If the continuation stalls (no gain keeps the loop mean-square stable), named.

    Examples
    --------
    Two states, both measured, an attack on the input and one on the first sensor, half the
    measurements one sample late:

    >>> import control
    >>> plant = TSModel([control.ss([[0.9, 0.1], [0.0, 1.05]], [[0.0], [0.1]], np.eye(2),
    ...                             np.zeros((2, 1)), 0.1)])
    >>> kw = dict(smoothing=([1.5, -0.5], [1.5, -0.5]), sensor_matrix=[[1.0], [0.0]],
    ...           reference_matrix=0.5 * np.eye(2), process_gain=0.1 * np.eye(2),
    ...           Ce=np.eye(6), Ct=np.eye(2), uplink=(0.5, 1, 1))
    >>> Kt = np.array([[[0.0, 4.0]]])
    >>> L, gamma, P, info = secure_delayed_filter(plant, cancelling_gain(Kt, 1), Kt,
    ...                                           max_steps=2, **kw)
    >>> L.shape, bool(gamma ** 2 < info[0].objective), all(i.ok for i in info)
    ((1, 6, 2), True, True)
    """
    loop_kw = dict(smoothing=smoothing, sensor_matrix=sensor_matrix,
                   reference_matrix=reference_matrix, process_gain=process_gain, Ce=Ce, Ct=Ct,
                   noise=noise)
    lp, obs, Gbar = _secure_setup(plant, smoothing, sensor_matrix, process_gain, downlink,
                                  uplink)
    r, nb, p = plant.n_rules, lp.nb, lp.p
    loop0 = secure_tracking_loop(plant, K, Kr, np.zeros((1, nb, p)), downlink=downlink,
                                 uplink=uplink, **loop_kw)            # validates every argument
    if not (isinstance(max_steps, (int, np.integer)) and max_steps >= 1):
        raise ValueError(f"max_steps: an integer >= 1, got {max_steps!r}")
    if not (np.isfinite(rtol) and rtol >= 0):
        raise ValueError(f"rtol: finite and >= 0, got {rtol!r}")
    name = (f"delay-aware secure observer LMI ({r} rule{'s' if r > 1 else ''}, "
            f"{'common gain' if common else 'PDC'}, downlink {tuple(downlink)}, uplink "
            f"{tuple(uplink)}: {len(loop0.modes)} modes, lifted side {loop0.n_states})")
    if L0 is None:
        L = _hinf_start(lp, obs, Gbar, common)
    else:
        L = np.array(_stack(L0, "L0", 1 if common else r, nb, p))
    C, Cbar = plant.C[0], obs.C[0]

    def loop_at(Lt, down, up):
        return secure_tracking_loop(plant, K, Kr, Lt, downlink=down, uplink=up, **loop_kw)

    return _descend_observer(loop_at, lambda loop: _secure_innovations(lp, C, Cbar, loop), L,
                             name, common, r, downlink, uplink, max_steps, rtol)


def secure_tracking_design(plant: TSModel, Q, R, *, smoothing, sensor_matrix, reference_matrix,
                           process_gain, Ce, Ct, noise=None, downlink=(0.0, 0, 0),
                           uplink=(0.0, 0, 0), common: bool = False,
                           max_steps: int = 20) -> NetworkedDesign:
    """The paper's secure observer-based tracking design on any T-S plant, then its certificate.

    1. K_t: :func:`~qsec.ts.delayed.pdc_delayed_dlqr` (weights Q, R, the ``downlink`` law); if
       it raises, :func:`~qsec.ts.statefbk.pdc_dlqr` (named delay-free).
    2. K = [K_t, I, 0, ...] (:func:`~qsec.ts.secure.cancelling_gain`): the controller (33),
       u = -K_t (x-hat - X_r) - f-hat_a.
    3. L: :func:`secure_delayed_filter` at that K (both laws); if it raises, its start, the
       delay-free H-infinity filter of the augmented model (25) (named delay-free).
    4. The certificate of the lifted loop (:func:`~qsec.ts.certificate.networked_certificate`).

    Parameters
    ----------
    plant : TSModel
        Discrete-time, D = 0, one C for all rules.
    Q, R : array_like
        Tracking weights (as :func:`~qsec.ts.delayed.pdc_delayed_dlqr`).
    smoothing, sensor_matrix, reference_matrix, process_gain, Ce, Ct, noise, downlink, uplink
        As :func:`~qsec.ts.secure.secure_tracking_loop`.
    common : bool
        One controller and one observer gain for all rules.
    max_steps : int
        Of the observer's descent (:func:`secure_delayed_filter`).

    Returns
    -------
    NetworkedDesign
        ``K`` the gain on X-hat (its first n columns K_t, also the gain K_r on X_r), ``L`` the
        observer gains, the certificate and which LMI made each gain.

    Raises
    ------
    ValueError
        Bad arguments, naming the argument.
    LmiError
        If even a delay-free step is infeasible (named).

    Examples
    --------
    The plant of :func:`secure_delayed_filter`'s example:

    >>> import control
    >>> plant = TSModel([control.ss([[0.9, 0.1], [0.0, 1.05]], [[0.0], [0.1]], np.eye(2),
    ...                             np.zeros((2, 1)), 0.1)])
    >>> d = secure_tracking_design(plant, np.eye(2), [[1.0]], smoothing=([1.5, -0.5], [1.5, -0.5]),
    ...                            sensor_matrix=[[1.0], [0.0]], reference_matrix=0.5 * np.eye(2),
    ...                            process_gain=0.1 * np.eye(2), Ce=np.eye(6), Ct=np.eye(2),
    ...                            uplink=(0.5, 1, 1), max_steps=3)
    >>> d.K.shape, d.delays, d.proven
    ((1, 1, 6), {'controller': 'delay-aware', 'observer': 'delay-aware'}, True)
    """
    lp, obs, Gbar = _secure_setup(plant, smoothing, sensor_matrix, process_gain, downlink,
                                  uplink)
    delays = {}
    Kt = _controller(plant, Q, R, downlink, common, delays)
    K = cancelling_gain(Kt, lp.q, lp.d + 1)
    net = dict(smoothing=smoothing, sensor_matrix=sensor_matrix,
               reference_matrix=reference_matrix, process_gain=process_gain, Ce=Ce, Ct=Ct,
               noise=noise, downlink=downlink, uplink=uplink)
    L0 = _hinf_start(lp, obs, Gbar, common)        # the descent's start and the fallback
    try:
        L = secure_delayed_filter(plant, K, Kt, common=common, L0=L0, max_steps=max_steps,
                                  **net)[0]
        delays["observer"] = "delay-aware"
    except LmiError as exc:
        L = L0
        delays["observer"] = f"delay-free ({exc})"
    return _certified(lambda: secure_tracking_loop(plant, K, Kt, L, **net), K, L, delays)
