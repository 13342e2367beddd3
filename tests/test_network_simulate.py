"""Network channels, the batched simulator and its agreement with the nlsys reference."""

import numpy as np
import pytest

import qsec
from qsec.simulation import metrics, nlsys_loop
from qsec.design import standin
from qsec.gains import ObserverBasedDesign
from qsec.model.network import ChannelRealization, apply_channel, draw_channel


@pytest.fixture(scope="module")
def setup():
    return qsec.paper_setup()


@pytest.fixture(scope="module")
def designs(setup):
    return standin.standin_security_design(setup), standin.standin_conventional_design(setup)


def test_bernoulli_frequency_within_bounds():
    # P{delta = 1} = 0.05 (eqs. (4)-(5)); 200000 draws: 5 sigma band
    rng = np.random.default_rng(0)
    ch = draw_channel(rng, 0.05, (0, 2), 200_000)
    p = ch.delayed.mean()
    sigma = np.sqrt(0.05 * 0.95 / 200_000)
    assert abs(p - 0.05) < 5 * sigma
    counts = np.bincount(ch.delay, minlength=3) / ch.delay.size
    assert np.all(np.abs(counts - 1 / 3) < 5 * np.sqrt(2 / 9 / 200_000))
    assert ch.delay.min() == 0 and ch.delay.max() == 2


def test_channel_zero_history_and_delay():
    # Assumption 2: signals before k = 0 are zero; eq. (5) by hand
    sig = np.arange(1.0, 6.0)[:, None]
    ch = ChannelRealization(np.array([True, False, True, True, False]), np.array([1, 2, 2, 1, 0]))
    assert apply_channel(sig, ch).ravel().tolist() == [0.0, 2.0, 1.0, 3.0, 5.0]


def test_draw_channel_needs_generator():
    with pytest.raises(ValueError, match="rng"):
        draw_channel(0, 0.5, (0, 1), 3)


def test_same_seed_bit_identical(setup, designs):
    a = qsec.simulate(setup, designs[0], runs=3, seed=7, steps=200, trajectories=True)
    b = qsec.simulate(setup, designs[0], runs=3, seed=7, steps=200, trajectories=True)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.xhat, b.xhat)
    c = qsec.simulate(setup, designs[0], runs=3, seed=8, steps=200, trajectories=True)
    assert not np.array_equal(a.x, c.x)


def test_run_independent_of_batch(setup, designs):
    # run r draws from SeedSequence(seed).spawn(...)[r]: alone or in a batch, same draws
    big = qsec.draw_realization(setup, runs=5, seed=4, steps=50)
    one = qsec.draw_realization(setup, runs=2, seed=4, steps=50, first_run=3)
    assert np.array_equal(big.measurement_noise[3:], one.measurement_noise)
    assert np.array_equal(big.downlink.delay[3:], one.downlink.delay)


@pytest.mark.parametrize("which", [0, 1])
def test_batched_engine_matches_nlsys_reference(setup, designs, which):
    # python-control nlsys + input_output_response on the same realization: agree to 1e-9.
    # Delay probabilities raised to 0.5 so that every channel branch is exercised.
    s = setup.with_changes(network__downlink_delay_probability=0.5,
                           network__uplink_delay_probability=0.5)
    des = designs[which]
    rz = qsec.draw_realization(s, runs=2, seed=11, steps=150)
    assert rz.downlink.effective_delay()[1].max() == 2
    ref = nlsys_loop.simulate_nlsys(s, des, rz, run=1)
    res = qsec.simulate(s, des, realization=rz, trajectories=True)
    assert np.abs(ref["x"] - res.x[1, :150]).max() < 1e-9
    assert np.abs(ref["xhat"] - res.xhat[1, :150]).max() < 1e-9
    assert np.abs(ref["up"] - res.up[1]).max() < 1e-9
    assert np.abs(ref["yp"] - res.yp[1]).max() < 1e-9


