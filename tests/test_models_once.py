"""Models built once: one design call linearizes the plant at the 32 operating points once.

Every model of a design (the augmented models of both observers, the stand-in's hover models,
every lifted loop of the certificate) comes from one :class:`qsec.model.models.DesignModels`.
The counter wraps :func:`qsec.model.fuzzy.local_linearizations`, which
:mod:`qsec.model.models` and :mod:`qsec.model.augmented` call through the module attribute.
Before models were passed down, one reduced security design linearized 5 times (the H-infinity
variant 13 times, the conventional design 3 times).
"""

import collections

import pytest

from qsec import design
from qsec.model import fuzzy
from qsec.model.models import design_models
from qsec.model.params import FuzzyParams, paper_setup

RULES = [10, 11]
CERTIFY = {"relative_margin": 0.0, "target_factor": 1.25, "mismatch": None}


@pytest.fixture(scope="module")
def small_setup():
    # the reduced instance of tests/test_design.py: d = 0 and the printed operating-point box
    return paper_setup().with_changes(attacks__actuator_coefficients=(1.0,),
                                      attacks__sensor_coefficients=(1.0,),
                                      fuzzy=FuzzyParams.printed())


@pytest.fixture
def builds(monkeypatch):
    """Setup hash -> number of calls of fuzzy.local_linearizations."""
    counts = collections.Counter()
    original = fuzzy.local_linearizations

    def counted(setup):
        counts[setup.hash()] += 1
        return original(setup)

    monkeypatch.setattr(fuzzy, "local_linearizations", counted)
    return counts


def test_security_design_linearizes_once(small_setup, builds):
    res = design.security_design(small_setup, vertices=RULES, grid=design.QUICK_GRID,
                                 max_eval=300, kalman_weights=design.PREVIOUS_OBSERVER_WEIGHTS,
                                 lqr_weights="standin", certify_options=CERTIFY)
    assert res.ok, getattr(res, "reason", "")
    assert dict(builds) == {small_setup.hash(): 1}


def test_hinf_security_design_linearizes_once(small_setup, builds):
    res = design.security_design(small_setup, vertices=RULES, grid=design.QUICK_GRID,
                                 max_eval=300, observer="hinf", certify_options=CERTIFY)
    assert res.ok, getattr(res, "reason", "")
    assert dict(builds) == {small_setup.hash(): 1}


def test_conventional_design_linearizes_once(small_setup, builds):
    res = design.conventional_design(small_setup, vertices=RULES, max_eval=300,
                                     certify_options={"relative_margin": 0.0,
                                                      "target_factor": 1.25})
    assert res.ok, getattr(res, "reason", "")
    assert dict(builds) == {small_setup.hash(): 1}


def test_given_models_are_not_rebuilt(small_setup, builds):
    models = design_models(small_setup)
    assert dict(builds) == {small_setup.hash(): 1}
    out = design.architecture_lower_bound(small_setup, rules=RULES, models=models)
    assert out["lower_bound"] > 0
    res = design.conventional_design(small_setup, vertices=RULES, max_eval=300, models=models,
                                     certify_options={"relative_margin": 0.0,
                                                      "target_factor": 1.25})
    assert res.ok, getattr(res, "reason", "")
    assert dict(builds) == {small_setup.hash(): 1}


def test_models_of_another_setup_are_refused(small_setup):
    models = design_models(paper_setup())
    with pytest.raises(ValueError, match="another setup"):
        design.conventional_design(small_setup, vertices=RULES, models=models)
    with pytest.raises(ValueError, match="another setup"):
        design.architecture_lower_bound(small_setup, rules=[0], models=models)
