"""Floating-point proofs of the certificate (qsec.certify.verify_certificate) and the
membership-mismatch vertices (qsec.certify.BlendedLoops, mismatch_grade_vertices).

Reference values: hand-built matrices with known eigenvalues; the lifted loop of
:func:`qsec.certify.lifted_loop` at pure rule pairs; an extended-precision (numpy
longdouble) assembly of the vertex matrix.
"""

import numpy as np
import pytest

from qsec import certify
from qsec.model import fuzzy
from qsec.gains import load_design
from qsec.model.params import paper_setup


def test_verified_positive_definite_on_known_spectra():
    rng = np.random.default_rng(0)
    Q, _ = np.linalg.qr(rng.standard_normal((40, 40)))
    lam = np.linspace(1e-3, 1.0, 40)
    A = (Q * lam) @ Q.T
    A = 0.5 * (A + A.T)
    assert certify.verified_positive_definite(A)
    # a radius beyond the smallest eigenvalue cannot be proven
    assert not certify.verified_positive_definite(A, radius=2e-3)
    lam[0] = -1e-8                                    # one negative eigenvalue
    B = (Q * lam) @ Q.T
    assert not certify.verified_positive_definite(0.5 * (B + B.T))
    # badly scaled but positive definite: exact power-of-two scaling makes it provable
    D = np.diag(10.0 ** np.linspace(-8, 4, 40))
    C = D @ A @ D
    assert certify.verified_positive_definite(0.5 * (C + C.T))
    with pytest.raises(ValueError, match="symmetric"):
        certify.verified_positive_definite(np.triu(A))


@pytest.fixture(scope="module")
def conventional():
    setup = paper_setup()
    d = load_design("data/gains/conventional.npz", setup)
    c = np.load("data/gains/conventional_certificate.npz")
    return setup, d, c["P"], float(c["rho"])


def test_assembly_error_bound_covers_extended_precision(conventional):
    setup, d, P, rho = conventional
    loop = certify.lifted_loop(setup, d, vertices=[10])
    Phi = certify.vertex_matrix(loop, 0, P, rho)
    ld = np.longdouble
    Pl = P.astype(ld)
    Pl = (Pl + Pl.T) / 2
    ref = np.zeros(Phi.shape, dtype=ld)
    N = loop.n_states
    for t, p in enumerate(loop.probabilities):
        AB = np.hstack([loop.A[0, t], loop.B[0, t]]).astype(ld)
        ref += ld(p) * (AB.T @ Pl @ AB)
    Wl, Cl = loop.W.astype(ld), loop.Cz.astype(ld)
    ref[:N, :N] += ld(loop.h) * (Wl.T @ Pl @ Wl) + Cl.T @ Cl - Pl
    ref[N:, N:] -= ld(rho) * np.eye(loop.n_inputs, dtype=ld)
    err = np.abs(Phi.astype(ld) - ref).astype(float)
    E = certify.assembly_error_bound(loop, 0, P, rho)
    assert np.all(err <= E)
    assert err.max() > 0                              # the bound is not vacuous
    assert not np.all(err <= 1e-3 * E)                # and not off by orders of magnitude


def test_verified_certificate_of_the_stored_conventional_design(conventional):
    setup, d, P, rho = conventional
    loop = certify.lifted_loop(setup, d)
    chk = certify.verify_certificate(loop, P, rho, relative_margin=1e-10)
    assert chk.passed and chk.P_verified
    assert np.all(chk.equilibrated_relative < -1e-10)
    assert np.all(chk.error_bound_relative < 1e-9)
    # halving rho or shrinking P's error block must break the proof
    assert not certify.verify_certificate(loop, P, 0.5 * rho).passed
    P2 = P.copy()
    e = loop.slices["e"]
    P2[e, e] *= 0.5
    assert not certify.verify_certificate(loop, P2, rho).passed
    with pytest.raises(ValueError, match="rho"):
        certify.verify_certificate(loop, P, -1.0)


def test_blended_loops_equal_the_lifted_loop_at_rule_pairs(conventional):
    setup, d, _, _ = conventional
    bl = certify.BlendedLoops(setup, d)
    assert bl.relevant == [1, 2, 3, 4]               # z2 enters only the linear drag
    rt = fuzzy.rule_table()
    pairs = [(3, 17), (10, 0), (31, 5), (12, 12)]
    L, dA, dB = bl.loop(rt[[i for i, _ in pairs]], rt[[j for _, j in pairs]])
    ref = certify.lifted_loop(setup, d, vertices=[i for i, _ in pairs],
                              observer_rules=[j for _, j in pairs])
    assert np.all(np.abs(L.A - ref.A) <= dA) and np.all(np.abs(L.B - ref.B) <= dB)
    assert np.abs(L.A - ref.A).max() < 1e-12


