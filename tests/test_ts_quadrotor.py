"""The quadrotor as the first user of qsec.ts: its T-S model, attack augmentation, LMI plumbing.

Reference values: the local models and the augmented models (25) as the package built them
before qsec.ts (commit b02e653: ``np.eye(12) + h A_i``, ``h B_i`` and the block assembly of
``qsec.model.augmented._assemble``, re-written here as plain numpy) compared BIT FOR BIT;
the fuzzy bases of :func:`qsec.model.fuzzy.memberships` (the simulator's kernel) to 1e-15;
the stored gains of ``data/gains/ours_lmi`` and ``conventional_pdc`` (made by the old
plumbing on this machine) bit for bit; the scalar augmentation example hand-computed.
"""

import warnings

import control
import numpy as np
import pytest

from qsec.design import lmi_designs, pdc
from qsec.design.weights import tracking_weights
from qsec.gains import load_design
from qsec.model import attacks, augmented, fuzzy, quadrotor
from qsec.model.models import design_models
from qsec.model.params import paper_setup
from qsec.ts import LmiError, LmiInfo, TSModel, solve_lmi
from qsec.ts.augment import augment_with_attacks

YAW = (0.0, np.pi / 2)


def _setups():
    return [("paper", paper_setup()), ("yaw", paper_setup().with_changes(fuzzy__yaw_points=YAW))]


