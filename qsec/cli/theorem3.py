"""``qsec theorem3``: Theorem 3 as printed, M = 1 (hover model), solved by SCS and re-checked."""

from __future__ import annotations

import json
import os
import time
from dataclasses import asdict

from qsec.cli.args import OneLineParser
from qsec.cli.paths import PathError, checked_output_file
from qsec.cli.setups import with_lag
from qsec.model.params import _jsonable, paper_setup
from qsec.theorem3 import (Theorem3Constants, build_theorem3_lmis, infeasibility_test,
                           paper_constants, solve_with_scs, synthetic_data, theorem3_data)

__all__ = ["main"]


def _instance(lag: int, attack_states: bool, synthetic: str | None = None):
    """Data and constants of a CLI instance (lag d: :func:`qsec.cli.setups.with_lag`)."""
    setup = paper_setup()
    if synthetic == "attack":
        return synthetic_data(plant_pole=0.2, attack_mode=1.0), Theorem3Constants(h=setup.h)
    if synthetic == "stable":
        return synthetic_data(plant_pole=0.2), Theorem3Constants(h=setup.h)
    setup = with_lag(setup, lag)
    return theorem3_data(setup, attack_states=attack_states, rules="hover"), paper_constants(setup)


def main(argv=None) -> int:
    """``qsec theorem3 [--lag 3] [--no-attack-states] [--out file.json]``.

    Builds the as-printed LMIs for M = 1 (hover model), solves them with SCS, re-checks
    the answer, prints a summary and, with ``--out``, writes a JSON record (with the
    analytic obstruction next to it).
    """
    p = OneLineParser(prog="qsec theorem3", description=main.__doc__)
    p.add_argument("--lag", type=int, default=3,
                   help="lag order d of the attack models, 0 <= d <= 3 (default 3)")
    p.add_argument("--no-attack-states", action="store_true")
    p.add_argument("--synthetic", choices=["attack", "stable"], default=None)
    p.add_argument("--out", default=None, help="write the JSON record to this new file")
    p.add_argument("--force", action="store_true",
                   help="allow --out over an existing file or inside data/")
    p.add_argument("--max-iters", type=int, default=None)
    a = p.parse_args(argv)
    setup_lag = paper_setup().lag
    if not 0 <= a.lag <= setup_lag:
        p.error(f"argument --lag: must be an integer in [0, {setup_lag}], got {a.lag}")
    if a.max_iters is not None and a.max_iters < 1:
        p.error(f"argument --max-iters: must be an integer >= 1, got {a.max_iters}")
    try:
        out = None if a.out is None else checked_output_file(a.out, "--out", a.force)
    except PathError as exc:
        p.error(str(exc))
    data, consts = _instance(a.lag, not a.no_attack_states, a.synthetic)
    t0 = time.perf_counter()
    prog = build_theorem3_lmis(data, consts)
    t_build = time.perf_counter() - t0
    settings = {} if a.max_iters is None else {"max_iters": a.max_iters}
    rec = solve_with_scs(prog, settings)
    obs = infeasibility_test(data, consts)
    rec.update({"instance": data.label, "lag": a.lag if a.synthetic is None else None,
                "attack_states": (not a.no_attack_states) if a.synthetic is None else None,
                "n_rules": data.n_rules, "lmi36_side": prog.size.lmi36_side,
                "scalar_variables": prog.size.scalar_variables,
                "estimated_memory_bytes": prog.size.memory_scs,
                "build_time_s": round(t_build, 1), "constants": asdict(consts),
                "analytic": {"infeasible": obs.infeasible, "arguments": list(obs.arguments),
                             "eigenvalue_bound": obs.eigenvalue_bound,
                             "fixed_spectral_radius": obs.fixed_spectral_radius,
                             "K_cap": obs.K_cap, "K_required": obs.K_required,
                             "L_cap": obs.L_cap, "L_required": obs.L_required},
                "omp_num_threads": os.environ.get("OMP_NUM_THREADS")})
    if out is not None:
        with open(out, "w") as fh:
            json.dump(_jsonable(rec, nonfinite="null"), fh, indent=1, allow_nan=False)
    print(json.dumps({k: rec[k] for k in ("instance", "status", "iterations", "solve_time_s",
                                          "peak_rss_bytes")}))
    return 0

