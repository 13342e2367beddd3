"""qsec.ts.statefbk: PDC state feedback LMIs against independent answers.

Reference values: ``control.dlqr`` (one rule); the discrete H-infinity state-feedback
Riccati equation solved by ``scipy.linalg.solve_discrete_are`` in its indefinite (game) form,
bisected over gamma (:func:`_hinf_sf_gamma`, below); closed-loop norms and Lyapunov decrease
re-computed here with numpy at seeded random grades; feasibility of the relaxations on the
three-rule example of Kim & Lee (IEEE TFS 8(5), 2000; the matrices as this file states them)
and on Tanaka & Wang's two-rule example (2001, ch. 2).
"""

import control
import numpy as np
import pytest
import scipy.linalg as sl

from qsec.ts import LmiError, TSModel
from qsec.ts.statefbk import pdc_dlqr, pdc_hinf_statefbk, pdc_stabilizing_gains


def _random_discrete(rng, n, m, dt, r=1, spread=0.0):
    Ac, Bc = rng.standard_normal((n, n)), rng.standard_normal((n, m))
    local = [control.sample_system(control.ss(Ac + spread * rng.standard_normal((n, n)),
                                              Bc + spread * rng.standard_normal((n, m)),
                                              np.eye(n), np.zeros((n, m))), dt)
             for _ in range(r)]
    if r == 1:
        return TSModel(local)
    P = int(np.log2(r))
    return TSModel(local, [f"z{k}" for k in range(P)],
                   lambda z: np.column_stack([1 - np.asarray(z), np.asarray(z)]))


def _random_weights(rng, model, count):
    P = len(model.premises)
    return [model.weights(rng.uniform(0, 1, P)) for _ in range(count)]


# ---- pdc_dlqr ------------------------------------------------------------------------------

@pytest.mark.parametrize("objective", ["trace", "inverse-trace"])
@pytest.mark.parametrize("seed, n, m, dt", [(1, 2, 1, 1.0), (2, 4, 2, 0.1), (3, 6, 3, 0.01)])
def test_one_rule_equals_dlqr(seed, n, m, dt, objective):
    rng = np.random.default_rng(seed)
    model = _random_discrete(rng, n, m, dt)
    Q = np.diag(rng.uniform(0.5, 2.0, n))
    R = np.diag(rng.uniform(0.5, 2.0, m))
    K, P, info = pdc_dlqr(model, Q, R, objective=objective)
    Kd, Pd, _ = control.dlqr(model.A[0], model.B[0], Q, R)          # reference: control.dlqr
    assert K.shape == (1, m, n) and info.ok
    assert np.linalg.norm(K[0] - Kd) <= 1e-6 * np.linalg.norm(Kd)
    assert np.linalg.norm(P - Pd) <= 1e-6 * np.linalg.norm(Pd)


@pytest.fixture(scope="module")
def four_rules():
    rng = np.random.default_rng(7)
    return _random_discrete(rng, 4, 2, 0.1, r=4, spread=0.1)


@pytest.mark.parametrize("relaxation, objective", [("tanaka-wang", "trace"), ("tuan", "trace"),
                                                    ("tanaka-wang", "inverse-trace")])
def test_blended_loop_decreases_cost_bound(four_rules, relaxation, objective):
    # at seeded random grades, A_cl^T P A_cl - P + Q + K^T R K <= 0 on the blended loop
    # u = -sum_j h_j K_j x (x+ = sum_ij h_i h_j (A_i - B_i K_j) x), checked with numpy
    m = four_rules
    Q, R = np.eye(4), np.eye(2)
    K, P, info = pdc_dlqr(m, Q, R, relaxation=relaxation, objective=objective)
    assert K.shape == (4, 2, 4)
    rng = np.random.default_rng(11)
    for h in _random_weights(rng, m, 300):
        Kh = np.tensordot(h, K, axes=1)
        Acl = np.tensordot(h, m.A, axes=1) - np.tensordot(h, m.B, axes=1) @ Kh
        F = Acl.T @ P @ Acl - P + Q + Kh.T @ R @ Kh
        assert np.linalg.eigvalsh(F)[-1] <= 1e-7 * np.linalg.norm(P, 2)


