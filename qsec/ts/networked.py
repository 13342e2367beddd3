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
from .delayed import pdc_delayed_dlqr, pdc_delayed_filter
from .lifted import networked_loop
from .model import TSModel
from .statefbk import pdc_dlqr
from .stochsys import pdc_hinf_filter

__all__ = ["NetworkedDesign", "networked_design"]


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
    try:
        K = pdc_delayed_dlqr(model, Q, R, downlink, common=common)[0]
        delays["controller"] = "delay-aware"
    except LmiError as exc:
        K = pdc_dlqr(model, Q, R, common=common)[0]
        delays["controller"] = f"delay-free ({exc})"
    net = dict(Bw=Bw, Dw=Dw, Cz=Cz, downlink=downlink, uplink=uplink)
    try:
        L = pdc_delayed_filter(model, K, common=common, **net)[0]
        delays["observer"] = "delay-aware"
    except LmiError as exc:
        L = pdc_hinf_filter(model, Bw, Dw, np.eye(model.n_states), common=common)[0]
        delays["observer"] = f"delay-free ({exc})"
    try:
        cert = networked_certificate(networked_loop(model, K, L, **net))
    except LmiError as exc:
        return NetworkedDesign(K, L, None, delays, reason=str(exc))
    return NetworkedDesign(K, L, cert, delays,
                           reason="" if cert.proven else cert.reason or "not proven")
