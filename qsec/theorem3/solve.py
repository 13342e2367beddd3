"""The numerical confirmation: (36)-(39) solved by SCS, the answer re-checked by us.

:func:`solve_with_scs` hands cvxpy's conic data of a
:class:`~qsec.theorem3.lmis.Theorem3Program` to SCS directly, re-checks what comes back and
returns a JSON-able record, which ``qsec theorem3`` (:mod:`qsec.cli.theorem3`) writes next to
the solver-free argument of :mod:`qsec.theorem3.obstruction`.
"""

from __future__ import annotations

import platform
import resource
import time
from dataclasses import asdict

import numpy as np

from qsec import lmi
from qsec.theorem3.lmis import Theorem3Program

__all__ = ["solve_with_scs"]


def _versions() -> dict:
    import cvxpy  # lazy: only a solve needs these
    import scipy
    import scs
    return {"python": platform.python_version(), "numpy": np.__version__,
            "scipy": scipy.__version__, "cvxpy": cvxpy.__version__, "scs": scs.__version__}


def _peak_rss_bytes() -> float:
    return float(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss) * 1024.0


def solve_with_scs(program: Theorem3Program, settings: dict | None = None) -> dict:
    """Solve the feasibility problem with SCS directly on cvxpy's conic data and re-check.

    An 'infeasible' certificate y is re-checked by
    :func:`qsec.lmi.recheck_infeasibility_certificate`, a 'solved' point by
    :meth:`Theorem3Program.max_violation`.

    Parameters
    ----------
    program : Theorem3Program
    settings : dict, optional
        SCS settings (default SCS's own defaults, verbose off).

    Returns
    -------
    dict
        JSON-able: status, iterations, times, peak memory, the re-check, versions.
    """
    import cvxpy as cp  # lazy: only a solve needs it
    import scs

    t0 = time.perf_counter()
    data, chain, inv = program.problem.get_problem_data(cp.SCS)
    t_canon = time.perf_counter() - t0
    dims = data["dims"]
    cone = {"z": int(dims.zero), "l": int(dims.nonneg), "s": [int(s) for s in dims.psd]}
    if dims.soc or dims.exp or getattr(dims, "p3d", []):
        raise ValueError("program: unexpected cone types for Theorem 3 (only PSD expected)")
    opts = {"verbose": False, **(settings or {})}
    t1 = time.perf_counter()
    solver = scs.SCS({"A": data["A"], "b": data["b"], "c": data["c"]}, cone, **opts)
    sol = solver.solve()
    t_solve = time.perf_counter() - t1
    info = sol["info"]
    out = {
        "status": info["status"], "status_val": int(info["status_val"]),
        "iterations": int(info["iter"]), "solve_time_s": round(t_solve, 1),
        "canonicalization_time_s": round(t_canon, 1),
        "scs_reported": {k: float(info[k]) for k in ("pobj", "dobj", "res_pri", "res_dual",
                                                    "res_infeas", "res_unbdd_a", "res_unbdd_p")
                         if k in info},
        "conic_problem": {"rows": int(data["A"].shape[0]), "columns": int(data["A"].shape[1]),
                          "nonzeros": int(data["A"].nnz),
                          "psd_cone_sides": sorted(cone["s"], reverse=True)[:5],
                          "n_psd_cones": len(cone["s"])},
        "settings": opts, "versions": _versions(),
    }
    if info["status_val"] in (-2, -7):     # infeasible / infeasible_inaccurate
        chk = lmi.recheck_infeasibility_certificate(data["A"], data["b"], cone, sol["y"])
        out["certificate_recheck"] = asdict(chk)
        names = [name for name, items in program.lmis.items() for _ in items]
        out["certificate_summary"] = _certificate_summary(sol["y"], cone, names)
    elif info["status_val"] in (1, 2):     # solved / solved_inaccurate
        program.problem.unpack_results({"x": sol["x"], "y": sol["y"], "s": sol["s"],
                                        "info": info}, chain, inv)
        out["lmi_recheck_max_violation"] = program.max_violation()
    out["peak_rss_bytes"] = _peak_rss_bytes()
    return out


def _certificate_summary(y, cone, names=None, top: int = 6) -> dict:
    """Where the dual ray y lives: per PSD cone its side, trace, rank (eigenvalues above
    1e-6 of the largest) and share of ||y||^2, the largest cones first."""
    lin = cone["z"] + cone["l"]
    pos = lin
    rows = []
    total = float(y @ y)
    named = names and len(names) == len(cone["s"])
    for k, side in enumerate(cone["s"]):
        e = lmi.psd_cone_entries(side)
        Z = lmi.unvec_scs_psd(y[pos:pos + e], side)
        w = np.linalg.eigvalsh(Z)
        pos += e
        share = float(np.sum(Z * Z)) / total if total > 0 else 0.0
        rows.append({"cone": k, "lmi": names[k] if named else None,
                     "side": int(side), "trace": float(np.trace(Z)),
                     "numerical_rank": int(np.sum(w > 1e-6 * max(w[-1], 1e-300))),
                     "share_of_norm2": share})
    rows.sort(key=lambda r: -r["share_of_norm2"])
    return {"n_cones": len(rows), "largest_shares": rows[:top],
            "linear_part_norm2_share": float(y[:lin] @ y[:lin]) / total if total > 0 else 0.0}