def test_gains_do_not_depend_on_coordinates(four_rules):
    # the same problem in state coordinates x = S x': K' = K S, P' = S^T P S (objective pinned)
    m = four_rules
    rng = np.random.default_rng(5)
    S = rng.standard_normal((4, 4)) + 3 * np.eye(4)
    Si = np.linalg.inv(S)
    m2 = TSModel([control.ss(Si @ m.A[i] @ S, Si @ m.B[i], m.C[i] @ S, m.D[i], m.dt)
                  for i in range(4)], m.premises, m.grades)
    K, P, _ = pdc_dlqr(m, np.eye(4), np.eye(2))
    K2, P2, _ = pdc_dlqr(m2, S.T @ S, np.eye(2))
    assert np.abs(K2 - K @ S).max() <= 1e-5 * np.abs(K2).max()
    assert np.abs(P2 - S.T @ P @ S).max() <= 1e-6 * np.abs(P2).max()


def test_common_gain_shape_and_bound(four_rules):
    K, P, info = pdc_dlqr(four_rules, np.eye(4), np.eye(2), common=True)
    Kp, Pp, _ = pdc_dlqr(four_rules, np.eye(4), np.eye(2))
    assert K.shape == (1, 2, 4) and "common-gain" in info.problem
    assert np.trace(P) >= np.trace(Pp) * (1 - 1e-7)     # one gain cannot do better than PDC


def test_unstabilizable_pair_raises_lmi_error():
    m = TSModel([control.ss([[1.2]], [[0.0]], [[1.0]], [[0.0]], 1.0)])
    with pytest.raises(LmiError, match="guaranteed-cost LMI") as err:
        pdc_dlqr(m, [[1.0]], [[1.0]])
    assert err.value.info is not None and not err.value.info.ok


@pytest.mark.parametrize("kwargs, match", [
    (dict(Q=[[-1.0, 0], [0, 1]]), "Q: must be positive semidefinite"),
    (dict(Q=[[1.0, 2.0], [0.0, 1.0]]), "Q: must be symmetric"),
    (dict(Q=np.eye(3)), r"Q: must have shape \(2, 2\)"),
    (dict(Q=[[np.inf, 0], [0, 1]]), "Q: must be finite"),
    (dict(R=[[0.0]]), "R: must be positive definite"),
    (dict(relaxation="sos"), "relaxation: one of"),
    (dict(objective="det"), "objective: 'trace' or 'inverse-trace'"),
    (dict(scaling=-np.eye(2)), "scaling: must be positive definite"),
])
def test_pdc_dlqr_bad_input(kwargs, match):
    m = TSModel([control.ss(np.eye(2), [[0.0], [1.0]], np.eye(2), np.zeros((2, 1)), 0.1)])
    args = dict(Q=np.eye(2), R=[[1.0]])
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        pdc_dlqr(m, **args)


def test_continuous_model_refused_by_discrete_designs():
    m = TSModel([control.ss([[1.0]], [[1.0]], [[1.0]], [[0.0]])])
    with pytest.raises(ValueError, match=r"model: .*use model.sample\(dt\)"):
        pdc_dlqr(m, [[1.0]], [[1.0]])
    with pytest.raises(ValueError, match=r"model: .*use model.sample\(dt\)"):
        pdc_hinf_statefbk(m, [[1.0]], [[1.0]])
    with pytest.raises(ValueError, match="model: must be a qsec.ts.TSModel"):
        pdc_dlqr(m[0], [[1.0]], [[1.0]])


# ---- H-infinity ------------------------------------------------------------------------

