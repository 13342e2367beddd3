"""Runs on threads (issue 16) and actuator limits (issue 15, item 8): every output the same
bit for bit on 1 and 2 threads and any chunking; limits off change no number, limits on keep
the applied input within them."""

import numpy as np
import pytest

import qsec
from qsec.design import standin
from qsec.gains import ObserverBasedDesign
from qsec.model import quadrotor
from qsec.simulation.realization import disturbance

ARRAYS = ("x", "xhat", "u", "up", "y", "yp", "fa", "tracking_sq", "estimation_sq", "attack_sq",
          "weighted_error", "disturbance_energy", "reference_energy", "divergence_step",
          "diverged")


@pytest.fixture(scope="module")
def setup():
    return qsec.paper_setup()


@pytest.fixture(scope="module")
def designs(setup):
    sec = standin.standin_security_design(setup)
    rng = np.random.default_rng(2)
    noise = lambda a: a * (1.0 + 1e-2 * rng.standard_normal((32,) + a.shape[1:]))  # noqa: E731
    per_rule = ObserverBasedDesign("per_rule", noise(sec.K1), noise(sec.K2), noise(sec.L),
                                   True, sec.lag)
    # scheduled on the phi, theta grades like PDC gains: the premise blend (fused with 64 lanes,
    # blended into the scratch first in the scalar form of a single lane)
    pdc = 1.0 + 1e-2 * (np.arange(32) & 0b01010)[:, None, None]
    scheduled = ObserverBasedDesign("scheduled", sec.K1 * pdc, sec.K2 * pdc,
                                    np.repeat(sec.L, 32, axis=0) * pdc, True, sec.lag)
    return {"common": sec, "per_rule": per_rule, "scheduled": scheduled}


def assert_identical(a, b):
    for key in ARRAYS:
        x, y = getattr(a, key), getattr(b, key)
        assert (x is None) == (y is None), key
        if x is not None:
            assert x.dtype == y.dtype and np.array_equal(x, y, equal_nan=True), key


@pytest.mark.parametrize("kind", ["common", "per_rule"])
def test_threads_change_no_number(setup, designs, kind):
    d = designs[kind]
    one = qsec.simulate(setup, d, runs=5, seed=4, steps=250, trajectories=True, threads=1)
    for threads, chunk in ((2, 100), (2, 2), (3, 1)):
        many = qsec.simulate(setup, d, runs=5, seed=4, steps=250, trajectories=True,
                             threads=threads, chunk=chunk)
        assert_identical(one, many)
        assert np.array_equal(one.realization.wiener, many.realization.wiener)


def test_threads_with_a_diverging_run(setup, designs):
    sec = designs["common"]
    unstable = ObserverBasedDesign("unstable", sec.K1, -sec.K2, sec.L, True, sec.lag)
    one = qsec.simulate(setup, unstable, runs=4, seed=1, steps=400, threads=1)
    two = qsec.simulate(setup, unstable, runs=4, seed=1, steps=400, threads=2)
    assert one.diverged.any()
    assert_identical(one, two)


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "2", None])
def test_threads_validated(setup, designs, bad):
    with pytest.raises(ValueError, match=r"^threads: must be an integer >= 1"):
        qsec.simulate(setup, designs["common"], runs=1, steps=5, threads=bad)


def test_limits_off_change_no_number(setup, designs):
    d = designs["common"]
    base = qsec.simulate(setup, d, runs=2, seed=3, steps=300)
    explicit = setup.with_changes(quadrotor__thrust_limits=None, quadrotor__torque_limit=None)
    assert explicit.hash() == setup.hash()
    assert_identical(base, qsec.simulate(explicit, d, runs=2, seed=3, steps=300))
    # limits that never bind: the clipping path gives the same numbers too
    wide = setup.with_changes(quadrotor__thrust_limits=(-1e9, 1e9), quadrotor__torque_limit=1e9)
    assert wide.hash() != setup.hash()
    assert_identical(base, qsec.simulate(wide, d, runs=2, seed=3, steps=300))


def test_limits_on_clip_the_applied_input(setup, designs):
    lo, hi, tau = 0.0, 20.0, 0.02         # F_max just above m g = 19.6 N: the climb saturates
    limited = setup.with_changes(quadrotor__thrust_limits=(lo, hi), quadrotor__torque_limit=tau)
    steps = 300
    res = qsec.simulate(limited, designs["common"], runs=2, seed=3, steps=steps)
    commanded = res.up + res.fa                            # what reaches the actuators
    applied = commanded.copy()
    applied[..., 0] = np.clip(applied[..., 0], lo, hi)
    applied[..., 1:] = np.clip(applied[..., 1:], -tau, tau)
    assert (commanded[..., 0] > hi).any() and (np.abs(commanded[..., 1:]) > tau).any()
    # the plant moved with the clipped input: one Euler-Maruyama step from each state
    v = disturbance(steps, limited)
    quad, h = limited.quadrotor, limited.h
    for r in range(2):
        dw = res.realization.wiener[r]
        for k in range(0, steps, 7):
            step = quadrotor.euler_maruyama_step(res.x[r, k], applied[r, k], v[k], dw[k], quad, h)
            assert np.allclose(res.x[r, k + 1], step, rtol=0, atol=1e-11), (r, k)
    # and the thrust it received stays within the limits: invert the z-velocity row
    x, x1 = res.x[:, :-1], res.x[:, 1:]
    c5 = 1.0 - h * quad.translational_damping[2] / quad.mass
    gdw = quad.wiener_gain * res.realization.wiener
    thrust = ((x1[..., 5] - c5 * x[..., 5] - h * (v[:, 5] - quad.gravity) - x[..., 5] * gdw)
              / (h / quad.mass * np.cos(x[..., 6]) * np.cos(x[..., 8])))
    assert thrust.max() <= hi + 1e-6 and thrust.min() >= lo - 1e-6
    assert thrust.max() >= hi - 1e-6                       # it did hit the limit


@pytest.mark.parametrize("kind", ["common", "per_rule", "scheduled"])
def test_lanes_change_no_number(setup, designs, kind):
    # the kernel advances up to kernel.LANES (64) runs side by side: 70 runs are two groups of
    # lanes (64 + 6); each run equals the same run simulated alone (one lane), bit for bit
    from qsec.simulation.kernel import LANES
    d = designs[kind]
    rz = qsec.draw_realization(setup, runs=70, seed=6, steps=120)
    assert rz.runs > LANES
    together = qsec.simulate(setup, d, realization=rz, trajectories=True)
    for r in (0, 63, 64, 69):
        alone = qsec.simulate(setup, d, realization=rz.subset(slice(r, r + 1)), trajectories=True)
        for key in ARRAYS:
            x = getattr(together, key)
            if x is not None and key != "fa":
                assert np.array_equal(x[r:r + 1], getattr(alone, key), equal_nan=True), (key, r)
