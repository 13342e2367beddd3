"""The floating-point prover on both sides of its boundary (issue 26, item 1).

Every other test hands the prover certificates that hold by a wide margin, so a prover that
accepts too much passes them. Here the matrices sit next to the boundary and their spectra are
known exactly, so that each of these mutations of :mod:`qsec.ts.proof` fails a test:

* Rump's Cholesky shift of ``verified_positive_definite`` halved (the rounding part, or all of
  it with the radius): ``test_shift_is_not_smaller_than_rumps``, ``test_radius_is_honoured``;
* ``assembly_error_bound`` halved: ``test_margin_inside_the_rounding_bound_is_refused``;
* ``verify_certificate`` taking P > 0 as proven: ``test_indefinite_P_is_refused``.

Reference values: exact constructions checked in rational arithmetic (``fractions``), the
shift formula of Rump, BIT 46 (2006) 433-452 (INTLAB ``isspd``) as stated in
``verified_positive_definite``'s docstring, Demmel's condition for floating-point Cholesky
(Higham, 'Accuracy and Stability of Numerical Algorithms', 2nd ed., Thm 10.7) and the
rounding bound gamma_k of Higham Sec. 3.1/3.5, all hand-computed below.
"""

from fractions import Fraction

import numpy as np
import pytest

from qsec.certify import LiftedLoop
from qsec.ts.proof import verified_positive_definite, verify_certificate

U = 2.0 ** -53                  # unit roundoff of IEEE double


def gamma(k):
    """gamma_k = k u / (1 - k u) (Higham Sec. 3.1)."""
    return k * U / (1 - k * U)


# ------------------------------------------------------------------ verified_positive_definite

def rank_one(n, m, lam, scale=1.0):
    """scale (I - (1 - lam) w w^T), w = 2^-m on the last 4^m coordinates (||w|| = 1).

    Its eigenvalues are exactly scale and scale * lam (along w): every entry is checked to
    be stored without rounding. lam must be a multiple of 2 u 4^m with |lam| < 1/2.
    """
    s = 4 ** m
    assert s <= n and abs(lam) < 0.5 and Fraction(lam) / (2 * s * Fraction(U)) % 1 == 0
    w = np.zeros(n)
    w[n - s:] = 2.0 ** -m
    A = scale * (np.eye(n) - (1 - lam) * np.outer(w, w))
    one_minus = 1 - Fraction(lam)
    ww = Fraction(2.0 ** -m) ** 2
    exact = {(n - 1, n - 1): 1 - one_minus * ww, (n - 1, n - 2): -one_minus * ww,
             (0, 0): Fraction(1 if s < n else 0) + (0 if s < n else 1 - one_minus * ww),
             (0, n - 1): 0 if s < n else -one_minus * ww}
    for (i, j), ref in exact.items():
        assert Fraction(A[i, j]) == scale * ref, (i, j)
    assert len(np.unique(A)) <= 4                   # no other value: the checks cover all
    return A


def rump_shift(A):
    """The shift of ``verified_positive_definite`` for an A whose equilibrator is 1:
    c = (sum_i (t_i + 3) u a_ii) (1 + 1e-6) + 4 u max a_ii, t_i = i (dense rows)."""
    a = np.diag(A)
    return float(np.sum((np.arange(len(a)) + 3) * U * a)) * (1 + 1e-6) + 4 * U * a.max()


def demmel(n):
    """n gamma_{n+1} / (1 - gamma_{n+1}): floating-point Cholesky of a symmetric X with unit
    diagonal succeeds if lambda_min(X) exceeds it and fails if lambda_min(X) is below minus it
    (Higham Thm 10.7). Here the diagonal of A - c I is at most 1, so lambda_min(A) - c - u
    above it is enough (u: the rounding of the subtraction)."""
    return n * gamma(n + 1) / (1 - gamma(n + 1))


def grid(n, m, x):
    """The smallest allowed eigenvalue (multiple of 2 u 4^m) >= x."""
    q = 2 * U * 4 ** m
    return float(np.ceil(x / q) * q)


