"""The joint analysis of a design (step 3): lower bounds, one common P, the proof, re-checks.

Theorem 3 as printed cannot be satisfied (FINDINGS.md / REPRODUCTION.md), so the designs keep
the paper's architecture, replace its LMIs by a two-step synthesis and certify the delayed loop
by a joint mean-square analysis (:mod:`qsec.certify`). A failed step is reported (``ok``
False, ``reason``), never a certificate. The steps of :func:`certify_design`:

1. Rules whose lifted matrices coincide are certified once (16 distinct of 32: z2 enters only
   through linear drag; :func:`qsec.certify.distinct_rules`); with PDC gains the vertices are
   the (rule, controller rule) pairs (:func:`qsec.certify.certificate_vertices`).
2. Rigorous lower bound: the delay-mean system's H-infinity norm on a frequency grid (any
   frequency gives a valid bound; :func:`qsec.certify.mean_system_hinf`) at every vertex.
3. With ``vertex_bisection``, the per-vertex optimum rho_v at the vertex of the largest bound
   (Riccati bisection: reported, not claimed as a proof); by default rho_v is that bound.
4. One common P: first-order search (:func:`qsec.certify.first_order_common_P`) at
   rho = target_factor * rho_v over the distinct vertices, started from the Riccati solution
   of the vertex-averaged loop. With ``mismatch`` (a bound delta_q on the difference of the
   premise grades of X and X-hat) an active set (:func:`qsec.certify.active_set_common_P`)
   started from the rules' solution also covers the vertices of bounded membership mismatch
   (:class:`qsec.certify.BlendedLoops`); if it fails the rules' certificate stands and the
   mismatch is reported as not covered (``mismatch_rounds=1``: only checked).
5. The judge: :func:`qsec.certify.verify_certificate` (a floating-point proof, margin
   ``relative_margin`` relative to each assembled matrix's norm in the coordinates P^{-1/2})
   at every rule ('ok') and mismatch vertex. Reported beside it: the eigenvalues in the
   original coordinates (:func:`qsec.certify.check_certificate`), the unrestricted double sum
   (``pairs``: every plant rule i with observer rule j != i, delta = 1) and the largest
   perturbation of P the certificate survives (:func:`qsec.certify.perturbation_radius`).

:func:`standin_certificate` certifies the stand-in of :mod:`qsec.design.standin` the same way.
"""

from __future__ import annotations

import time

import numpy as np

from qsec import certify
from qsec.design.results import _progress
from qsec.design.standin import standin_security_design
from qsec.gains import ObserverBasedDesign
from qsec.model import fuzzy
from qsec.model.models import DesignModels, design_models
from qsec.model.params import Setup, _jsonable, paper_setup

__all__ = ["certify_design", "standin_certificate", "RICCATI_TOL"]

RICCATI_TOL = 1e-11
"""Default ``riccati_tol`` of :func:`certify_design`: that of the stored certificates of the
Kalman designs (the LMI designs pass :data:`~qsec.design.weights.LMI_RICCATI_TOL`)."""