def _hinf_sf_feasible(A, B1, B2, C1, D12, gamma):
    """Riccati existence test of the discrete H-inf state-feedback problem (D11 = 0).

    The game x+ = A x + B1 w + B2 u, cost sum |C1 x + D12 u|^2 - gamma^2 |w|^2, has value
    x^T X x with X the stabilizing solution of the DARE with R = diag(-gamma^2 I, D12^T D12),
    S = [0, C1^T D12] (``scipy.linalg.solve_discrete_are`` on the indefinite form), and a
    state feedback achieves gamma iff X >= 0 and gamma^2 I - B1^T X B1 > 0 (the maximizing w
    exists; the min-max of a convex-concave quadratic does not depend on the order, so u,
    chosen before w, reaches the same value).
    """
    n, nw = A.shape[0], B1.shape[1]
    try:
        X = sl.solve_discrete_are(A, np.hstack([B1, B2]), C1.T @ C1,
                                  sl.block_diag(-gamma**2 * np.eye(nw), D12.T @ D12),
                                  s=np.hstack([np.zeros((n, nw)), C1.T @ D12]))
    except (np.linalg.LinAlgError, ValueError):
        return False
    X = 0.5 * (X + X.T)
    return bool(np.all(np.isfinite(X)) and np.linalg.eigvalsh(X)[0] >= -1e-9 * np.abs(X).max()
                and np.linalg.eigvalsh(gamma**2 * np.eye(nw) - B1.T @ X @ B1)[0] > 0)


def _hinf_sf_gamma(A, B1, B2, C1, D12):
    lo, hi = 1e-6, 1e6
    while hi / lo > 1 + 1e-10:          # bisection on the Riccati existence test
        mid = np.sqrt(lo * hi)
        lo, hi = (lo, mid) if _hinf_sf_feasible(A, B1, B2, C1, D12, mid) else (mid, hi)
    return hi


def _hinf_norm_grid(A, B, C, D, points=4001):
    """Lower bound of a discrete system's H-inf norm: largest singular value on a grid."""
    n = A.shape[0]
    return max(np.linalg.svd(C @ np.linalg.solve(np.exp(1j * w) * np.eye(n) - A, B) + D,
                             compute_uv=False)[0] for w in np.linspace(0, np.pi, points))


def test_hinf_riccati_helper_on_a_scalar_case():
    # hand-computed: x+ = 0.5 x + w + u, z = (x, u): gamma* = sqrt(1.25)
    g = _hinf_sf_gamma(np.array([[0.5]]), np.eye(1), np.eye(1), np.array([[1.0], [0.0]]),
                       np.array([[0.0], [1.0]]))
    assert g == pytest.approx(np.sqrt(1.25), rel=1e-8)


@pytest.mark.parametrize("seed, n, m, nw", [(3, 2, 1, 1), (4, 3, 2, 2), (5, 5, 2, 1)])
def test_hinf_one_rule_equals_riccati(seed, n, m, nw):
    rng = np.random.default_rng(seed)
    A, B2, B1 = (rng.standard_normal(s) for s in ((n, n), (n, m), (n, nw)))
    C1 = np.vstack([np.eye(n), np.zeros((m, n))])
    D12 = np.vstack([np.zeros((n, m)), np.eye(m)])
    model = TSModel([control.ss(A, B2, np.eye(n), np.zeros((n, m)), 1.0)])
    K, gamma, info = pdc_hinf_statefbk(model, B1, C1, D12)
    ref = _hinf_sf_gamma(A, B1, B2, C1, D12)
    assert abs(gamma - ref) <= 1e-6 * ref
    achieved = _hinf_norm_grid(A - B2 @ K[0], B1, C1 - D12 @ K[0], np.zeros((n + m, nw)))
    assert achieved <= gamma * (1 + 1e-6)