SIZES = [(5, 1), (50, 2), (200, 3)]                 # (n, m): w spread over 4^m coordinates
SCALES = [4.0 ** -15, 1.0, 2.0, 4.0 ** 15]          # powers of two: exact, undone by the scaling


@pytest.mark.parametrize("n,m", SIZES)
def test_negative_eigenvalue_is_always_refused(n, m):
    # Rump's theorem: a completed Cholesky of A - c I proves A > 0, so no matrix with an
    # eigenvalue -eps < 0 may pass, from eps = 2 u 4^m (the smallest here) to eps = 1/4
    # (each refusal costs a failed Cholesky factorization; a few scales suffice)
    c = rump_shift(rank_one(n, m, 0.0))
    for eps in [grid(n, m, 1e-300), grid(n, m, c / 2), grid(n, m, 10 * c), 0.25]:
        for scale in SCALES[1:]:
            A = rank_one(n, m, -eps, scale)
            assert not verified_positive_definite(A), (n, eps / U, scale)
        # and no radius helps
        assert not verified_positive_definite(rank_one(n, m, -eps), radius=2.0 ** -30)


@pytest.mark.parametrize("n,m", SIZES)
def test_positive_eigenvalue_above_the_bound_is_accepted(n, m):
    # accepted wherever Demmel's condition holds for A - c I: lambda_min(A) >= c + n
    # gamma_{n+1} / (1 - gamma_{n+1}) + u; from just above that to 1/4
    c = rump_shift(rank_one(n, m, 0.0))
    bound = c + demmel(n) + U
    for eps in [grid(n, m, bound), grid(n, m, 2 * bound), grid(n, m, 100 * bound), 0.25]:
        for scale in SCALES:
            assert verified_positive_definite(rank_one(n, m, eps, scale)), (n, eps / U, scale)


@pytest.mark.parametrize("n,m", SIZES)
def test_shift_is_not_smaller_than_rumps(n, m):
    # lambda_min = 3/4 c: positive definite, but A - c I is not, so the proof with Rump's
    # shift c must refuse it; a shift of c/2 leaves A - c/2 I positive definite (lambda_min
    # c/4) and would accept it. Not a theorem for the refusal (c/4 is below Demmel's n
    # gamma_{n+1}), a measurement: for these matrices the floating-point Cholesky is nearly
    # exact, acceptance starts within 6 % above c (n = 5 ... 256)
    c = rump_shift(rank_one(n, m, 0.0))
    q = 2 * U * 4 ** m
    lam = np.floor(0.75 * c / q) * q                # the allowed eigenvalue at or below 3/4 c
    assert c / 2 < lam < c                          # n = 5: 16 u, c = 23.5 u
    A = rank_one(n, m, lam)
    assert np.linalg.eigvalsh(A)[0] > 0             # it is positive definite
    assert not verified_positive_definite(A)
    # while just above c it is proven (the test above asks this only above Demmel's bound)
    assert verified_positive_definite(rank_one(n, m, grid(n, m, 1.25 * c)))


@pytest.mark.parametrize("scale", SCALES)
def test_radius_is_honoured(scale):
    # lambda_min = 1/16 exactly: every A + E with ||E|| <= r is positive definite iff
    # r < 1/16. A radius just above 1/16 must be refused, one well below accepted; the radius
    # is given for A and scaled with it
    n, m = 50, 2
    lam = 2.0 ** -4
    A = rank_one(n, m, lam, scale)
    assert not verified_positive_definite(A, radius=scale * lam * (1 + 2.0 ** -10))
    assert not verified_positive_definite(A, radius=scale * 2 * lam)
    c = rump_shift(rank_one(n, m, lam))
    assert verified_positive_definite(A, radius=scale * (lam - c - demmel(n) - U) * 0.99)
    assert verified_positive_definite(A, radius=scale * lam / 2)


def test_bad_arguments():
    A = rank_one(5, 1, 0.25)
    with pytest.raises(ValueError, match="symmetric"):
        verified_positive_definite(np.triu(A))
    assert not verified_positive_definite(A, radius=np.nan)
    assert not verified_positive_definite(A, radius=-1.0)
    B = A.copy()
    B[0, 0] = np.inf
    assert not verified_positive_definite(B)