def certify_design(setup: Setup, design: ObserverBasedDesign, vertices=None,
                   target_factor: float = 1.25, max_eval: int = 3000, margin: float = 1e-9,
                   relative_margin: float = 1e-10, pairs: bool = True,
                   n_freq: int = 120, vertex_bisection: bool = False, mismatch=None,
                   mismatch_rounds: int = 1, mismatch_max_eval: int = 600, progress=None, *,
                   models: DesignModels | None = None, riccati_tol: float = RICCATI_TOL) -> dict:
    """Joint analysis (step 3): lower bounds, per-vertex optimum, one common P, re-checks.

    Steps 1-5 of the module docstring.

    Parameters
    ----------
    setup : Setup
    design : ObserverBasedDesign
        Common gains (M = 1), or PDC gains (M = 32): then the vertices are the pairs (rule i,
        controller rule k) with k over the distinct controller gains (the loop with plant and
        observer on the same grades is sum_i sum_k h_i h_k of these loops, and (MS-BRL) is
        convex in the loop matrices); ``mismatch`` and ``vertex_bisection`` need common
        gains.
    vertices : sequence of int, optional
        Rules to certify (default all); with ``mismatch`` it must be None.
    models : DesignModels, optional
        The models of ``setup`` (default built here); every lifted loop is assembled from them.
    riccati_tol : float
        Relative step at which the policy iteration of the vertex-averaged Riccati (the start
        of the common-P search) stops (:data:`RICCATI_TOL`;
        :data:`~qsec.design.weights.LMI_RICCATI_TOL` says why the LMI designs pass 1e-10).

    Returns
    -------
    dict
        'ok' (a common P proven at all rules and mismatch vertices), 'P', 'rho', 'check',
        'verified', 'mismatch', 'lower_bound' (rigorous, mean system), 'vertexwise', 'pairs'
        (the unrestricted double-sum check), 'perturbation', 'size', timings.
    """
    if vertex_bisection and design.K1.shape[0] > 1:
        raise ValueError("vertex_bisection: written for common gains (M = 1)")
    if mismatch is not None and vertices is not None:
        raise ValueError("mismatch: the mismatch vertices blend all rules; use vertices=None "
                         "or mismatch=None")
    t0 = time.perf_counter()
    models = design_models(setup) if models is None else models.check_setup(setup)
    am = models.augmented(design.attack_states)
    full, loop, rules, lbs, out = _lower_bounds(setup, design, am, vertices, n_freq, margin,
                                                relative_margin, progress, t0)
    if not np.all(np.isfinite(lbs)):
        out.update(ok=False, reason="the delay-mean loop is unstable at some vertex",
                   seconds=time.perf_counter() - t0)
        return out
    # step 2's bound: the level of the search unless step 3 replaces it
    rho_base, v_star = float(lbs.max()), int(np.argmax(lbs))
    _progress(progress, f"analysis: mean-system bound {rho_base:.6g} (rule {rules[v_star]}, "
                        "rigorous)")
    out.update(lower_bound_mean_system=rho_base, lower_bound=rho_base,
               lower_bound_kind="rigorous: H-infinity norm of the delay-mean system (E z "
                                "follows it)")
    if vertex_bisection:
        rho_base = _vertex_optimum(setup, design, am, loop, rules, v_star, margin, out, progress)
        if rho_base is None:
            out.update(ok=False, reason=f"no level found at rule {rules[v_star]}",
                       seconds=time.perf_counter() - t0)
            return out
    t2 = time.perf_counter()
    data = certify._vertex_data(loop, None, 1e-6)
    rho = target_factor * rho_base
    blend = g = gh = None
    if mismatch is not None:
        blend, g, gh = _mismatch_vertices(setup, design, am, mismatch, progress)
    best, history = _common_P_search(full, loop, data, rho, max_eval, margin, relative_margin,
                                     progress, riccati_tol)
    out["common"] = {"history": _jsonable(history), "seconds": time.perf_counter() - t2,
                     "method": "L-BFGS on squared-hinge eigenvalue penalty, scaled by the "
                               "vertex-averaged Riccati P"}
    if riccati_tol != RICCATI_TOL:
        # recorded only when not the default, so that the stored manifests stay as they are
        out["common"]["riccati_tol"] = float(riccati_tol)
    if best is None:
        out.update(ok=False, reason="no common P over all rules passed the verified re-check "
                                    f"(tried rho = {history[0]['rho']:.5g})",
                   seconds=time.perf_counter() - t0)
        return out
    if mismatch is not None:
        best, out["mismatch"] = _extend_to_mismatch(full, loop, blend, g, gh, best, mismatch,
                                                    margin, relative_margin, mismatch_rounds,
                                                    mismatch_max_eval, progress)
    rho, P, chk, vchk = best[:4]
    if pairs and len(rules) > 1:
        out["pairs"] = _check_pairs(setup, design, am, rules, P, rho, margin, relative_margin,
                                    progress)
    _conclude(out, full, P, rho, chk, vchk, lbs, relative_margin, t0)
    return out


def _lower_bounds(setup, design, am, vertices, n_freq, margin, relative_margin, progress, t0):
    """Steps 1-2: the lifted loops (all requested rules, distinct rules) and the mean bounds."""
    plant_rules, ctl_rules = certify.certificate_vertices(design, am.n_rules, vertices)
    full = certify.lifted_loop(setup, design, am, vertices=plant_rules,
                               controller_rules=ctl_rules)
    first, _ = certify.distinct_rules(full)
    rules = [int(full.vertices[v]) for v in first]
    ctl_first = None if ctl_rules is None else [int(ctl_rules[v]) for v in first]
    loop = certify.lifted_loop(setup, design, am, vertices=rules, controller_rules=ctl_first)
    size = full.size()
    size["distinct_vertices"] = loop.n_vertices
    _progress(progress, f"analysis: lifted loop {size}")
    lbs = np.array([certify.mean_system_hinf(loop, v, n_freq)[0] for v in range(loop.n_vertices)])
    out = {"size": size, "lower_bounds_mean_system": lbs.tolist(), "distinct_rules": rules,
           "distinct_controller_rules": ctl_first,
           "vertices": full.vertices.tolist(), "modes": [list(m) for m in loop.modes],
           "probabilities": loop.probabilities.tolist(), "margin": float(margin),
           "relative_margin": float(relative_margin),
           "seconds_lower_bound": time.perf_counter() - t0}
    return full, loop, rules, lbs, out


