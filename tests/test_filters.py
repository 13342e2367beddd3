"""The a priori H-infinity filter (qsec.design.hinf_filter_gain): every accepted level is achieved.

Observer (32) is a one-step predictor, so the level test must be the a priori one. The achieved
level of a returned gain is measured here independently of the filter's own Riccati equation:
by the discrete bounded-real lemma of the closed-loop error system (its own DARE) and by a
frequency sweep (a lower estimate of the squared H-infinity norm).
"""

import numpy as np
import pytest
import scipy.linalg as sla

from qsec import design
from qsec.certify.lifted import _weights
from qsec.model.models import design_models
from qsec.model.params import paper_setup


@pytest.fixture(scope="module")
def channel():
    """The estimation channel of the security design: (A_i for all rules, G, C, D, Q1^{1/2})."""
    setup = paper_setup()
    m = design_models(setup).security
    q1, _ = _weights(setup, m.n_states)
    return m.A, m.G[:, :23], m.C[0], m.D[:, :23], np.diag(np.sqrt(q1))


def _bounded_real(Acl, Bcl, Cz, level):
    """sup ||Cz e||^2 / ||w||^2 < level for e+ = Acl e + Bcl w (discrete bounded-real lemma).

    True iff Acl is Schur and X = Acl^T X Acl + Cz^T Cz + Acl^T X Bcl (level I - Bcl^T X Bcl)^-1
    Bcl^T X Acl has a stabilizing solution X >= 0 with level I - Bcl^T X Bcl > 0.
    """
    if np.abs(np.linalg.eigvals(Acl)).max() >= 1:
        return False
    try:
        X = sla.solve_discrete_are(Acl, Bcl, Cz.T @ Cz, -level * np.eye(Bcl.shape[1]))
    except (ValueError, np.linalg.LinAlgError):
        return False
    X = 0.5 * (X + X.T)
    if np.linalg.eigvalsh(X)[0] < -1e-9 * max(1.0, np.abs(X).max()):
        return False
    return np.linalg.eigvalsh(level * np.eye(Bcl.shape[1]) - Bcl.T @ X @ Bcl)[0] > 0


def _swept_level(Acl, Bcl, Cz, n_freq=300):
    """Largest squared gain of Cz (zI - Acl)^-1 Bcl on a frequency grid: a lower estimate."""
    T, Z = sla.schur(Acl, output="complex")
    Bt, Ct = Z.conj().T @ Bcl, Cz @ Z
    eye = np.eye(T.shape[0])
    # the error system's slow poles sit near z = 1 (radius 0.99): the grid is dense at low frequency
    return max(np.linalg.norm(Ct @ sla.solve_triangular(np.exp(1j * om) * eye - T, Bt), 2) ** 2
               for om in np.concatenate([[0.0], np.logspace(-7, np.log10(np.pi), n_freq)]))


@pytest.mark.parametrize("rule", [0, 2, 4, 10])
def test_every_accepted_level_is_achieved(channel, rule):
    # rules from the three clusters of levels (about 66, 12 and 40) and rule 4, which sets the
    # every-gain bound; levels at the bracket's feasible end (the near-optimal central filter)
    # and above it
    A, G, C, D, Cz = channel
    lo, hi = design.filter_level_bracket(A[rule], G, C, D, Cz, rel_tol=1e-4)
    assert design.hinf_filter_gain(A[rule], G, C, D, Cz, lo)[0] is None
    for level in (hi, 3.0 * hi):
        L, why = design.hinf_filter_gain(A[rule], G, C, D, Cz, level)
        assert L is not None, (rule, level, why)
        Acl, Bcl = A[rule] - L @ C, G - L @ D
        assert _bounded_real(Acl, Bcl, Cz, level), (rule, level)
        if level == hi:
            # at the optimum the central filter's norm is within 1e-6 of the level (measured:
            # 0.9999998 of it at rules 2, 4, 10): the sweep must not exceed it
            assert _swept_level(Acl, Bcl, Cz) <= level, (rule, level)


def test_a_posteriori_counterexample_rejected(channel):
    # Rule 4 at 65.708: accepted by the former (a posteriori, Schur-complement) test, whose central
    # gain achieves about 1.1e6 (measured by the sweep below). The a priori test rejects it.
    A, G, C, D, Cz = channel
    level = 65.708
    L, why = design.hinf_filter_gain(A[4], G, C, D, Cz, level)
    assert L is None and why.startswith("a priori condition fails"), why
    # the gain the a posteriori test returned (the same Riccati, the same central formula):
    # its error system misses the level by four orders of magnitude, so the rejection is right
    ny, nz = C.shape[0], Cz.shape[0]
    b = np.hstack([C.T, Cz.T])
    r = sla.block_diag(D @ D.T, -level * np.eye(nz))
    s = np.hstack([G @ D.T, np.zeros((A.shape[1], nz))])
    X = sla.solve_discrete_are(A[4].T, b, G @ G.T, r, s=s)
    Rt = r + b.T @ X @ b
    schur = Rt[ny:, ny:] - Rt[ny:, :ny] @ np.linalg.solve(Rt[:ny, :ny], Rt[:ny, ny:])
    assert np.linalg.eigvalsh(schur)[-1] < 0          # the a posteriori condition holds
    L_post = np.linalg.solve(Rt, b.T @ X @ A[4].T + s.T)[:ny].T
    swept = _swept_level(A[4] - L_post @ C, G - L_post @ D, Cz)
    assert swept > 1e4 * level


def test_filter_level_validated(channel):
    A, G, C, D, Cz = channel
    for bad in (0.0, -1.0, np.inf, np.nan):
        with pytest.raises(ValueError, match="rho"):
            design.hinf_filter_gain(A[0], G, C, D, Cz, bad)