def _same_bits(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


def _old_augmented(setup, attack_states, rules):
    """(A, B, C, G, D) of (25) as qsec.model.augmented assembled them before qsec.ts."""
    h = setup.h
    if rules == "fuzzy":
        A, B = fuzzy.local_linearizations(setup)
    else:
        A0, B0 = fuzzy.hover_linearization(setup)
        A, B = A0[None], B0[None]
    Ad, Bd = np.eye(12)[None] + h * A, h * B
    M, C = Ad.shape[0], quadrotor.output_matrix()
    if not attack_states:
        return Ad, Bd, np.repeat(C[None], M, axis=0)
    fa, fs = attacks.actuator_attack_model(setup.attacks), attacks.sensor_attack_model(setup.attacks)
    na, ns = fa.n_states, fs.n_states
    n = 12 + na + ns
    Ab = np.zeros((M, n, n))
    Ab[:, :12, :12] = Ad
    Ab[:, :12, 12:12 + na] = Bd @ fa.C
    Ab[:, 12:12 + na, 12:12 + na] = fa.A
    Ab[:, 12 + na:, 12 + na:] = fs.A
    Bb = np.zeros((M, n, 4))
    Bb[:, :12] = Bd
    Cb = np.zeros((6, n))
    Cb[:, :12] = C
    Cb[:, 12 + na:] = quadrotor.sensor_attack_matrix(setup.attacks) @ fs.C
    return Ab, Bb, np.repeat(Cb[None], M, axis=0)


@pytest.mark.parametrize("tag, setup", _setups())
def test_ts_model_local_matrices_are_bit_identical(tag, setup):
    A, B = fuzzy.local_linearizations(setup)
    h = setup.h
    md = fuzzy.ts_model(setup)
    assert len(md) == (64 if tag == "yaw" else 32) and md.dt == h
    assert md.premises == fuzzy.premise_names(setup)
    assert np.array_equal(md.rule_table, fuzzy.rule_table(setup))
    ref = [np.stack([np.eye(12) + h * A[i] for i in range(len(A))]),
           np.stack([h * B[i] for i in range(len(B))]),
           np.repeat(quadrotor.output_matrix()[None], len(A), axis=0), np.zeros((len(A), 6, 4))]
    for got, want in zip((md.A, md.B, md.C, md.D), ref):
        assert _same_bits(got, want)
    mc = fuzzy.ts_model(setup, discrete=False)
    assert mc.dt == 0 and _same_bits(mc.A, A) and _same_bits(mc.B, B)
    # the StateSpace list of local_models is the rules of the T-S model
    assert all(_same_bits(s.A, md.A[i]) and s.dt == h for i, s in enumerate(fuzzy.local_models(setup)))


@pytest.mark.parametrize("tag, setup", _setups())
def test_ts_model_weights_are_the_memberships(tag, setup):
    md = fuzzy.ts_model(setup)
    rng = np.random.default_rng(23)
    pts = np.asarray(setup.fuzzy.premise_points)
    span = pts[:, 1] - pts[:, 0]
    # inside the operating region and up to half a span beyond it (saturated grades)
    z = pts[:, 0] + span * rng.uniform(-0.5, 1.5, size=(200, pts.shape[0]))
    ref = fuzzy.memberships(z, setup)
    got = np.array([md.weights(zk) for zk in z])
    assert np.abs(got - ref).max() <= 1e-15
    x = np.zeros(12)
    x[list(fuzzy.premise_indices(setup))] = z[0]
    assert np.abs(md.weights(fuzzy.premise_variables(x, setup)) - ref[0]).max() <= 1e-15


@pytest.mark.parametrize("tag, setup", _setups())
def test_augmented_models_are_bit_identical(tag, setup):
    dm = design_models(setup)
    assert _same_bits(dm.ts_model.A, dm.conventional.A)       # built from the one T-S model
    for attack_states in (True, False):
        for rules in ("fuzzy", "hover"):
            want = _old_augmented(setup, attack_states, rules)
            for m in (augmented.augmented_models(setup, attack_states, rules),
                      dm.augmented(attack_states, rules)):
                for got, ref in zip((m.A, m.B, m.C), want):
                    assert _same_bits(got, ref), (tag, attack_states, rules)


def test_augment_with_attacks_scalar_by_hand():
    # hand-computed: x+ = 0.9 x + 0.1 (u + f_a), f_a a random walk; y = x + 2 f_s, f_s+ = 0.5 f_s
    dt = 0.01
    plant = TSModel([control.ss(0.9, 0.1, 1.0, 0.0, dt), control.ss(0.8, 0.2, 1.0, 0.0, dt)],
                    ["z"], [lambda z: [1 - z, z]])
    aug = augment_with_attacks(plant, control.ss(1.0, 1.0, 1.0, 0.0, dt),
                               control.ss(0.5, 1.0, 1.0, 0.0, dt), [[2.0]])
    assert aug.A[1].tolist() == [[0.8, 0.2, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.5]]
    assert aug.B[1].tolist() == [[0.2, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    assert aug.C[0].tolist() == [[1.0, 0.0, 2.0]] and not aug.D.any()
    assert aug.premises == ("z",) and np.array_equal(aug.weights([0.3]), plant.weights([0.3]))
    only_sensor = augment_with_attacks(plant, sensor_model=control.ss(0.5, 1.0, 1.0, 0.0, dt))
    assert only_sensor.n_states == 2 and only_sensor.C[0].tolist() == [[1.0, 1.0]]


def test_augment_with_attacks_bad_input():
    dt = 0.01
    plant = TSModel([control.ss(0.9, 0.1, 1.0, 0.0, dt)])
    walk = control.ss(1.0, 1.0, 1.0, 0.0, dt)
    with pytest.raises(ValueError, match="model"):
        augment_with_attacks("plant", walk)
    with pytest.raises(ValueError, match="actuator_model: dt"):
        augment_with_attacks(plant, control.ss(1.0, 1.0, 1.0, 0.0, 0.02))
    with pytest.raises(ValueError, match="actuator_model: needs 1 outputs"):
        augment_with_attacks(plant, control.ss(1.0, 1.0, [[1.0], [1.0]], [[0.0], [0.0]], dt))
    with pytest.raises(ValueError, match="sensor_model: finite matrices and D = 0"):
        augment_with_attacks(plant, sensor_model=control.ss(1.0, 1.0, 1.0, 1.0, dt))
    with pytest.raises(ValueError, match="actuator_model: must be a control.StateSpace"):
        augment_with_attacks(plant, np.eye(1))
    with pytest.raises(ValueError, match="sensor_matrix: finite, shape"):
        augment_with_attacks(plant, sensor_model=walk, sensor_matrix=np.ones((2, 1)))
    with pytest.raises(ValueError, match="sensor_matrix: given without"):
        augment_with_attacks(plant, walk, sensor_matrix=[[1.0]])


@pytest.fixture(scope="module")
def models():
    return design_models(paper_setup())


def test_pdc_plumbing_is_qsec_ts(models, monkeypatch):
    assert pdc.LmiSolve is LmiInfo and issubclass(pdc.LmiSolveError, LmiError)
    # a point the re-check rejects: an error naming the LMI, with the record, never gains
    monkeypatch.setattr(pdc, "solve_lmi", lambda prob, name, recheck, **kw:
                        solve_lmi(prob, name, lambda: [-np.eye(2)], **kw))
    with pytest.raises(LmiError, match="common-gain tracking LMI .*re-check margin") as err:
        pdc.pdc_tracking_gains(models, *tracking_weights(None), common=True)
    assert err.value.record is err.value.info and not err.value.info.ok
    assert err.value.info.status == "optimal"     # Clarabel's status; the re-check refused


def test_stored_lmi_gains_bit_for_bit(models):
    # data/gains were solved by the plumbing this module replaced: same Clarabel path
    ours = load_design("data/gains/ours_lmi", models.setup)
    conv = load_design("data/gains/conventional_pdc", models.setup)
    K, rec = pdc.pdc_tracking_gains(models, *tracking_weights(None), common=True)
    assert rec.status == "optimal" and _same_bits(K[0], ours.K2[0, :, :12])
    K, _ = pdc.pdc_tracking_gains(models, *tracking_weights(None))
    for i in range(32):
        assert _same_bits(K[pdc.gain_rule(i)], conv.K2[i])
    process, measurement, _ = lmi_designs.observer_noise(models.setup, False)
    L, _ = pdc.pdc_observer_gains(models, False, process, measurement, "hover")
    assert _same_bits(L["hover"], conv.L[0])


def test_paper_tracking_lmi_is_pdc_dlqr_with_the_inverse_trace_objective(models):
    """The stored common tracking gain of ``ours_lmi`` (qsec.design.pdc's own LMI: maximize
    trace(X~) in the hover-Riccati coordinates) is qsec.ts.pdc_dlqr's with
    objective='inverse-trace' and scaling = that Riccati P, to 2.4e-5 relative (measured; the
    two solve to different tolerances, and the gains are flat at the optimum); with the default
    'trace' objective the gain is 39 % away: the objective, not the solver, picks the gain."""
    from qsec.ts import pdc_dlqr
    ours = load_design("data/gains/ours_lmi", models.setup)
    Kq = ours.K2[0, :, :12]                       # u - U0 = K (x - X_r): qsec.ts's -K
    Q, R, P0 = pdc._scaled_lqr_weights(models, *tracking_weights(None))
    m = models.conventional
    plant = TSModel([control.ss(m.A[i], m.B[i], np.eye(12), np.zeros((12, 4)), models.setup.h)
                     for i in pdc.design_rules(models.setup)])
    gap = {obj: np.linalg.norm(-pdc_dlqr(plant, Q, R, common=True, scaling=P0,
                                         objective=obj)[0][0] - Kq) / np.linalg.norm(Kq)
           for obj in ("inverse-trace", "trace")}
    assert gap["inverse-trace"] < 1e-4
    assert gap["trace"] > 0.3


@pytest.mark.slow
def test_paper_observer_lmi_is_pdc_dlqe_on_the_hover_model(models):
    """ours_lmi's stored observer gain (qsec.design.pdc's H2 LMI on the hover augmented model)
    is qsec.ts.pdc_dlqe's common gain on that model with the same G, QN, RN, to 1e-6 relative
    (measured 4.8e-7; control.dlqe 4.6e-7): one rule, so both are the Kalman predictor gain.
    Slow: 107 s here (32 states, Clarabel 'optimal_inaccurate', accepted by the re-check)."""
    from qsec.ts import pdc_dlqe
    ours = load_design("data/gains/ours_lmi", models.setup)
    hov = models.augmented(True, rules="hover")
    qstd, rstd, _ = lmi_designs.observer_noise(models.setup, True)
    G = hov.G[:, np.r_[0:12, 18:23]] * np.asarray(qstd)
    n = hov.n_states
    model = TSModel([control.ss(hov.A[0], np.zeros((n, 1)), hov.C[0], np.zeros((6, 1)),
                                models.setup.h)])
    L = pdc_dlqe(model, G, np.eye(17), np.diag(np.asarray(rstd) ** 2), common=True)[0]
    assert np.linalg.norm(L[0] - ours.L[0]) <= 1e-6 * np.linalg.norm(ours.L[0])


def _quick_gains(setup, **kw):
    # the cheapest LMI design: conventional, common tracking gain, hover observer
    return lmi_designs.pdc_gains(setup, False, controller_schedule="common", **kw)


def test_delays_are_named_delay_free_and_warned_once():
    s05 = paper_setup()
    s20 = s05.with_changes(network__uplink_delay_probability=0.2,
                           network__downlink_delay_probability=0.2)
    with pytest.warns(lmi_designs.DelayFreeSynthesisWarning, match="delay-free") as rec:
        g20, syn = _quick_gains(s20)
    assert len(rec) == 1
    assert "delay-free" in syn["delays"] and "certificate" in syn["delays"]
    assert all(v.endswith("delay-free") for v in syn["lmis"].values())
    assert syn["lmis"]["controller"].startswith("common-gain tracking LMI")
    with pytest.warns(lmi_designs.DelayFreeSynthesisWarning):
        g05, _ = _quick_gains(s05)
    # the point of the warning: 0.2 gives the gains of 0.05, bit for bit
    assert all(_same_bits(getattr(g20, k), getattr(g05, k)) for k in ("K1", "K2", "L"))
    s0 = s05.with_changes(network__uplink_delay_probability=0.0,
                          network__downlink_delay_probability=0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error", lmi_designs.DelayFreeSynthesisWarning)
        g0, _ = _quick_gains(s0)                    # no delays: nothing to warn about
    assert _same_bits(g0.K2, g05.K2)
