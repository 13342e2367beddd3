"""Design pipeline on a reduced instance (2 rules, d = 0): synthesis, analysis, re-check.

The module-scoped fixture runs the whole pipeline once (about 10-20 s); the other tests
perturb its certificate and gains and check that the independent re-check fails.
"""

import numpy as np
import pytest

from qsec import certify, design
from qsec.cli.design import design_cli
from qsec.model.augmented import augmented_models
from qsec.gains import ObserverBasedDesign, load_design
from qsec.model.params import paper_setup
from qsec.design.standin import standin_conventional_design, standin_security_design
from qsec.design.filters import _filter_data
from qsec.design.results import _assemble

RULES = [10, 11]


@pytest.fixture(scope="module")
def small_setup():
    # the pipeline on a reduced instance: d = 0 and the printed operating-point box (rules 10 and
    # 11 then differ little, so a common P exists at 1.25 x the bound within 300 evaluations)
    from qsec.model.params import FuzzyParams
    return paper_setup().with_changes(attacks__actuator_coefficients=(1.0,),
                                      attacks__sensor_coefficients=(1.0,),
                                      fuzzy=FuzzyParams.printed())


@pytest.fixture(scope="module")
def result(small_setup):
    # the pipeline, not the shipped weights: the first design's faster observer keeps the
    # reduced instance's Riccati solves short
    return design.security_design(small_setup, vertices=RULES, grid=design.QUICK_GRID,
                                  max_eval=300, kalman_weights=design.PREVIOUS_OBSERVER_WEIGHTS,
                                  lqr_weights="standin",
                                  # margin 1e-9 absolute: this P's eigenvalues sit above
                                  # -1e-10 |Phi| (the shipped default), which is reported
                                  certify_options={"relative_margin": 0.0,
                                                   "target_factor": 1.25, "mismatch": None})


def test_pipeline_certifies_reduced_instance(result, small_setup):
    assert result.ok, getattr(result, "reason", "")
    d = result.design
    assert d.status == "certified" and d.attack_states and d.lag == 0
    # the cancellation of form (33): K1 = [0, -C_fa, 0]
    np.testing.assert_array_equal(d.K1[0][:, 12:16], -np.eye(4))
    loop = certify.lifted_loop(small_setup, d, vertices=RULES)
    chk = certify.check_certificate(loop, result.P, result.rho, margin=1e-9)
    assert chk.passed and chk.max_eigenvalues.max() <= -1e-9
    cert = result.report["certificate"]
    # tightness: certified rho against the rigorous (mean-system) lower bound; the target is
    # 1.25 x that bound (one step)
    assert cert["lower_bound"] <= result.rho <= 1.25 * (1 + 1e-9) * cert["lower_bound"]
    assert cert["lower_bound_kind"].startswith("rigorous")
    # the double-sum pairs (plant rule 10, observer rule 11 and back) are checked too
    assert cert["pairs"]["count"] == 2
    # a perturbation radius that the eigenvalue re-check confirms
    r = cert["perturbation"]["radius"]
    assert r > 0
    P = result.P + 0.9 * r * np.eye(result.P.shape[0])
    assert certify.check_certificate(loop, P, result.rho).passed


def test_perturbed_P_fails_the_check(result, small_setup):
    loop = certify.lifted_loop(small_setup, result.design, vertices=RULES)
    P = result.P.copy()
    N = P.shape[0]
    e = loop.slices["e"]
    P[e, e] *= 0.5                       # shrink the estimation-error block
    assert not certify.check_certificate(loop, P, result.rho).passed
    assert not certify.check_certificate(loop, result.P, 0.5 * result.rho).passed
    assert not certify.check_certificate(loop, -np.eye(N), result.rho).passed


def test_perturbed_gains_fail_the_check(result, small_setup):
    d = result.design
    L = d.L[0].copy()
    L *= 0.3
    bad = ObserverBasedDesign(name="bad", K1=d.K1, K2=d.K2, L=L, attack_states=True, lag=0)
    loop = certify.lifted_loop(small_setup, bad, vertices=RULES)
    assert not certify.check_certificate(loop, result.P, result.rho).passed
    K2 = d.K2[0].copy()
    K2[:, :12] *= 3.0
    bad = ObserverBasedDesign(name="bad", K1=d.K1, K2=K2, L=d.L, attack_states=True, lag=0)
    loop = certify.lifted_loop(small_setup, bad, vertices=RULES)
    assert not certify.check_certificate(loop, result.P, result.rho).passed


