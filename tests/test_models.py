"""Plant, attack models, reference, T-S and augmented models against hand-derived values."""

import numpy as np
import pytest

from qsec.model import attacks, augmented, fuzzy, quadrotor, reference
from qsec.model.params import paper_setup


@pytest.fixture(scope="module")
def setup():
    return paper_setup()


def test_hover_equilibrium(setup):
    # f(X) + g(X) U0 = 0 at level attitude with U0 = [m g, 0, 0, 0] (eq. (1))
    q = setup.quadrotor
    x = np.zeros(12)
    x[[0, 2, 4, 10]] = [3.0, -2.0, 7.0, 0.7]       # positions and yaw do not matter
    acc = quadrotor.drift(x, q) + quadrotor.input_matrix(x, q) @ quadrotor.hover_input(q)
    assert np.allclose(acc, 0.0, atol=1e-14)


def test_free_fall(setup):
    # no thrust: z'' = -g - d_z/m z' (eq. (1)); one Euler step from rest (eq. (3))
    q = setup.quadrotor
    x = np.zeros(12)
    x1 = quadrotor.euler_maruyama_step(x, np.zeros(4), 0.0, 0.0, q, 0.01)
    assert x1[5] == pytest.approx(-9.8 * 0.01)
    assert np.count_nonzero(x1) == 1


def test_thrust_direction_at_yaw_pi_over_2(setup):
    # at psi = pi/2: x'' = F/m sin(phi), y'' = F/m cos(phi) sin(theta) (hand-computed from g(X))
    q = setup.quadrotor
    x = np.zeros(12)
    x[6], x[10] = 0.1, np.pi / 2
    g = quadrotor.input_matrix(x, q)
    assert g[1, 0] == pytest.approx(np.sin(0.1) / 2.0)
    assert g[3, 0] == pytest.approx(0.0, abs=1e-15)


def test_batched_plant_matches_single(setup):
    rng = np.random.default_rng(0)
    q = setup.quadrotor
    x = rng.normal(size=(3, 4, 12))
    u = rng.normal(size=(3, 4, 4))
    single = np.array([[quadrotor.drift(x[a, b], q) + quadrotor.input_matrix(x[a, b], q) @ u[a, b]
                        for b in range(4)] for a in range(3)])
    assert np.allclose(quadrotor.drift(x, q) + quadrotor.input_effect(x, u, q), single)
    assert np.allclose(np.einsum("...ij,...j->...i", quadrotor.input_matrix(x, q), u),
                       quadrotor.input_effect(x, u, q))


def test_smoothed_attack_model_shift_structure(setup):
    # eq. (8) with the first row ending in a_d I: hand-built for n = 2, d = 2
    m = attacks.smoothed_attack_model([0.7, 0.2, 0.1], 2)
    I, Z = np.eye(2), np.zeros((2, 2))
    expected = np.block([[0.7 * I, 0.2 * I, 0.1 * I], [I, Z, Z], [Z, I, Z]])
    assert np.array_equal(m.A, expected)
    assert np.array_equal(m.M, np.vstack([I, Z, Z]))
    assert np.array_equal(m.C, np.hstack([I, Z, Z]))
    # coefficients summing to 1 give an eigenvalue exactly 1 (Theorem 2 discussion)
    fa = attacks.actuator_attack_model(setup.attacks)
    assert np.min(np.abs(np.linalg.eigvals(fa.A) - 1.0)) < 1e-9


def test_smoothed_model_propagates_lags(setup):
    # F(k+1) = A F(k) + M delta(k) reproduces the stacked signal exactly (eqs. (7), (9))
    rng = np.random.default_rng(2)
    coef = setup.attacks.actuator_coefficients
    f = rng.normal(size=(50, 4))
    F = attacks.stack_lags(f, 3)
    delta = attacks.extrapolation_error(f, coef)
    m = attacks.smoothed_attack_model(coef, 4)
    for k in range(49):
        assert np.allclose(F[k + 1], m.A @ F[k] + m.M @ delta[k])


def test_attack_signals_section_v(setup):
    h = setup.h
    f1 = attacks.thrust_attack(6000, h, setup.attacks)
    assert f1[1300] == 0.0 and f1[1301] == 15.0 and f1[1800] == 15.0 and f1[1801] == 0.0
    assert f1[3001] == 22.5 and f1[3500] == 22.5 and f1[3501] == 0.0
    fs = attacks.sensor_attack(6000, h, setup.attacks)[:, 0]
    assert fs[1500] == pytest.approx(0.1 * np.sin(5 * 15.0) + 0.07)
    assert fs[2200] == pytest.approx(0.1 * np.sin(5 * 22.0) - 0.07)
    assert fs[4000] == pytest.approx(0.2 * np.sin(5 * 40.0))


def test_reference_attitudes_small(setup):
    # FINDINGS: |phi_d|, |theta_d| <= 0.046 rad, rates about 0.014 rad/s
    r = reference.reference_input(6000, setup)
    assert np.abs(r[:, 6]).max() == pytest.approx(np.arcsin(0.45 / np.sqrt(0.45**2 + 9.8**2)), rel=1e-6)
    assert np.abs(r[:, 8]).max() == pytest.approx(np.arctan(0.45 / 9.8), rel=1e-6)
    assert 0.013 < np.abs(r[:, 7]).max() < 0.015
    # analytic derivatives against central differences
    num = np.gradient(r[:, 6], setup.h)
    assert np.allclose(num[1:-1], r[1:-1, 7], atol=1e-6)
    num = np.gradient(r[:, 0], setup.h)
    assert np.allclose(num[1:-1], r[1:-1, 1], atol=1e-5)