def test_hinf_blended_loops_meet_gamma(four_rules):
    m = four_rules
    Bw = np.array([[1.0], [0.0], [0.5], [0.0]])
    Cz = np.vstack([np.eye(4), np.zeros((2, 4))])
    Dzu = np.vstack([np.zeros((4, 2)), np.eye(2)])
    K, gamma, info = pdc_hinf_statefbk(m, Bw, Cz, Dzu, relaxation="tuan")
    rng = np.random.default_rng(13)
    for h in _random_weights(rng, m, 10):    # each frozen blend is certified by the common X
        Kh = np.tensordot(h, K, axes=1)
        Acl = np.tensordot(h, m.A, axes=1) - np.tensordot(h, m.B, axes=1) @ Kh
        assert _hinf_norm_grid(Acl, Bw, Cz - Dzu @ Kh, np.zeros((6, 1)), 801) <= gamma * (1 + 1e-6)


def test_hinf_bad_input_and_infeasible():
    m = TSModel([control.ss([[1.2]], [[0.0]], [[1.0]], [[0.0]], 1.0)])
    with pytest.raises(ValueError, match=r"Bw: must have shape \(1, None\)"):
        pdc_hinf_statefbk(m, [[1.0], [1.0]], [[1.0]])
    with pytest.raises(ValueError, match=r"Dzu: must have shape \(1, 1\)"):
        pdc_hinf_statefbk(m, [[1.0]], [[1.0]], Dzu=[[1.0, 0.0]])
    with pytest.raises(LmiError, match="H-infinity state-feedback LMI"):
        pdc_hinf_statefbk(m, [[1.0]], [[1.0]])


# ---- stabilization ---------------------------------------------------------------------

def _kim_lee(a=0.0, b=0.0):
    """Three-rule example of Kim & Lee (IEEE TFS 8(5), 2000), continuous time."""
    A = [[[1.59, -7.29], [0.01, 0.0]], [[0.02, -4.64], [0.35, 0.21]], [[-a, -4.33], [0.0, 0.05]]]
    B = [[[1.0], [0.0]], [[8.0], [0.0]], [[-b + 6.0], [-1.0]]]
    return TSModel([control.ss(Ai, Bi, np.eye(2), np.zeros((2, 1))) for Ai, Bi in zip(A, B)])


def test_tuan_relaxation_is_feasible_where_tanaka_wang_is_not():
    # measured here: at (a, b) = (0, 0) Clarabel proves the Tanaka-Wang and the basic
    # conditions infeasible; Tuan's are feasible, and their gains stabilize every blend
    m = _kim_lee()
    for relaxation in ("tanaka-wang", "none"):
        with pytest.raises(LmiError, match="continuous stabilization LMI") as err:
            pdc_stabilizing_gains(m, relaxation=relaxation)
        assert err.value.info.status == "infeasible"
    K, P, info = pdc_stabilizing_gains(m, relaxation="tuan")
    rng = np.random.default_rng(17)
    for _ in range(300):
        h = rng.dirichlet(np.ones(3))
        Acl = sum(h[i] * h[j] * (m.A[i] - m.B[i] @ K[j]) for i in range(3) for j in range(3))
        assert np.linalg.eigvalsh(Acl.T @ P + P @ Acl)[-1] < 0


def _tanaka_wang_two_rule(a, b):
    return TSModel([control.ss([[2.0, -10.0], [1.0, 0.0]], [[1.0], [0.0]], np.eye(2),
                               np.zeros((2, 1))),
                    control.ss([[a, -10.0], [1.0, 0.0]], [[b], [0.0]], np.eye(2),
                               np.zeros((2, 1)))])