def test_mismatch_vertices_enclose_the_flown_blends(conventional):
    # every blend with |g - g_hat| <= delta is a convex combination of the vertex blends:
    # a random linear functional never exceeds its maximum over the vertices
    setup, d, _, _ = conventional
    bl = certify.BlendedLoops(setup, d)
    delta = np.array([0.0, 0.1, 0.2, 0.1, 0.3])
    g, gh = certify.mismatch_grade_vertices(delta, bl.relevant)
    assert g.shape == (6 ** 4, 5)
    assert np.all(np.abs(g - gh) <= delta + 1e-15)
    Lv, _, _ = bl.loop(g, gh)
    rng = np.random.default_rng(1)
    a = rng.uniform(0, 1, (200, 5))
    b = np.clip(a + rng.uniform(-1, 1, (200, 5)) * delta, 0, 1)
    Lr, _, _ = bl.loop(a, b)
    for _ in range(20):
        c = rng.standard_normal(Lv.A.shape[1:])
        fv = np.einsum("vtij,tij->v", Lv.A, c)
        fr = np.einsum("vtij,tij->v", Lr.A, c)
        assert fr.max() <= fv.max() + 1e-9 * np.abs(fv).max()
    # a mismatch beyond delta is not enclosed for some functional
    b_out = np.clip(a + 3 * delta, 0, 1)
    Lo, _, _ = bl.loop(a, b_out)
    worst = max(np.einsum("vtij,tij->v", Lo.A, c).max() - np.einsum("vtij,tij->v", Lv.A, c).max()
                for c in (rng.standard_normal(Lv.A.shape[1:]) for _ in range(20)))
    assert worst > 0
    with pytest.raises(ValueError, match="delta"):
        certify.mismatch_grade_vertices([0.1] * 4, bl.relevant)


def test_congruence_makes_the_proof_about_the_same_inequality(conventional):
    setup, d, P, rho = conventional
    loop = certify.lifted_loop(setup, d, vertices=[0, 31])
    ev, Q = np.linalg.eigh(P)
    T = (Q / np.sqrt(ev)) @ Q.T                       # P^{-1/2}
    chk = certify.verify_certificate(loop, P, rho, congruence=T)
    assert chk.passed
    # in these coordinates the margin relative to the norm is far larger than on the diagonal
    plain = certify.verify_certificate(loop, P, rho)
    assert chk.worst_relative() < plain.worst_relative()
    # a singular congruence proves nothing
    Ts = T.copy()
    Ts[:, 0] = 0.0
    assert not certify.verify_certificate(loop, P, rho, congruence=Ts).passed
    assert not certify.verify_certificate(loop, P, 0.5 * rho, congruence=T).passed


@pytest.mark.slow
def test_design_tables_run_and_round_trip(tmp_path):
    # a short run of the generator of data/design (100 runs x 6000 steps in `qsec design`):
    # it must produce every table the manifest lists and load back through its digests.
    # Slow (about 2 min even at 2 runs x 300 steps: the every-gain bound and the frozen
    # stability table are computed in full), so deselected by default: `pytest -m slow`
    from qsec.report import ablation
    setup = paper_setup()
    tables = ablation.design_tables(setup, runs=2, steps=300)
    for name in ablation.DESIGN_TABLES:
        assert len(tables[name]) > 0
    sc = tables["scorecard"].set_index("design")
    assert "grade_mismatch_within_after_10s" not in sc.columns   # 300 steps end at 3 s
    assert 0.0 <= sc.loc["ours_security", "grade_mismatch_within_after_1s"] <= 1.0
    ablation.save_design_tables(tables, setup, tmp_path)
    back = ablation.load_design_tables(setup, tmp_path)
    assert list(back["scorecard"].columns) == list(sc.reset_index().columns)


def test_verify_blends_agrees_with_the_rules_it_blends(conventional):
    # at zero mismatch the blended vertices are the rules themselves: the chunked,
    # extended-precision check of the blends and the plain check of the rules agree, and a
    # mismatch the conventional P was not built for is not proven (stored: 240 pairs fail)
    setup, d, P, rho = conventional
    bl = certify.BlendedLoops(setup, d)
    g, gh = certify.mismatch_grade_vertices([0.0] * 5, bl.relevant)
    assert g.shape == (16, 5)
    vb = certify.verify_blends(bl, g, gh, P, rho, chunk=5)
    rt = fuzzy.rule_table()
    rules = [int(np.flatnonzero((rt == r).all(axis=1))[0]) for r in g.astype(int)]
    vr = certify.verify_certificate(certify.lifted_loop(setup, d, vertices=rules), P, rho,
                                    congruence="P", precision="extended")
    assert vb.passed and vr.passed
    np.testing.assert_allclose(vb.equilibrated_relative, vr.equilibrated_relative, rtol=1e-6)
    g1, gh1 = certify.mismatch_grade_vertices([1.0] * 5, bl.relevant)
    assert not certify.verify_blends(bl, g1[:40], gh1[:40], P, rho, precision="double").passed
