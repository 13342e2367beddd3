"""The plant/observer membership mismatch of ``ours_lmi`` (issue 14, item 3): the bound is
measured along flights (``flown_grade_mismatch``), the stored certificate's mismatch record
is what a re-check of the stored P at those vertices gives, and a wrong delta is noticed."""

import json
import pathlib

import numpy as np
import pytest

import qsec
from qsec import certify
from qsec.design import lmi_security_design
from qsec.design.weights import LMI_GRADE_MISMATCH
from qsec.gains import load_certificate, load_design
from qsec.model import fuzzy
from qsec.report.ablation import flown_grade_mismatch
from qsec.report.scorecard import grade_mismatch

ROOT = pathlib.Path(__file__).resolve().parents[1]
STEM = ROOT / "data" / "gains" / "ours_lmi"


@pytest.fixture(scope="module")
def stored():
    """The stored ours_lmi design, its (P, rho), its mismatch record and its blended loops."""
    setup = qsec.paper_setup()
    d = load_design(STEM, setup)
    P, rho = load_certificate(STEM)
    record = d.info["certificate"].get("mismatch")
    return d, P, rho, record, certify.BlendedLoops(setup, d)


def test_manifest_names_the_checked_delta(stored):
    d, _, rho, record, _ = stored
    manifest = json.loads(STEM.with_suffix(".json").read_text())
    assert record is not None, "ours_lmi: no mismatch record (qsec design --lmi --force)"
    assert record["delta"] == list(LMI_GRADE_MISMATCH)
    assert manifest["certificate"]["mismatch_delta"] == record["delta"]
    assert manifest["certificate"]["mismatch_covered"] is bool(record["passed"])
    assert record["vertices"] == 6 ** 4 and record["relevant"] == list(fuzzy.PREMISE_NAMES[1:])
    assert d.info["certificate"]["rho"] == rho


@pytest.fixture(scope="module")
def sample(stored):
    """The record's vertices: the 16 without mismatch and 40 others (seeded), re-checked in
    double precision at the stored P and rho (a few seconds; all 1296 take about 15 s)."""
    d, P, rho, record, blend = stored
    g, gh = certify.mismatch_grade_vertices(record["delta"], blend.relevant)
    same = np.flatnonzero(np.all(g == gh, axis=1))
    others = np.random.default_rng(0).choice(np.setdiff1d(np.arange(g.shape[0]), same), 40,
                                             replace=False)
    idx = np.concatenate([same, others])
    chk = certify.verify_blends(blend, g[idx], gh[idx], P, rho,
                                d.info["certificate"]["relative_margin"], precision="double")
    return g[idx], gh[idx], same.size, chk


def test_record_agrees_with_a_recheck(stored, sample):
    # the record: 16 of 1296 proven, the 16 without mismatch; the re-check: those 16 proven,
    # every sampled vertex with mismatch not (mutations: the blend on the plant's grades for
    # both, i.e. no mismatch at all, proves them all)
    _, _, _, record, _ = stored
    g, gh, n_same, chk = sample
    assert not record["passed"] and record["proven_vertices"] == n_same == 16
    assert chk.verified[:n_same].all() and not chk.verified[n_same:].any()
    assert record["worst_equilibrated_relative"] >= chk.equilibrated_relative.max() > 0.1


def test_worst_unproven_vertex_is_not_proven_in_extended_precision(stored, sample):
    # the record's failure is not a rounding artefact of the double-precision check
    _, P, rho, _, blend = stored
    g, gh, _, chk = sample
    worst = [int(np.argmax(chk.equilibrated_relative))]
    ext = certify.verify_blends(blend, g[worst], gh[worst], P, rho, precision="extended")
    assert not ext.passed and ext.equilibrated_relative[0] > 0.1


def test_grade_mismatch_whole_flight_includes_the_initial_sample():
    setup = qsec.paper_setup()
    t = np.arange(4) * 1.0
    x = np.zeros((1, 4, 12))
    xhat = np.zeros((1, 4, 12))
    xhat[0, 0, fuzzy.PREMISE_INDICES[1]] = 1.0          # phi estimate off at t = 0 only
    gm = grade_mismatch(setup, x, xhat, t, delta=LMI_GRADE_MISMATCH, after=(0.0,),
                        whole_flight=True)
    assert gm["after_0s"]["max"]["phi"] == 0.0 and gm["after_0s"]["within"] == 1.0
    assert gm["whole_flight"]["max"]["phi"] == 0.5 and gm["whole_flight"]["within"] == 0.75


def test_flown_grade_mismatch_short_flight():
    setup = qsec.paper_setup()
    d = load_design(STEM, setup)
    gm = flown_grade_mismatch(setup, d, runs=2, steps=300, delta=LMI_GRADE_MISMATCH,
                              after=(1.0,))
    assert gm["runs"] == 2 and gm["diverged"] == 0
    for q in fuzzy.PREMISE_NAMES:
        assert 0 <= gm["after_1s"]["max"][q] <= gm["whole_flight"]["max"][q] <= 1
    with pytest.raises(ValueError, match="runs"):
        flown_grade_mismatch(setup, d, runs=0)


@pytest.mark.parametrize("bad", [(0.1, 0.1), (1.0, 0.1, 0.1, 0.1, 1.5), "x"])
def test_bad_mismatch_is_refused_before_the_synthesis(bad):
    with pytest.raises(ValueError, match="mismatch"):
        lmi_security_design(mismatch=bad)
    with pytest.raises(ValueError, match="mismatch_rounds"):
        lmi_security_design(mismatch_rounds=0)