def _vertex_optimum(setup, design, am, loop, rules, v_star, margin, out, progress):
    """Step 3: rho_v at the vertex of the largest bound (``out['vertexwise']``), or None."""
    t1 = time.perf_counter()
    vo = certify.vertex_optimum(loop, v_star, rel_tol=1e-2)
    if not np.isfinite(vo["rho"]):
        return None
    sub = certify.lifted_loop(setup, design, am, vertices=[rules[v_star]])
    chk_v = certify.check_certificate(sub, vo["P"], vo["rho"], margin)
    out["vertexwise"] = {"rules": [rules[v_star]], "rho": [vo["rho"]],
                         "rho_riccati_rejected": [vo["rho_infeasible"]],
                         "max_eigenvalues": [float(chk_v.max_eigenvalues[0])],
                         "passed": bool(chk_v.passed), "rho_max": float(vo["rho"]),
                         "seconds": time.perf_counter() - t1}
    _progress(progress, f"analysis: rule {rules[v_star]}: rho_v = {vo['rho']:.6g} (re-check "
                        f"{chk_v.max_eigenvalues[0]:.2e}); Riccati rejects "
                        f"{vo['rho_infeasible']:.6g}")
    return float(vo["rho"])


def _mismatch_vertices(setup, design, am, mismatch, progress):
    """The vertices of bounded plant/observer membership mismatch (certify.BlendedLoops)."""
    blend = certify.BlendedLoops(setup, design, am)
    g, gh = certify.mismatch_grade_vertices(mismatch, blend.relevant)
    _progress(progress, f"analysis: {g.shape[0]} membership-mismatch vertices "
                        f"(|h-grade(X) - h-grade(X-hat)| <= {list(mismatch)})")
    return blend, g, gh


def _common_P_search(full, loop, data, rho, max_eval, margin, relative_margin, progress,
                     riccati_tol=RICCATI_TOL):
    """Step 4 over the rules at ``rho``: (best, history); best = (rho, P, check, verified, S, P0)
    or None, history the one record of the search (a list, as the manifests store it)."""
    A, B, Q, Ws, pr = data
    r = certify.riccati_policy_iteration(A, B, pr, Q, rho * np.eye(loop.n_inputs), Ws,
                                         tol=riccati_tol)
    if not r.feasible:
        return None, [{"rho": rho, "result": "averaged Riccati infeasible"}]
    res = certify.first_order_common_P(loop, rho, r.P, max_eval=max_eval, progress=progress)
    entry = {"rho": rho, "evaluations": res["evaluations"],
             "max_scaled_eigenvalue": res["max_scaled_eigenvalue"]}
    best = None
    if res["P"] is not None:
        # the judge: a floating-point proof at every rule (certify.verify_certificate);
        # the eigenvalues in the original coordinates are reported beside it
        vchk = certify.verify_certificate(full, res["P"], rho, relative_margin,
                                          congruence="P", precision="extended")
        chk = certify.check_certificate(full, res["P"], rho, margin)
        entry.update(check_max_eigenvalue=float(chk.max_eigenvalues.max()),
                     verified=bool(vchk.passed),
                     worst_equilibrated_relative=vchk.worst_relative())
        if vchk.passed:
            best = (rho, res["P"], chk, vchk, res["S"], r.P)
    return best, [entry]