# -------------------------------------------------------------------------- verify_certificate

def small_loop(A, B, probabilities=(1.0,), W=None, Cz=None, h=0.0):
    """A LiftedLoop by hand: A (V, T, N, N) or (N, N), B (V, T, N, nw) or (N, nw)."""
    A, B = np.asarray(A, dtype=float), np.asarray(B, dtype=float)
    T = len(probabilities)
    if A.ndim == 2:
        A = np.broadcast_to(A, (1, T) + A.shape).copy()
    if B.ndim == 2:
        B = np.broadcast_to(B, (A.shape[0], T) + B.shape).copy()
    N, nw = A.shape[-1], B.shape[-1]
    return LiftedLoop(A=A, B=B, W=np.zeros((N, N)) if W is None else np.asarray(W, float),
                      Cz=np.zeros((1, N)) if Cz is None else np.asarray(Cz, float),
                      probabilities=np.asarray(probabilities, dtype=float),
                      modes=[(t, 0) for t in range(T)], vertices=np.arange(A.shape[0]),
                      h=float(h), slices={}, input_names=tuple(f"w{i}" for i in range(nw)),
                      attack_states=False)


def test_wide_margin_is_accepted_in_every_mode():
    # 3 states, 2 inputs, 2 delay modes, 2 vertices, P = I, rho = 1: ||[A_t B_t]|| = 0.6 and
    # small W, C_z give Phi_v <= 0.36 + h 0.04 + ||C_z||^2 - 1 < -0.5 (hand bound)
    rng = np.random.default_rng(26)
    M = rng.standard_normal((2, 2, 3, 5))
    M *= 0.6 / np.linalg.norm(M, ord=2, axis=(2, 3))[..., None, None]
    W = 0.2 * np.eye(3)
    Cz = 0.1 * rng.standard_normal((2, 3)) / np.sqrt(3)
    loop = small_loop(M[..., :3], M[..., 3:], probabilities=(0.75, 0.25), W=W, Cz=Cz, h=0.5)
    for kw in ({}, {"congruence": "P"}, {"precision": "extended"}):
        chk = verify_certificate(loop, np.eye(3), 1.0, **kw)
        assert chk.passed and chk.P_verified and chk.verified.all(), kw
        assert np.all(chk.equilibrated_relative < -0.1)
    # rho too small for the input block (rho I - sum p B^T B < 0 at some vertex): refused
    assert not verify_certificate(loop, np.eye(3), 0.01).passed


def test_margin_inside_the_rounding_bound_is_refused():
    # A = diag(a, 1/2), a = 1 - 10 u, P = I, rho = 1: the computed Phi_11 = fl(a^2) - 1 is
    # -20 u exactly (fl(a^2) = 1 - 20 u, the subtraction is exact); the true one is
    # -20 u + 100 u^2. The rounding bound of that entry (Higham Sec. 3.5, as
    # assembly_error_bound states it) is gamma_k (a^2 + 1), k = 2 (N + nw) + T + 8 = 15:
    # about 30 u. The margin is between half the bound and the bound, so it must be refused
    # (a prover with half the bound would accept it); with a = 1 - 24 u (margin 48 u) it is
    # proven.
    B = np.array([[0.0], [0.25]])
    k = 2 * (2 + 1) + 1 + 8
    for j, proven in [(10, False), (24, True), (2, False)]:
        a = 1 - j * U
        loop = small_loop(np.diag([a, 0.5]), B)
        margin = 1 - Fraction(a) ** 2
        bound = gamma(k) * (a * a + 1) * (1 + 1e-10)
        if j == 10:
            assert bound / 2 < margin < bound        # the case this test is about
        chk = verify_certificate(loop, np.eye(2), 1.0)
        assert chk.verified[0] == proven and chk.passed == proven, j
        assert chk.P_verified
        assert chk.equilibrated_max_eigenvalue[0] < 0        # it looks negative definite
    # in extended precision the bound is 2^11 smaller and the margin 20 u is proven
    loop = small_loop(np.diag([1 - 10 * U, 0.5]), B)
    assert verify_certificate(loop, np.eye(2), 1.0, precision="extended").passed


