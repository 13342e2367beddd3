"""One implementation of the premise grades: the compiled kernels of ``qsec.model.fuzzy``
(run by FuzzyBases and, compiled into the step loop, by the simulator) against the numpy
vectorized form of the same formula, bit for bit, on many random points."""

import numpy as np
import pytest

import qsec
from qsec.model import fuzzy
from qsec.simulation import kernel


def _random_premises(bases, rng, count):
    """Premise values inside, at and outside the operating points (grades 0, 1 and between)."""
    lo, span = bases.lower, 1.0 / bases.inverse_span
    z = lo + span * rng.uniform(-0.5, 1.5, size=(count, lo.size))
    corners = rng.integers(0, 2, size=(count // 10, lo.size))
    z[:corners.shape[0]] = lo + span * corners                  # exactly at the points
    z[-5:] = lo + span * rng.uniform(0, 1, size=(5, lo.size)) * 1e-300
    return z


def _numpy_grades(bases, z):
    """The numpy form of the grades, as FuzzyBases computed them before the kernels."""
    return np.clip((np.asarray(z, dtype=float) - bases.lower) * bases.inverse_span, 0.0, 1.0)


def _same_bits(a, b):
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


@pytest.fixture(scope="module")
def all_bases():
    """The paper's bases, and the same with a first operating point at 0 (signed zeros)."""
    paper = fuzzy.FuzzyBases(qsec.paper_setup())
    zero_lower = fuzzy.FuzzyBases(qsec.paper_setup())
    zero_lower.lower = zero_lower.lower.copy()
    zero_lower.lower[0] = 0.0
    return [paper, zero_lower]


def test_kernel_grades_and_bases_equal_the_numpy_form(all_bases):
    rng = np.random.default_rng(0)
    for bases in all_bases:
        z = _random_premises(bases, rng, 100_000)
        z[:20, 0] = -0.0                                      # -0.0 kept by np.clip and the kernel
        z[20:25, 2] = np.nan
        g_np = _numpy_grades(bases, z)
        assert _same_bits(bases.grades(z), g_np)
        h_np = bases.vectorized_from_grades(g_np)
        assert _same_bits(bases.from_grades(g_np), h_np)
        assert _same_bits(bases(z), h_np)
        assert _same_bits(bases(z[:7].reshape(7, 1, 5)), h_np[:7, None])
        g_any = rng.uniform(0, 1, size=(50_000, 5))           # blended grades (certify)
        assert _same_bits(bases.from_grades(g_any), bases.vectorized_from_grades(g_any))


def test_engine_bases_equal_fuzzy_bases(all_bases):
    """The wrapper compiled in ``qsec.simulation.kernel`` (as the step loop uses bases_at)."""
    rng = np.random.default_rng(1)
    for bases in all_bases:
        premises = np.array(fuzzy.PREMISE_INDICES, dtype=np.int64)
        X = rng.normal(size=(2000, 12))
        X[:, premises] = _random_premises(bases, rng, 2000)
        expected = bases(fuzzy.premise_variables(X))
        w = np.zeros(fuzzy.N_RULES)
        for x, h in zip(X, expected):
            kernel.fuzzy_bases(x, premises, np.array(bases.lower), np.array(bases.inverse_span), w)
            assert _same_bits(w, h)


def test_memberships_are_fuzzy_bases():
    setup = qsec.paper_setup()
    z = _random_premises(fuzzy.FuzzyBases(setup), np.random.default_rng(3), 1000)
    assert _same_bits(fuzzy.memberships(z, setup), fuzzy.FuzzyBases(setup)(z))


def test_extended_precision_takes_the_numpy_form():
    bases = fuzzy.FuzzyBases(qsec.paper_setup())
    g = np.random.default_rng(2).uniform(0, 1, size=(100, 5))
    h_ld = bases.from_grades(g.astype(np.longdouble))
    assert h_ld.dtype == np.longdouble
    assert np.array_equal(h_ld, bases.vectorized_from_grades(g.astype(np.longdouble)))
    assert np.allclose(h_ld.astype(float), bases.from_grades(g), rtol=1e-15, atol=0)
