"""The bracket of each certificate (issue 14, item 6): continuation toward the lower bound.

References: the rigorous lower bound of a loop (the H-infinity norm of its delay-mean system,
:func:`qsec.certify.mean_system_hinf`) cannot be beaten by any P, so a level below it must never
be reported as proven; every proven level is re-proven here by
:func:`qsec.certify.verify_certificate`, independently of the continuation's own record.
"""

import numpy as np
import pytest

from qsec import certify
from qsec.gains import load_certificate, load_design
from qsec.model.params import paper_setup
from qsec.report.brackets import BRACKET_TABLE, load_brackets, regenerate_brackets


def _prove(loop, P, rho):
    return certify.verify_certificate(loop, P, rho, congruence="P", precision="extended")


@pytest.fixture(scope="module")
def conventional():
    """The shipped conventional design at rules 8 (bound 0.735) and 1 (0.8025, the largest)."""
    s = paper_setup()
    d = load_design("data/gains/conventional", s)
    P, rho = load_certificate("data/gains/conventional")
    loop = certify.lifted_loop(s, d, vertices=[8, 1])
    lb = max(certify.mean_system_hinf(loop, v, 60)[0] for v in range(loop.n_vertices))
    return s, d, loop, P, rho, lb


def test_stored_best_P_is_proven_again(conventional):
    s, d, loop, _, shipped, _ = conventional
    table, manifest, Ps = load_brackets(BRACKET_TABLE)
    row = table.set_index("design").loc["conventional"]
    P, rho = Ps["conventional"]
    assert rho == row.best_proven_rho <= shipped == row.shipped_rho
    assert row.lower_bound <= rho and row.proven_all_vertices
    assert _prove(loop, P, rho).passed                       # 2 of the 16 distinct rules
    assert not _prove(loop, P, 0.99 * row.lower_bound).passed
    assert set(manifest["designs"]) == set(table.design) == set(Ps)


def test_continuation_lowers_the_level_and_never_proves_below_the_bound(conventional):
    _, _, loop, P0, rho0, lb = conventional
    # the level approached is half the rigorous bound: the levels below lb are impossible
    res = certify.continuation_common_P(loop, P0, rho0, 0.5 * lb, max_eval=80,
                                        budget_evaluations=160, budget_seconds=1e6)
    assert lb <= res["rho"] < rho0
    assert _prove(loop, res["P"], res["rho"]).passed
    assert res["lowest_unproven_rho"] < lb                   # tried, and not proven
    assert res["first_unproven_rho"] < res["rho"]
    for h in res["history"]:
        assert h["proven_rho"] is None or h["proven_rho"] >= lb
        assert not (h["proven"] and h["rho"] < lb)
    # L-BFGS may take one evaluation beyond its cap per level
    assert res["evaluations"] <= 160 + len(res["history"])


def test_continuation_is_judged_by_the_proof_not_the_search(conventional):
    _, _, loop, P0, rho0, lb = conventional
    # searched at rule 8 only (bound 0.735), judged at rules 8 and 1: the search's own
    # success below rule 1's bound must not count
    res = certify.continuation_common_P(certify.select_vertices(loop, [0]), P0, rho0, 0.5 * lb,
                                        judge=loop, max_eval=80, budget_evaluations=80,
                                        budget_seconds=1e6)
    assert res["rho"] >= lb
    assert _prove(loop, res["P"], res["rho"]).passed


def test_bad_inputs_are_named(conventional, tmp_path):
    _, _, loop, P0, rho0, lb = conventional
    with pytest.raises(ValueError, match="rho0"):
        certify.continuation_common_P(loop, P0, 0.9 * lb, lb)
    with pytest.raises(ValueError, match="P0"):
        certify.continuation_common_P(loop, np.eye(loop.n_states), rho0, lb)
    with pytest.raises(ValueError, match="shrink"):
        certify.continuation_common_P(loop, P0, rho0, lb, shrink=1.0)
    out = tmp_path / "b.csv"
    out.write_text("stored\n")
    with pytest.raises(ValueError, match="force"):
        regenerate_brackets(out)
    assert out.read_text() == "stored\n"