# A = fl(R1 diag(1, 1/2) R2^T), two rotations: A^T A - I has an eigenvalue near 0, whose sign
# is decided by the rounding of A's stored entries (found by a seeded search; checked below)
A_INDEFINITE = np.array([[float.fromhex("0x1.25833ab925cb4p-1"),
                          float.fromhex("0x1.55787b209797ep-2")],
                         [float.fromhex("-0x1.9bb3be0fc03b7p-1"),
                          float.fromhex("0x1.9e27c4c5640bcp-2")]])


def test_phi_negative_only_in_floating_point_is_refused():
    # P = I: Phi = blockdiag(A^T A - I, -rho). Its computed eigenvalues are all negative, but
    # in exact rational arithmetic det(A^T A - I) < 0: Phi is indefinite. And the loop with
    # A = I is exactly singular (Phi_11 = 0). Both must be refused.
    Af = [[Fraction(x) for x in row] for row in A_INDEFINITE]
    G = [[sum(Af[r][i] * Af[r][j] for r in range(2)) - (i == j) for j in range(2)]
         for i in range(2)]
    assert G[0][0] * G[1][1] - G[0][1] * G[1][0] < 0            # hand-checked: indefinite
    loop = small_loop(A_INDEFINITE, np.zeros((2, 1)))
    for kw in ({}, {"congruence": "P"}, {"relative_margin": 0.0}):
        chk = verify_certificate(loop, np.eye(2), 1.0, **kw)
        assert chk.equilibrated_max_eigenvalue[0] < 0            # looks negative definite
        assert not chk.passed and not chk.verified[0], kw
    singular = small_loop(np.eye(2), np.zeros((2, 1)), probabilities=(0.5, 0.5))
    assert not verify_certificate(singular, np.eye(2), 1.0, relative_margin=0.0).passed


def test_indefinite_P_is_refused():
    # Q = [[1, 1], [1, -1]] / sqrt 2: Q diag(l) Q^T = [[l1 + l2, l1 - l2], [l1 - l2, l1 + l2]] / 2
    # is exact for these l. P = Q diag(1, -2^-20) Q^T (positive diagonal, one eigenvalue
    # -2^-20) and A = Q diag(1/2, 2) Q^T (unstable): Phi = Q diag(-3/4, -3 2^-20) Q^T (+) -1 is
    # negative definite by a wide margin, so only the proof of P > 0 can refuse it
    e = 2.0 ** -20
    P = 0.5 * np.array([[1 - e, 1 + e], [1 + e, 1 - e]])
    A = 0.5 * np.array([[2.5, -1.5], [-1.5, 2.5]])
    assert Fraction(P[0, 0]) + Fraction(P[0, 1]) == 1          # eigenvalue 1 along (1, 1)
    assert Fraction(P[0, 0]) - Fraction(P[0, 1]) == -e         # -2^-20 along (1, -1)
    loop = small_loop(A, np.zeros((2, 1)), probabilities=(0.5, 0.5))
    chk = verify_certificate(loop, P, 1.0)
    assert chk.verified.all()                        # Phi < 0 is proven
    assert not chk.P_verified and not chk.passed     # but P is not positive definite
    # A is unstable, so no P > 0 can certify it: with P = I (Phi_11 block A^T A - I has the
    # eigenvalue 3) it is refused too
    assert not verify_certificate(loop, np.eye(2), 1.0).passed
    with pytest.raises(ValueError, match="P: must be positive definite"):
        verify_certificate(loop, P, 1.0, congruence="P")


def test_one_failing_vertex_fails_the_certificate():
    # two vertices: one contracting (a = 1/2), one on the boundary inside the rounding bound
    # (a = 1 - 10 u, see above): the certificate fails, and says at which vertex
    a = np.array([[[[0.5, 0.0], [0.0, 0.5]]], [[[1 - 10 * U, 0.0], [0.0, 0.5]]]])
    b = np.zeros((2, 1, 2, 1))
    chk = verify_certificate(small_loop(a, b), np.eye(2), 1.0)
    assert list(chk.verified) == [True, False] and not chk.passed