def test_tanaka_wang_two_rule_example():
    # b = 0: the second rule is uncontrollable and unstable, so no gain exists
    with pytest.raises(LmiError, match="stabilization LMI"):
        pdc_stabilizing_gains(_tanaka_wang_two_rule(10.0, 0.0))
    rng = np.random.default_rng(23)
    m = _tanaka_wang_two_rule(10.0, 0.05)     # rules with very different gains
    for relaxation in ("tanaka-wang", "tuan", "none"):
        K, P, info = pdc_stabilizing_gains(m, relaxation=relaxation)
        for _ in range(300):     # the blended loop decreases x^T P x at random grades
            h = rng.dirichlet(np.ones(2))
            Acl = sum(h[i] * h[j] * (m.A[i] - m.B[i] @ K[j]) for i in range(2) for j in range(2))
            assert np.linalg.eigvalsh(Acl.T @ P + P @ Acl)[-1] < 0, relaxation
    m = _tanaka_wang_two_rule(10.0, 1.0)
    K, P, info = pdc_stabilizing_gains(m, decay=0.5)
    for i in range(2):            # each rule's own loop has Re(lambda) <= -decay
        assert np.linalg.eigvals(m.A[i] - m.B[i] @ K[i]).real.max() <= -0.5 + 1e-6


def test_discrete_stabilization_with_decay(four_rules):
    K, P, info = pdc_stabilizing_gains(four_rules, decay=0.05, relaxation="tuan")
    rng = np.random.default_rng(19)
    for h in _random_weights(rng, four_rules, 200):
        Acl = sum(h[i] * h[j] * (four_rules.A[i] - four_rules.B[i] @ K[j])
                  for i in range(4) for j in range(4))
        F = Acl.T @ P @ Acl - 0.95**2 * P
        assert np.linalg.eigvalsh(F)[-1] <= 1e-7 * np.linalg.norm(P, 2)
    with pytest.raises(ValueError, match=r"decay: must be in \[0, 1\)"):
        pdc_stabilizing_gains(four_rules, decay=1.0)


# ---- LMI plumbing (qsec.ts._lmi) -----------------------------------------------------

def test_solve_lmi_accepts_only_through_the_recheck():
    import cvxpy as cp
    from qsec.ts import solve_lmi, sym_block
    X = cp.Variable((2, 2), symmetric=True)
    prob = cp.Problem(cp.Minimize(cp.trace(X)), [X - np.eye(2) >> 0])
    # hand-made: a re-check that finds the point outside the LMI fails an 'optimal' solve
    with pytest.raises(LmiError, match="toy LMI: Clarabel status 'optimal', re-check margin"):
        solve_lmi(prob, "toy LMI", lambda: [-np.eye(2)])
    # a small difference of large terms is judged relative to the given scale
    info = solve_lmi(prob, "toy LMI", lambda: [(np.diag([-1e-9, 1e-9]), 1.0)])
    assert info.ok and info.margin == pytest.approx(-1e-9)
    infeasible = cp.Problem(cp.Minimize(cp.trace(X)), [X >> np.eye(2), X << -np.eye(2)])
    with pytest.raises(LmiError, match="infeasible"):
        solve_lmi(infeasible, "toy LMI", lambda: [X.value])
    with pytest.raises(ValueError, match=r"upper\[\(1, 0\)\]: keys must satisfy"):
        sym_block({(1, 0): np.eye(1)}, [1, 1])


@pytest.mark.parametrize("a, dt", [(2.0, 1.0), (1.0, 0.0)])
def test_stabilization_decay_boundary_scalar(a, dt):
    # hand-computed: min X^2 + Y^2 with X >= 1 puts X = 1 and the least gain on the decay
    # boundary: |a - K| = 1 - 0.5 (discrete, a = 2) or a - K = -0.5 (continuous, a = 1): K = 1.5
    m = TSModel([control.ss([[a]], [[1.0]], [[1.0]], [[0.0]], dt)])
    K, P, info = pdc_stabilizing_gains(m, decay=0.5)
    assert K[0, 0, 0] == pytest.approx(1.5, rel=1e-4)
    assert P[0, 0] == pytest.approx(1.0, rel=1e-4)
