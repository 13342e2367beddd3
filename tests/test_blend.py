"""The blended operators of the engine (issue 16) against the plain sum_i h_i M_i z: exact
form bit for bit against the sequential sum it replaced, low-rank form to 1e-12, on random
stacks and on the paper's observer models with random 32-rule gains."""

import numpy as np
import pytest

import qsec
from qsec.gains import load_design
from qsec.model import fuzzy
from qsec.model.augmented import augmented_models
from qsec.simulation.blend import BlendedOperator

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]


def random_bases(rng, count):
    """Fuzzy bases h(z) from random grades (the product structure of (24)), some saturated."""
    g2 = rng.random((count, 5))
    g2[rng.random((count, 5)) < 0.3] = 0.0           # saturated grades: many h_i = 0
    g2[rng.random((count, 5)) < 0.1] = 1.0
    return fuzzy.FuzzyBases(qsec.paper_setup()).from_grades(g2)


def plain_sum(w, stack, z):
    return np.einsum("ri,ipq,rq->rp", w, stack, z)


def sequential_sum(w, stack, z):
    """The blend before issue 16, written out: M_0 z, then the varying entries in column-major
    order, each blended over rules 1..M-1 in ascending order from 0.0."""
    S = np.asarray(stack, dtype=float)
    delta = S - S[0]
    cols, rows = np.nonzero((delta != 0).any(axis=0).T)
    out = np.empty((z.shape[0], S.shape[1]))
    for r in range(z.shape[0]):
        y = np.zeros(S.shape[1])
        for c in range(S.shape[2]):                   # dense, column by column
            y = y + S[0][:, c] * z[r, c]
        for e in range(rows.size):
            acc = 0.0
            for i in range(1, S.shape[0]):
                acc += w[r, i] * delta[i, rows[e], cols[e]]
            y[rows[e]] += acc * z[r, cols[e]]
        out[r] = y
    return out


@pytest.fixture(scope="module")
def observer_stacks():
    """[A_i, B_i, L_i] of the paper's augmented models with the shipped L and two kinds of
    32-rule L: random perturbations in every entry (full rank) and scaled copies (rank 1)."""
    setup = qsec.paper_setup()
    models = augmented_models(setup, attack_states=True)
    L = load_design(ROOT / "data" / "gains" / "ours_security", setup).L[0]
    rng = np.random.default_rng(11)
    random_L = L * (1.0 + 0.05 * rng.standard_normal((32,) + L.shape))
    scaled_L = L * (1.0 + 1e-3 * np.arange(32))[:, None, None]
    AB = np.concatenate([models.A, models.B], axis=2)
    return {name: np.concatenate([AB, Lg], axis=2)
            for name, Lg in (("common", np.broadcast_to(L, (32,) + L.shape)),
                             ("random", random_L), ("scaled", scaled_L))}


@pytest.mark.parametrize("compress", [False, True])
def test_random_stack_equals_plain_sum(compress):
    rng = np.random.default_rng(3)
    for p, q, varying in ((5, 7, 3), (32, 42, 60), (4, 44, 176)):
        stack = np.repeat(rng.normal(size=(1, p, q)), 32, axis=0)
        flat = rng.choice(p * q, size=varying, replace=False)
        stack.reshape(32, -1)[:, flat] += rng.normal(size=(32, varying))
        w = random_bases(rng, 20)
        z = rng.normal(size=(20, q))
        op = BlendedOperator(stack, compress=compress)
        expected = plain_sum(w, stack, z)
        scale = np.abs(stack).max() * np.abs(z).max() * q
        assert np.max(np.abs(op.apply(w, z) - expected)) <= 1e-12 * scale
        if not compress:
            assert np.array_equal(op.apply(w, z), sequential_sum(w, stack, z))


@pytest.mark.parametrize("kind", ["common", "random", "scaled"])
@pytest.mark.parametrize("compress", [False, True])
def test_paper_observer_models(observer_stacks, kind, compress):
    stack = observer_stacks[kind]
    rng = np.random.default_rng(5)
    w = random_bases(rng, 50)
    z = rng.normal(size=(50, stack.shape[2]))
    op = BlendedOperator(stack, compress=compress)
    got = op.apply(w, z)
    expected = plain_sum(w, stack, z)
    assert np.max(np.abs(got - expected)) <= 1e-12 * max(1.0, np.abs(expected).max())
    # the blended matrix itself, through unit vectors: entrywise against sum_i h_i M_i
    eye = np.eye(stack.shape[2])
    for r in range(3):
        blended = op.apply(np.repeat(w[r:r + 1], eye.shape[0], 0), eye).T
        assert np.max(np.abs(blended - np.einsum("i,ipq->pq", w[r], stack))) <= 1e-12
    if not compress:
        assert np.array_equal(got, sequential_sum(w, stack, z))
    # where the low-rank form is taken: scaled gains (rank 1 + the models), not random ones
    if compress and kind == "scaled":
        assert 0 < op.rank < 12 and op.truncation <= 1e-13 * np.abs(stack).max()
    if compress and kind == "random":
        assert op.basis.shape[1] == 0                # full rank: the exact form


