"""The two channels are not interchangeable: downlink (commands, eq. (5), delta-bar, tau_1) and
uplink (measurements, eq. (4), beta-bar, tau_2) are checked with different probabilities, so
that swapping them in the certificate's delay model or in the simulator fails here."""

import numpy as np
import pytest

import qsec
from qsec.gains import load_design
from qsec.model.network import delay_modes

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]


def test_delay_modes_keep_downlink_first():
    # hand-computed: downlink delayed with probability 0.5 by exactly 1 sample, uplink never
    setup = qsec.paper_setup().with_changes(network__downlink_delay_probability=0.5,
                                            network__downlink_delay_bounds=(1, 1),
                                            network__uplink_delay_probability=0.0)
    assert delay_modes(setup) == [(0, 0, 0.5), (1, 0, 0.5)]


def test_delay_modes_of_unequal_channels_are_the_product_of_their_laws():
    # downlink 0.1 uniform on {0, 1, 2}; uplink 0.3 uniform on {1, 2}: eq. (4)-(5), by hand
    setup = qsec.paper_setup().with_changes(network__downlink_delay_probability=0.1,
                                            network__uplink_delay_probability=0.3,
                                            network__uplink_delay_bounds=(1, 2))
    down = {0: 0.9 + 0.1 / 3, 1: 0.1 / 3, 2: 0.1 / 3}
    up = {0: 0.7, 1: 0.15, 2: 0.15}
    got = {(t1, t2): p for t1, t2, p in delay_modes(setup)}
    assert set(got) == {(a, b) for a in down for b in up}
    for (a, b), p in got.items():
        assert p == pytest.approx(down[a] * up[b], rel=1e-14)


@pytest.fixture(scope="module")
def one_way_flight():
    """Every command delayed by one sample, no measurement delayed."""
    setup = qsec.paper_setup().with_changes(network__downlink_delay_probability=1.0,
                                            network__downlink_delay_bounds=(1, 1),
                                            network__uplink_delay_probability=0.0)
    design = load_design(ROOT / "data" / "gains" / "ours_security", qsec.paper_setup())
    return qsec.simulate(setup, design, runs=2, seed=3, steps=200, trajectories=True)


def test_simulator_delays_the_commands_on_the_downlink(one_way_flight):
    r = one_way_flight
    assert r.realization.downlink.delayed.all() and not r.realization.uplink.delayed.any()
    # eq. (5) with delta = 1, tau_1 = 1: the plant gets the previous command (zero before k = 0)
    np.testing.assert_array_equal(r.up[:, 1:], r.u[:, :-1])
    np.testing.assert_array_equal(r.up[:, 0], 0.0)


def test_simulator_passes_the_measurements_undelayed_on_the_uplink(one_way_flight):
    np.testing.assert_array_equal(one_way_flight.yp, one_way_flight.y)


def test_the_proof_rejects_one_bad_vertex():
    """The shipped certificate proves rules 10 and 11; add one plant/observer pair that is not
    mean-square stable (data/design/frozen_stability.csv) and the proof must fail there."""
    from qsec import certify
    from qsec.gains import load_certificate
    from qsec.report import ablation
    setup = qsec.paper_setup()
    stem = ROOT / "data" / "gains" / "ours_security"
    d = load_design(stem, setup)
    P, rho = load_certificate(stem)
    fz = ablation.load_design_tables(setup, ROOT / "data" / "design")["frozen_stability"]
    bad = fz[(fz.design == "ours_security") & ~fz.ms_stable].iloc[0]
    plants, observers = [10, 11], [10, 11]
    good = certify.lifted_loop(setup, d, vertices=plants, observer_rules=observers)
    assert certify.verify_certificate(good, P, rho, congruence="P").passed
    worse = certify.lifted_loop(setup, d, vertices=plants + [int(bad.plant_rule)],
                                observer_rules=observers + [int(bad.observer_rule)])
    check = certify.verify_certificate(worse, P, rho, congruence="P")
    assert not check.passed