@pytest.mark.parametrize("make", [standin_security_design, standin_conventional_design])
def test_lifted_loop_matches_direct_simulation(make):
    # plant on rule i, observer (32) on rule j (i = j: the vertices; i != j: the double-sum
    # pairs of the certificate); the reference is a direct simulation in the original
    # coordinates (hand-derived loop)
    setup = paper_setup()
    d = make(setup)
    models = augmented_models(setup, attack_states=d.attack_states)
    pairs = [(0, 0), (31, 31), (0, 31), (31, 0), (5, 26)]
    loop = certify.lifted_loop(setup, d, models, vertices=[i for i, _ in pairs],
                               observer_rules=[j for _, j in pairs])
    assert not np.allclose(loop.A[2], loop.A[0])      # the mismatch term is really there
    rng = np.random.default_rng(2)
    T = 200
    w = 0.1 * rng.standard_normal((T, 35))
    modes = rng.integers(0, len(loop.modes), T)
    taus = np.array([loop.modes[t] for t in modes])
    dW = np.sqrt(setup.h) * rng.standard_normal(T)
    for vi, (i, j) in enumerate(pairs):
        z1, _ = certify.simulate_lifted(loop, vi, w, modes, dW)
        z2 = certify.simulate_direct(setup, d, models, i, w, taus, dW, observer_rule=j)
        assert np.max(np.abs(z1 - z2)) <= 1e-11 * max(1.0, np.max(np.abs(z2)))


def test_delay_modes_sum_to_one():
    modes = certify.delay_modes(paper_setup())
    assert len(modes) == 9
    assert abs(sum(p for _, _, p in modes) - 1.0) < 1e-12
    p00 = [p for a, b, p in modes if a == 0 and b == 0][0]
    assert abs(p00 - (0.95 + 0.05 / 3) ** 2) < 1e-12


def test_bad_input_raises():
    setup = paper_setup()
    d = standin_security_design(setup)
    K1 = d.K1[0].copy()
    K1[:, 12:16] = 0.0                    # no cancellation: the level of f_a is not removed
    bad = ObserverBasedDesign(name="x", K1=K1, K2=d.K2, L=d.L, attack_states=True, lag=3)
    with pytest.raises(ValueError, match="K1"):
        certify.lifted_loop(setup, bad)
    # rule-dependent gains are certified (tests/test_pdc.py); a count that is neither 1 nor
    # one per rule is refused
    five_rules = ObserverBasedDesign(name="x", K1=np.repeat(d.K1, 5, 0),
                                     K2=np.repeat(d.K2, 5, 0), L=np.repeat(d.L, 5, 0),
                                     attack_states=True, lag=3)
    with pytest.raises(ValueError, match="common .M = 1. or one per rule"):
        certify.lifted_loop(setup, five_rules)
    with pytest.raises(ValueError, match="vertices"):
        certify.lifted_loop(setup, d, vertices=[40])
    loop = certify.lifted_loop(setup, d, vertices=[0])
    with pytest.raises(ValueError, match="P"):
        certify.check_certificate(loop, np.eye(3), 1.0)


def test_failure_is_not_a_valid_design():
    with pytest.raises(ValueError, match="failed"):
        ObserverBasedDesign(name="x", K1=np.zeros((4, 12)), K2=np.zeros((4, 12)),
                            L=np.zeros((12, 6)), attack_states=False, lag=0, status="failed")
    f = design.DesignFailure(name="x", stage="certificate", reason="test")
    assert not f.ok and not hasattr(f, "design")


def test_saved_design_roundtrip(result, small_setup, tmp_path):
    path = design.save_result(result, small_setup, tmp_path)
    d = load_design(tmp_path / result.design.name, small_setup)
    assert d.status == "certified"
    np.testing.assert_array_equal(d.L, result.design.L)
    with pytest.raises(ValueError, match="setup"):
        load_design(tmp_path / result.design.name, paper_setup())
    assert path.exists()