def test_fuzzy_gains_match_nlsys(setup, designs):
    # per-rule gains (32 slightly different copies) exercise the blended operators
    base = designs[0]
    scale = 1.0 + 0.01 * np.arange(32)[:, None, None]
    des = ObserverBasedDesign("fuzzy_test", base.K1 * scale, base.K2 * scale,
                              np.repeat(base.L, 32, axis=0) * scale, True, base.lag)
    rz = qsec.draw_realization(setup, runs=1, seed=2, steps=80)
    ref = nlsys_loop.simulate_nlsys(setup, des, rz)
    res = qsec.simulate(setup, des, realization=rz)
    assert np.abs(ref["xhat"] - res.xhat[0, :80]).max() < 1e-9


def test_paper_scenario_standin_tracks(setup, designs):
    res = qsec.simulate(setup, designs[0], runs=1, seed=0)
    assert not res.diverged.any()
    df = res.to_pandas()
    assert {"t", "x", "x_hat", "x_ref", "F", "F_p", "f_a1", "f_a1_hat", "f_s", "delta"} <= set(df)
    # after 50 s the position error stays below 1 m (stand-in design; measured 0.82 m, seed 0)
    late = df[df.t > 50]
    err = np.sqrt((late.x - late.x_ref)**2 + (late.y - late.y_ref)**2 + (late.z - late.z_ref)**2)
    assert err.max() < 1.0


def test_divergence_detected_not_propagated(setup, designs):
    # an unstable gain (positive feedback) must be flagged, with NaN only after divergence
    bad = ObserverBasedDesign("unstable", designs[1].K1, -designs[1].K2, designs[1].L, False, 3)
    res = qsec.simulate(setup, bad, runs=2, seed=0, steps=3000, trajectories=True)
    assert res.diverged.all()
    k = res.divergence_step[0]
    assert 0 < k < 3000
    assert np.all(np.isfinite(res.x[0, :k])) and np.all(np.isnan(res.x[0, k:]))
    with pytest.raises(RuntimeError, match="diverged"):
        res.require_converged()


def test_metrics_definitions():
    # Section V: MISE = sum e'e, MITSE = sum kh e'e (hand-computed)
    e = np.array([[1.0, 0.0], [0.0, 2.0], [1.0, 1.0]])
    mi, mt = metrics.mise_mitse(e, 0.5)
    assert mi.tolist() == [1.0, 5.0, 7.0]
    assert mt.tolist() == [0.0, 2.0, 4.0]


def test_result_metrics_consistent(setup, designs):
    res = qsec.simulate(setup, designs[0], runs=1, seed=0, steps=300, trajectories=True)
    e = res.x[0] - res.xr
    assert np.allclose(res.mise("tracking")[0], metrics.mise(metrics.squared_error(e)))
    with pytest.raises(ValueError, match="kind"):
        res.mise("nonsense")
    with pytest.raises(ValueError, match="lag"):
        qsec.simulate(setup.with_changes(attacks__actuator_coefficients=(1.0,),
                                         attacks__sensor_coefficients=(1.0,)), designs[0], steps=5)


def test_summary_of_diverged_runs_is_nan(setup, designs):
    bad = ObserverBasedDesign("unstable", designs[1].K1, -designs[1].K2, designs[1].L, False, 3)
    table = qsec.simulate(setup, bad, runs=1, seed=0, steps=3000).summary()
    assert table.diverged.iloc[0] and np.isnan(table.MISE_T.iloc[0])


def test_chunk_children_equal_spawn():
    # draw_realization builds run r's SeedSequence directly (chunk c costs its own runs only):
    # the same children as SeedSequence(seed).spawn(first + count)[first:]
    from qsec.simulation.realization import _children, _seed_sequence
    for seed in (0, 7, np.random.SeedSequence(3, spawn_key=(2,))):
        spawned = _seed_sequence(seed).spawn(40)[25:40]
        built = _children(_seed_sequence(seed), 25, 15)
        assert [c.spawn_key for c in spawned] == [c.spawn_key for c in built]
        assert all(np.array_equal(a.generate_state(4), b.generate_state(4))
                   for a, b in zip(spawned, built))
