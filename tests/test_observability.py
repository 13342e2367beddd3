"""Theorem 2 (26)-(30) and PBH (52) on the paper's example and on hand-made pairs."""

import numpy as np
import pytest

import qsec
from qsec.model.observability import observability_report, pbh_test, theorem2_conditions


def test_pbh_hand_cases():
    # hand-computed: a double integrator seen through its position is observable,
    # two identical decoupled modes seen through one output are not
    A = np.array([[1.0, 0.01], [0.0, 1.0]])
    assert pbh_test(A, np.array([[1.0, 0.0]])).full_rank
    assert not pbh_test(A, np.array([[0.0, 1.0]])).full_rank
    assert not pbh_test(np.diag([0.5, 0.5]), np.array([[1.0, 1.0]])).full_rank
    with pytest.raises(ValueError, match="z_set"):
        pbh_test(A, np.eye(2), z_set="circle")


@pytest.fixture(scope="module")
def report():
    return observability_report(qsec.paper_setup())


def test_paper_example_condition_27_fails_but_pbh_holds(report):
    # FINDINGS: I + hA_i, A_fa, A_fs all have eigenvalue 1 -> (27) fails at every rule;
    # the direct PBH test (52) still has full rank, weakly (smallest singular value ~1e-7)
    s = report.summary()
    assert s["rules"] == 32
    assert s["condition_failures"]["c27"] == 32 and s["theorem2_holds_for"] == 0
    assert s["condition_failures"]["c26"] == 0 and s["condition_failures"]["c30"] == 0
    assert s["pbh_full_rank_for"] == 32
    assert 1e-9 < s["pbh_min_singular_value"] < 1e-5


def test_sensor_attack_on_positions_only_is_unobservable():
    # D = [5 5 5 0 0 0]: a constant f_s looks like a position offset (FINDINGS)
    s = qsec.paper_setup().with_changes(attacks__sensor_attack_gain=(5, 5, 5, 0, 0, 0))
    assert observability_report(s).summary()["pbh_full_rank_for"] == 0


def test_theorem2_can_hold():
    # Coefficients that do not sum to 1 move the attack-model eigenvalues off 1
    # (A_fa: 0.64, -0.14; A_fs: 0.41, -0.12, hand-computed roots of z^2 - c0 z - c1);
    # with a damped copy of the hover plant (eigenvalues 0.9 ... ) all five conditions hold.
    from qsec.model.fuzzy import hover_linearization
    s = qsec.paper_setup().with_changes(attacks__actuator_coefficients=(0.5, 0.1),
                                        attacks__sensor_coefficients=(0.3, 0.05),
                                        attacks__allow_unnormalized=True)
    A0, B0 = hover_linearization(s)
    c = theorem2_conditions(0.9 * (np.eye(12) + 0.01 * A0), 0.01 * B0, s)
    assert c["c27"] and c["holds"]
    # the paper's coefficients sum to 1: eigenvalue 1 shared with I + hA_0, (27) fails
    c = theorem2_conditions(np.eye(12) + 0.01 * A0, 0.01 * B0, qsec.paper_setup())
    assert c["c26"] and not c["c27"] and c["eig_distance_plant_fa"] < 1e-9