def test_reference_model_stationary(setup):
    # Remark 10: constant r gives X_r -> r
    r = np.tile(np.arange(12.0), (200, 1))
    xr = reference.reference_trajectory(r, setup, xr0=np.zeros(12))
    assert np.allclose(xr[-1], np.arange(12.0))
    sys = reference.reference_model(setup)
    assert sys.dt == setup.h


def test_memberships_sum_to_one(setup):
    rng = np.random.default_rng(3)
    z = rng.normal(scale=[5.0, 0.1, 0.03, 0.1, 0.03], size=(1000, 5))
    w = fuzzy.memberships(z, setup)
    assert w.shape == (1000, 32)
    assert np.all(w >= 0) and np.allclose(w.sum(axis=1), 1.0)
    # at an operating point the rule's weight is 1
    X = fuzzy.operating_points(setup)
    W = fuzzy.memberships(fuzzy.premise_variables(X), setup)
    assert np.allclose(W, np.eye(32))


def test_local_models_equal_numerical_jacobians(setup):
    # A_i = d(f + g U0)/dX at X_i (yaw column frozen), B_i = g(X_i)
    q = setup.quadrotor
    A, B = fuzzy.local_linearizations(setup)
    X = fuzzy.operating_points(setup)
    u0 = quadrotor.hover_input(q)
    eps = 1e-6
    for i in (0, 13, 31):
        F = lambda x: quadrotor.drift(x, q) + quadrotor.input_effect(x, u0, q)  # noqa: E731
        J = np.zeros((12, 12))
        for c in range(12):
            dx = np.zeros(12)
            dx[c] = eps
            J[:, c] = (F(X[i] + dx) - F(X[i] - dx)) / (2 * eps)
        J[:, 10] = 0.0          # frozen yaw column
        assert np.allclose(A[i], J, atol=1e-8)
        assert np.allclose(B[i], quadrotor.input_matrix(X[i], q))
    # z2 enters f only through the linear drag: rules differing in z2 alone coincide
    assert len({A[i].tobytes() + B[i].tobytes() for i in range(32)}) == 16


def test_paper_linearization_lacks_tilt_coupling(setup):
    # A_i = df/dX: phi, theta do not drive x'', y'' through A (only through B_i = g(X_i))
    s = setup.with_changes(fuzzy__linearization="paper")
    A, B = fuzzy.local_linearizations(s)
    assert np.all(A[:, [1, 3], :][:, :, [6, 8]] == 0.0)
    At, _ = fuzzy.local_linearizations(setup)
    assert np.abs(At[:, [1, 3], :][:, :, [6, 8]]).max() > 9.0
    assert len({A[i].tobytes() for i in range(32)}) == 4


def test_local_models_statespace(setup):
    sys = fuzzy.local_models(setup)
    assert len(sys) == 32 and sys[0].dt == setup.h and sys[0].nstates == 12


def test_augmented_matrices_hand_built_small_case():
    # d = 1, hand-assembled (25) from the plant model and (8), (10)
    s = paper_setup().with_changes(attacks__actuator_coefficients=(0.8, 0.2),
                                   attacks__sensor_coefficients=(0.6, 0.4))
    m = augmented.augmented_models(s, rules="hover")
    A0, B0 = fuzzy.hover_linearization(s)
    h = s.h
    n = 12 + 8 + 2
    assert m.A.shape == (1, n, n)
    Afa = np.block([[0.8 * np.eye(4), 0.2 * np.eye(4)], [np.eye(4), np.zeros((4, 4))]])
    Afs = np.array([[0.6, 0.4], [1.0, 0.0]])
    Cfa = np.hstack([np.eye(4), np.zeros((4, 4))])
    Cfs = np.array([[1.0, 0.0]])
    expected = np.zeros((n, n))
    expected[:12, :12] = np.eye(12) + h * A0
    expected[:12, 12:20] = h * B0 @ Cfa
    expected[12:20, 12:20] = Afa
    expected[20:, 20:] = Afs
    assert np.allclose(m.A[0], expected)
    assert np.allclose(m.B[0], np.vstack([h * B0, np.zeros((10, 4))]))
    D = np.array([5, 5, 5, 0.5, 0.5, 0.5])[:, None]
    assert np.allclose(m.C[0], np.hstack([quadrotor.output_matrix(), np.zeros((6, 8)), D @ Cfs]))
    G = np.zeros((n, 23))
    G[:12, :12] = h * np.eye(12)
    G[12:20, 18:22] = np.vstack([np.eye(4), np.zeros((4, 4))])
    G[20:, 22] = [1.0, 0.0]
    assert np.array_equal(m.G, G)
    assert np.array_equal(m.D[:, 12:18], np.eye(6)) and np.count_nonzero(m.D) == 6
    assert m.systems()[0].dt == h


def test_augmented_dimensions_paper(setup):
    m = augmented.augmented_models(setup)
    assert m.n_states == 32 and m.n_rules == 32
    assert m.actuator_attack == slice(12, 28) and m.sensor_attack == slice(28, 32)
    c = augmented.augmented_models(setup, attack_states=False)
    assert c.n_states == 12


def test_measured_approximation_errors(setup):
    e = fuzzy.approximation_errors(setup, samples=2000)
    assert len(e.measured) == 6 and e.measured[3:] == (0.0, 0.0, 0.0)
    assert 0 < e.measured[0] < 1 and 0 < e.measured[1] < 0.01
