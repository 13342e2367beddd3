"""Parameter validation: every rule of the bad-input list raises ValueError naming the field."""

import math

import numpy as np
import pytest

from qsec.model.params import (AttackParams, HorizonParams, NetworkParams, QuadrotorParams,
                         ReferenceParams, paper_setup)


def test_paper_values():
    # Section V of the paper
    s = paper_setup()
    assert s.quadrotor.mass == 2.0 and s.quadrotor.gravity == 9.8
    assert s.quadrotor.inertia == (1.25, 1.25, 2.2)
    assert s.network.downlink_delay_probability == 0.05 == s.network.uplink_delay_probability
    assert s.attacks.actuator_coefficients == (0.9, 0.06, 0.03, 0.01)
    assert s.attacks.sensor_coefficients == (0.96, 0.02, 0.01, 0.01)
    assert s.h == 0.01 and s.horizon.steps == 6000 and s.lag == 3
    assert np.allclose(s.reference.reference_model_matrix, 0.05 * np.eye(12))
    assert s.weights.prescribed_attenuation == 10.0


@pytest.mark.parametrize("make, field", [
    (lambda: QuadrotorParams(mass=-1.0), "mass"),
    (lambda: QuadrotorParams(inertia=(1.0, -1.0, 1.0)), "inertia"),
    (lambda: QuadrotorParams(inertia=(1.0, 1.0)), "inertia"),
    (lambda: NetworkParams(downlink_delay_probability=1.5), "downlink_delay_probability"),
    (lambda: NetworkParams(uplink_delay_probability=-0.1), "uplink_delay_probability"),
    (lambda: NetworkParams(downlink_delay_bounds=(3, 1)), "downlink_delay_bounds"),
    (lambda: NetworkParams(uplink_delay_bounds=(0, 0.02)), "uplink_delay_bounds"),
    (lambda: AttackParams(actuator_coefficients=(0.9, 0.2, 0.0, 0.0)), "actuator_coefficients"),
    (lambda: AttackParams(sensor_coefficients=(0.5, 0.5)), "sensor_coefficients"),
    (lambda: AttackParams(sensor_attack_gain=(1.0, 2.0)), "sensor_attack_gain"),
    (lambda: ReferenceParams(reference_model_matrix=1.1 * np.eye(12)), "reference_model_matrix"),
    (lambda: ReferenceParams(reference_model_matrix=np.eye(3) * 0.1), "reference_model_matrix"),
    (lambda: HorizonParams(sampling_period=0.0), "sampling_period"),
    (lambda: HorizonParams(sampling_period=-0.01), "sampling_period"),
])
def test_bad_input_raises_naming_field(make, field):
    with pytest.raises(ValueError, match=field):
        make()


def test_unnormalized_coefficients_allowed_explicitly():
    a = AttackParams(actuator_coefficients=(0.5, 0.2, 0.0, 0.0),
                     sensor_coefficients=(0.5, 0.0, 0.0, 0.0), allow_unnormalized=True)
    assert math.isclose(sum(a.actuator_coefficients), 0.7)


def test_with_changes_and_hash():
    s = paper_setup()
    t = s.with_changes(network__uplink_delay_probability=0.2)
    assert t.network.uplink_delay_probability == 0.2
    assert s.network.uplink_delay_probability == 0.05
    assert s.hash() == paper_setup().hash() != t.hash()
    with pytest.raises(ValueError, match="no_such"):
        s.with_changes(network__no_such=1)
    with pytest.raises(ValueError, match="mass"):
        s.with_changes(quadrotor__mass=0.0)


def test_hash_of_numpy_scalars_equals_the_python_values():
    # a sweep grid from np.linspace gives np.float64 fields: the setup hashes (and so is
    # simulated, its signals cached by hash) like the one with the equal Python float
    base = paper_setup()
    a = base.with_changes(network__downlink_delay_probability=0.05)
    b = base.with_changes(network__downlink_delay_probability=np.float64(0.05))
    c = base.with_changes(network__downlink_delay_probability=np.float64(0.2))
    assert a.hash() == b.hash() == base.hash() != c.hash()