def test_table_arrays_round_trip_and_tamper_check(tmp_path):
    # the storage the brackets and channel certificates share (qsec.report.sweeps)
    import pandas as pd
    from qsec.report.sweeps import load_table_arrays, save_table_arrays
    path = tmp_path / "t.csv"
    P = np.arange(6.0).reshape(2, 3)
    save_table_arrays(pd.DataFrame({"a": [1.5]}), path, {"note": "x"}, {"P_d": P})
    table, manifest, arrays = load_table_arrays(path)
    assert table.a.tolist() == [1.5] and manifest["note"] == "x"
    assert np.array_equal(arrays["P_d"], P)
    np.savez(path.with_suffix(".npz"), P_d=2 * P)
    with pytest.raises(ValueError, match="npz_sha256"):
        load_table_arrays(path)


def test_update_keeps_the_other_rows_and_checks_the_budget(tmp_path, monkeypatch):
    # --update recomputes the named row only (the continuation replaced by a stub that returns
    # a marked copy of the stored row) and writes back the other rows, P's and histories as
    # stored; another budget, or a design not stored, is refused
    import shutil
    from qsec.report import brackets
    stored, manifest, Ps = load_brackets(BRACKET_TABLE)
    for suffix in (".csv", ".json", ".npz"):
        shutil.copy(BRACKET_TABLE.with_suffix(suffix), tmp_path)
    out = tmp_path / BRACKET_TABLE.name
    row = stored.set_index("design").loc["ours_lmi"].to_dict()

    def stub(setup, name, gains_dir, budget_seconds, max_eval, progress):
        return dict(row, design=name, seconds=-1.0), 2 * Ps[name][0], [{"stub": True}]

    monkeypatch.setattr(brackets, "design_bracket", stub)
    budget = dict(budget_seconds=manifest["budget_seconds"], max_eval=manifest["max_eval_per_level"])
    with pytest.raises(ValueError, match="update: budget"):
        regenerate_brackets(out, force=True, designs=["ours_lmi"], update=True,
                            budget_seconds=manifest["budget_seconds"] + 1)
    with pytest.raises(ValueError, match="designs: .*ours_typo"):
        regenerate_brackets(out, force=True, designs=["ours_typo"], update=True, **budget)
    regenerate_brackets(out, force=True, designs=["ours_lmi"], update=True, **budget)
    table, again, Ps2 = load_brackets(out)
    assert list(table.design) == list(stored.design)
    kept = table.design != "ours_lmi"
    assert table[kept].equals(stored[kept]) and table.seconds[~kept].tolist() == [-1.0]
    assert all(again["histories"][d] == manifest["histories"][d] for d in table.design[kept])
    assert again["histories"]["ours_lmi"] == [{"stub": True}]
    assert np.array_equal(Ps2["ours_lmi"][0], 2 * Ps["ours_lmi"][0])
    assert all(np.array_equal(Ps[d][0], Ps2[d][0]) for d in table.design[kept])
    assert again["certificate_sha256"]["conventional"] == manifest["certificate_sha256"]["conventional"]
    with pytest.raises(ValueError, match="update: .* does not exist"):
        regenerate_brackets(tmp_path / "none.csv", designs=["ours_lmi"], update=True)


def test_rows_name_the_certificate_they_were_continued_from():
    # a regenerated certificate makes its bracket row stale: the row's recorded certificate
    # sha256 must be the stored one (rows made before the field was recorded carry None)
    import json
    from pathlib import Path
    _, manifest, _ = load_brackets(BRACKET_TABLE)
    recorded = {d: s for d, s in manifest["certificate_sha256"].items() if s is not None}
    assert "ours_lmi" in recorded                   # its row was continued at this field's birth
    for name, sha in recorded.items():
        gains = json.loads((Path("data/gains") / f"{name}.json").read_text())
        assert gains["certificate_sha256"] == sha, f"{name}: bracket row is stale"
        assert gains["npz_sha256"] == manifest["design_npz_sha256"][name]