def test_common_stack_has_the_models_entries_only(observer_stacks):
    # 16 distinct models, differing in the rows the premises touch (velocities and rates)
    op = BlendedOperator(observer_stacks["common"])
    assert op.varying and op.entries == 9
    assert set(op.varying_rows.tolist()) <= {1, 3, 5, 7, 9, 11}
    assert not BlendedOperator(observer_stacks["common"][:1]).varying


def test_premise_form_for_gains_scheduled_on_phi_theta():
    # PDC gains as shipped (qsec.design.pdc: rule i uses the gains of rule i & 0b01010, i.e.
    # they depend on the phi and theta grades only): the premise form blends them with the
    # 4 marginal weights of (phi, theta) instead of the 32 bases, to 1e-12 of the plain sum
    rng = np.random.default_rng(8)
    K = rng.normal(size=(32, 4, 44))
    stack = K[np.arange(32) & 0b01010]
    op = BlendedOperator(stack, compress=True)
    assert op.form == "premise" and op.groups[:, 0].tolist() == [0b01010]
    assert op.rank == 3                                   # 3 terms per entry (rule 0 is the base)
    exact = BlendedOperator(stack)
    assert exact.form == "exact"
    # hand-counted, 176 entries, all varying: base product + blend + blended entries
    assert exact.multiply_adds == 176 * (1 + 31 + 1)
    assert op.multiply_adds == 176 * (1 + 3 + 1)
    g2 = rng.random((40, 5))
    g2[rng.random((40, 5)) < 0.3] = 0.0
    w = fuzzy.FuzzyBases(qsec.paper_setup()).from_grades(g2)
    z = rng.normal(size=(40, 44))
    expected = plain_sum(w, stack, z)
    tol = 1e-12 * max(1.0, np.abs(expected).max())
    assert np.max(np.abs(op.apply(w, z, grades=g2) - expected)) <= tol
    assert np.max(np.abs(op.apply(w, z) - expected)) <= tol   # grades from the marginals of w


def test_premise_masks_name_the_premises_an_entry_depends_on():
    # entry (0, 0) varies with z2 only (premise 0, bit 16), entry (1, 2) with phi' and theta'
    # (bits 4 and 1), entry (2, 1) with all five: three groups, the last blended over all rules
    rules = np.arange(32)
    stack = np.zeros((32, 3, 3))
    stack[:, 0, 0] = (rules >> 4 & 1) * 2.0
    stack[:, 1, 2] = (rules >> 2 & 1) * 1.0 + (rules & 1) * 0.5 + (rules & 5 == 5) * 0.25
    stack[:, 2, 1] = rules * 1e-3 + 1.0
    op = BlendedOperator(stack, compress=True)
    groups = {int(g[0]): (int(g[2] - g[1]), int(g[3])) for g in op.groups}
    # hand-counted costs: premise 41 (1 + 2, 3 + 4, 31), low rank 105 (rank 3), exact 93
    assert op.form == "premise" and groups == {16: (1, 2), 5: (1, 4), 31: (1, 32)}
    rng = np.random.default_rng(9)
    g2 = rng.random((10, 5))
    w = fuzzy.FuzzyBases(qsec.paper_setup()).from_grades(g2)
    z = rng.normal(size=(10, 3))
    assert np.max(np.abs(op.apply(w, z, grades=g2) - plain_sum(w, stack, z))) <= 1e-13


def test_stack_of_another_rule_count_is_refused():
    # M must be 1 or 2^P (the product grades of P premises)
    with pytest.raises(ValueError, match="stack"):
        BlendedOperator(np.zeros((24, 3, 3)))
    with pytest.raises(ValueError, match="stack"):
        BlendedOperator(np.zeros((0, 3, 3)))


def test_six_premises_blend_like_the_plain_sum():
    """64 rules (the yaw premise, FuzzyParams.yaw_points): premise masks of six bits, the
    exact and premise forms equal the plain sum sum_i h_i M_i z (hand-built stack)."""
    setup = qsec.paper_setup().with_changes(fuzzy__yaw_points=(0.0, np.pi / 2))
    rng = np.random.default_rng(4)
    base = rng.normal(size=(3, 4))
    stack = np.repeat(base[None], 64, axis=0)
    rules = np.arange(64)
    stack[:, 0, 0] += np.where(rules & 1, 0.5, -0.25)             # psi only (bit 0)
    stack[:, 1, 2] += np.where(rules & 0b010000, 0.1, 0.0) * np.where(rules & 1, 2.0, 1.0)
    stack[:, 2, 3] += rng.normal(size=64)                          # every premise
    g2 = rng.random((7, 6))
    w = fuzzy.FuzzyBases(setup).from_grades(g2)
    z = rng.normal(size=(7, 4))
    for compress in (False, True):
        op = BlendedOperator(stack, compress=compress)
        assert op.n_premises == 6 and op.full_mask == 63
        assert np.max(np.abs(op.apply(w, z, grades=g2) - plain_sum(w, stack, z))) <= 1e-13
    op = BlendedOperator(stack, compress=True)
    assert op.form == "premise"
    assert sorted(int(g[0]) for g in op.groups) == [0b000001, 0b010001, 63]