def test_uncertified_result_removes_a_stale_certificate(result, small_setup, tmp_path):
    # gains stored as uncertified must not keep the P of earlier, certified gains beside them
    design.save_result(result, small_setup, tmp_path)
    stale = tmp_path / f"{result.design.name}_certificate.npz"
    assert stale.exists()
    failed = design.DesignFailure(name=result.design.name, stage="certificate", reason="test",
                                  gains={"design": _assemble(
                                      small_setup, True, result.design.K2[0][:, :12],
                                      result.design.L[0], result.design.name, "test")},
                                  report={})
    design.save_result(failed, small_setup, tmp_path)
    assert not stale.exists()
    assert load_design(tmp_path / result.design.name, small_setup).status == "uncertified"


def test_hinf_filter_level_is_achieved():
    setup = paper_setup()
    m, Ac, Bc, U, V, sigma, G, D, Cz = _filter_data(setup, True)
    rho_opt = design.optimal_filter_level(Ac, G, m.C[0], D, Cz, rel_tol=1e-2)
    L, why = design.hinf_filter_gain(Ac, G, m.C[0], D, Cz, 1.5 * rho_opt)
    assert L is not None, why
    assert design.hinf_filter_gain(Ac, G, m.C[0], D, Cz, 0.9 * rho_opt)[0] is None
    # the filter's peak gain (frequency grid, a lower estimate) stays below the design level
    n = Ac.shape[0]
    Acl, Bcl = Ac - L @ m.C[0], G - L @ D
    peak = 0.0
    for om in np.concatenate([[0.0], np.logspace(-5, np.log10(np.pi), 200)]):
        T = Cz @ np.linalg.solve(np.exp(1j * om) * np.eye(n) - Acl, Bcl)
        peak = max(peak, np.linalg.norm(T, 2) ** 2)
    assert peak <= 1.5 * rho_opt * (1 + 1e-6)


def test_cli_rejects_bad_options(capsys):
    for argv in (["--lag", "-1", "--no-save"], ["--rules", "a,b", "--no-save"]):
        with pytest.raises(SystemExit) as exc:
            design_cli(argv)
        assert exc.value.code == 2


def test_architecture_lower_bound_brackets_a_filter_level():
    # the a priori filter level: the central filter exists at the upper end, not at the lower
    setup = paper_setup()
    out = design.architecture_lower_bound(setup, rules=[0])
    lo, hi = out["per_rule"][0]
    assert 0 < lo < hi <= lo * (1 + 2e-4)
    m, *_ = _filter_data(setup, True)
    from qsec.certify.lifted import _weights
    q1, _ = _weights(setup, m.n_states)
    args = (m.A[0], m.G[:, :23], m.C[0], m.D[:, :23], np.diag(np.sqrt(q1)))
    assert design.hinf_filter_gain(*args, hi)[0] is not None
    assert design.hinf_filter_gain(*args, lo)[0] is None
    assert out["lower_bound"] > setup.weights.prescribed_attenuation   # the paper's rho = 10


def test_hinf_observer_variant_certifies_reduced_instance(small_setup):
    res = design.security_design(small_setup, vertices=RULES, grid=design.QUICK_GRID,
                                 max_eval=300, observer="hinf",
                                 certify_options={"relative_margin": 0.0, "target_factor": 1.25,
                                                  "mismatch": None})
    assert res.ok and res.design.name == "ours_security_hinf"
    loop = certify.lifted_loop(small_setup, res.design, vertices=RULES)
    assert certify.check_certificate(loop, res.P, res.rho, margin=1e-9).passed


def test_observer_choice_validated(small_setup):
    with pytest.raises(ValueError, match="observer"):
        design.security_design(small_setup, vertices=RULES, observer="luenberger")
    with pytest.raises(ValueError, match="kalman_weights.torque"):
        design.security_design(small_setup, vertices=RULES, kalman_weights={"torque": 1.0})