def _extend_to_mismatch(full, loop, blend, g, gh, best, mismatch, margin, relative_margin,
                        mismatch_rounds, mismatch_max_eval, progress):
    """Step 4 at the mismatch vertices: (best, the 'mismatch' record).

    An active-set search from the rules' solution, at the same rho; without success the
    rules' P stays and the mismatch is reported as not covered (with the count of proven
    vertices).
    """
    t4 = time.perf_counter()
    rho_m, P_m, _, _, S_m, P0_m = best
    ext = certify.active_set_common_P(loop, blend, g, gh, rho_m, P0_m, relative_margin,
                                      max_eval=mismatch_max_eval, rounds=mismatch_rounds,
                                      progress=progress, S0=S_m)
    ok_ext = False
    # the active set judged in double precision; the claim is judged in extended below
    if ext["P"] is not None and ext["extra_check"].passed:
        v2 = certify.verify_certificate(full, ext["P"], rho_m, relative_margin,
                                        congruence="P", precision="extended")
        if v2.passed:
            ok_ext = True
            best = (rho_m, ext["P"], certify.check_certificate(full, ext["P"], rho_m, margin),
                    v2, None, None)
    # the claim is judged in extended precision; a failure is reported from the
    # active set's double-precision check (the counts differ only in rounding bounds)
    last = (certify.verify_blends(blend, g, gh, best[1], rho_m, relative_margin)
            if ok_ext else ext["extra_check"])
    record = {
        "delta": [float(x) for x in mismatch], "premises": list(fuzzy.PREMISE_NAMES),
        "relevant": [fuzzy.PREMISE_NAMES[q] for q in blend.relevant],
        "vertices": int(g.shape[0]), "passed": bool(ok_ext and last.passed),
        "proven_vertices": int(last.verified.sum()),
        "worst_equilibrated_relative": last.worst_relative(),
        "active_set": _jsonable(ext["history"]), "evaluations": int(ext["evaluations"]),
        "seconds": time.perf_counter() - t4}
    _progress(progress, f"analysis: mismatch vertices {'proven' if ok_ext else 'NOT proven'}"
                        f" ({int(last.verified.sum())} of {g.shape[0]})")
    return best, record


def _check_pairs(setup, design, am, rules, P, rho, margin, relative_margin, progress):
    """Step 5's unrestricted double sum: P at every (plant rule i, observer rule j), i != j."""
    t3 = time.perf_counter()
    rules = sorted(set(rules))
    ij = [(i, j) for i in rules for j in rules if i != j]
    pl = certify.lifted_loop(setup, design, am, vertices=[i for i, _ in ij],
                             observer_rules=[j for _, j in ij])
    pc = certify.check_certificate(pl, P, rho, margin)
    pv = certify.verify_certificate(pl, P, rho, relative_margin, congruence="P")
    worst = int(np.argmax(pv.equilibrated_relative))
    record = {"count": len(ij), "passed": bool(pv.passed),
              "proven": int(pv.verified.sum()),
              "max_eigenvalue": float(pc.max_eigenvalues.max()),
              "max_relative_to_norm": float(pc.relative_to_norm.max()),
              "worst_equilibrated_relative": pv.worst_relative(),
              "failed": int(np.sum(~pv.verified)), "worst_pair": list(ij[worst]),
              "seconds": time.perf_counter() - t3}
    _progress(progress, f"analysis: unrestricted double sum ({len(ij)} pairs): "
                        f"{'proven' if pv.passed else 'NOT proven'} ({int(pv.verified.sum())} "
                        f"proven), max eigenvalue {pc.max_eigenvalues.max():.3e}")
    return record


def _conclude(out, full, P, rho, chk, vchk, lbs, relative_margin, t0):
    """Step 5's record of the proven certificate (perturbation radius, checks) into ``out``."""
    pert = certify.perturbation_radius(full, P, rho)
    pert.update(certify.relative_perturbation_radius(full, P, rho))
    out["perturbation"] = pert
    out.update(ok=True, P=P, rho=float(rho), check=chk,
               max_eigenvalue=float(chk.max_eigenvalues.max()),
               max_relative_eigenvalue=float(chk.relative.max()),
               max_eigenvalue_relative_to_norm=float(chk.relative_to_norm.max()),
               min_eig_P=float(chk.min_eig_P), tightness=float(rho / lbs.max()),
               verified={"passed": bool(vchk.passed), "relative_margin": float(relative_margin),
                         "worst_equilibrated_relative": vchk.worst_relative(),
                         "max_error_bound_relative": float(vchk.error_bound_relative.max()),
                         "P_verified": bool(vchk.P_verified),
                         "method": "Rump's floating-point Cholesky proof in the coordinates "
                                   "T = P^(-1/2) (then exact power-of-two equilibration), "
                                   "assembly and transformation errors bounded"},
               seconds=time.perf_counter() - t0)


def standin_certificate(setup: Setup | None = None, vertices=None, progress=None, *,
                        models: DesignModels | None = None) -> dict:
    """Certify the stand-in Riccati design of :mod:`qsec.design.standin` with the same machinery.

    ``models`` (:class:`~qsec.model.models.DesignModels` of ``setup``) default built here once,
    for the stand-in's hover models and the certificate's lifted loops.
    """
    setup = paper_setup() if setup is None else setup
    models = design_models(setup) if models is None else models.check_setup(setup)
    d = standin_security_design(setup, models=models)
    return certify_design(setup, d, vertices=vertices, progress=progress, models=models)
