"""What a design returns and how it is stored: certified results, explicit failures.

* :class:`DesignResult`: a certified design (gains with status 'certified', the certificate
  matrix P, the certified level rho and a JSON-able report).
* :class:`DesignFailure`: a failed step (synthesis or certificate) named with its reason; the
  uncertified gains are kept for diagnosis only, never a design marked certified.
* :func:`save_result`: npz + manifest through :func:`qsec.gains.save_design`, the certificate
  (P, rho) alongside, bound to the gains it proves (:func:`qsec.gains.save_certificate`); a
  failure is stored as 'uncertified', or as a ``.failed.json`` record.

Also the assembly of gains of form (33)-(34) from K and L (``_assemble``), the judgement of a
certificate into a result (``_judged``) and the JSON conversion of reports.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from qsec.gains import ObserverBasedDesign, save_design
from qsec.model.params import Setup, _jsonable

__all__ = ["DesignResult", "DesignFailure", "save_result"]


@dataclass
class DesignResult:
    """A certified design: the gains (status 'certified'), the certificate and the numbers.

    Attributes
    ----------
    design : ObserverBasedDesign
    P : ndarray
        The common certificate matrix of (MS-BRL) (see :mod:`qsec.certify`).
    rho : float
        Certified level over all vertices.
    report : dict
        JSON-able: synthesis levels, lower bounds, margins, problem sizes, timings.
    """

    design: ObserverBasedDesign
    P: np.ndarray
    rho: float
    report: dict
    ok: bool = True


@dataclass
class DesignFailure:
    """An explicit failed design: why and where, the uncertified gains for diagnosis only.

    ``ok`` is False; there is no ``design`` attribute (nothing to simulate as if valid).
    """

    name: str
    stage: str
    reason: str
    gains: dict = field(default_factory=dict)
    report: dict = field(default_factory=dict)
    ok: bool = False


def _progress(progress, msg):
    if progress is not None:
        progress(msg)


def _assemble(setup: Setup, attack_states: bool, K, L, name, label) -> ObserverBasedDesign:
    """Uncertified gains of form (33)-(34) from K (4, 12) and L (n, 6), common or stacked per
    rule (M, ...): K1 = [0, -C_fa, 0] with attack states (else 0), K2 = [K, 0, 0]."""
    K, L = np.asarray(K), np.asarray(L)
    K2 = np.zeros(K.shape[:-1] + (L.shape[-2],))
    K2[..., :12] = K
    K1 = np.zeros_like(K2)
    if attack_states:
        K1[..., 12:16] = -np.eye(4)        # cancel f-hat_a(k) = C_fa F-hat_a(k), form (33)
    return ObserverBasedDesign(name=name, K1=K1, K2=K2, L=L, attack_states=attack_states,
                               lag=setup.lag, label=label)


def _certificate_report(cert: dict, t0: float) -> dict:
    """The JSON-able record of a :func:`~qsec.design.certificate.certify_design` result: its
    entries without the matrices, the eigenvalue re-check, the total time since ``t0`` and
    whether the plant/observer membership mismatch was covered (proven, not assumed)."""
    rep = {k: v for k, v in cert.items() if k not in ("P", "check", "P_vertices")}
    if "check" in cert:
        rep["check_max_eigenvalues"] = cert["check"].max_eigenvalues.tolist()
        rep["check_cholesky_ok"] = bool(np.all(cert["check"].cholesky_ok))
    rep["total_seconds"] = time.perf_counter() - t0
    rep["mismatch_covered"] = bool((cert.get("mismatch") or {}).get("passed", False))
    return _jsonable(rep)


def _judged(setup, name, label, gains: ObserverBasedDesign, info: dict, cert, t0,
            checked: str = "certificate"):
    """Uncertified ``gains`` judged by ``cert``: a :class:`DesignResult`, or a failure with them.

    ``info`` (the synthesis record ...) gets the certificate's report; ``checked`` names the
    check in the label of failed gains."""
    info = dict(info, certificate=_certificate_report(cert, t0))
    kw = dict(name=name, K1=gains.K1, K2=gains.K2, L=gains.L, attack_states=gains.attack_states,
              lag=setup.lag, info=info)
    if not cert.get("ok", False):
        unc = ObserverBasedDesign(status="uncertified",
                                  label=f"{label} [{checked} FAILED: uncertified]", **kw)
        return DesignFailure(name=name, stage="certificate", reason=cert.get("reason", "failed"),
                             gains={"design": unc}, report=info)
    return DesignResult(design=ObserverBasedDesign(status="certified", label=label, **kw),
                        P=cert["P"], rho=float(cert["rho"]), report=info)


def save_result(result, setup: Setup, out_dir="data/gains") -> Path:
    """Store a design: npz + manifest (:func:`qsec.gains.save_design`), certificate P alongside.

    A :class:`DesignFailure` with gains is stored with status 'uncertified' and its failure
    (stage, reason, the measured numbers) in the manifest; without gains only a
    ``<name>.failed.json`` record is written.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    d = result.design if result.ok else result.gains.get("design")
    if d is None:
        path = out_dir / f"{result.name}.failed.json"
        path.write_text(json.dumps(_jsonable({"name": result.name, "status": "failed",
                                              "stage": result.stage, "reason": result.reason,
                                              "setup_hash": setup.hash(),
                                              "report": result.report}), indent=2) + "\n")
        return path
    cert = d.info["certificate"] if result.ok else result.report.get("certificate", {})
    extra = {"solver": solver_text(d.info), "lower_bound": cert.get("lower_bound"),
             "timings": {"total_seconds": cert.get("total_seconds"),
                         "analysis_seconds": cert.get("seconds")}}
    if not result.ok:
        # (save_design removes a certificate of earlier gains: it does not certify these)
        extra.update(rho=None, certificate_status="failed",
                     failure={"stage": result.stage, "reason": result.reason},
                     vertexwise_rho_max=cert.get("vertexwise", {}).get("rho_max"))
        return save_design(d, out_dir / d.name, setup, manifest_extra=_jsonable(extra))
    extra.update(certificate_status="passed", rho=result.rho,
                 max_eigenvalue=cert.get("max_eigenvalue"), margin=cert.get("margin"))
    syn = d.info.get("synthesis", {})
    if syn.get("method") == "lmi":
        # how the gains were made and what the certificate covers, at a glance
        extra["synthesis"] = {k: syn[k] for k in ("method", "solver", "status", "seconds")}
        mm = cert.get("mismatch") or {}
        extra["certificate"] = {"mismatch_covered": bool(cert.get("mismatch_covered", False)),
                                "mismatch_delta": mm.get("delta")}
    return save_design(d, out_dir / d.name, setup, manifest_extra=_jsonable(extra),
                       certificate=(result.P, np.array(result.rho)))

_CERTIFICATE_TOOLS = ("mean-square Riccati policy iteration (vertex optima); L-BFGS (scipy) on an "
                      "eigenvalue hinge (common P); numpy.linalg.eigvalsh/cholesky re-check")
_KALMAN_SYNTHESIS = "scipy.linalg.solve_discrete_are (H-infinity filter, bisection), control.dlqr"
_LMI_SYNTHESIS = "cvxpy + CLARABEL (the synthesis LMIs)"


def solver_text(info: dict) -> str:
    """The manifest's ``solver`` field: how the gains were made, then the certificate's tools.

    >>> solver_text({"synthesis": {"method": "lmi"}}).split(";")[0]
    'cvxpy + CLARABEL (the synthesis LMIs)'
    """
    lmi = (info or {}).get("synthesis", {}).get("method") == "lmi"
    return f"{_LMI_SYNTHESIS if lmi else _KALMAN_SYNTHESIS}; {_CERTIFICATE_TOOLS}"