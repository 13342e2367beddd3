"""The delay-aware observer of the networked loop, ``qsec.ts.pdc_delayed_filter`` (issue 23).

Reference values are independent of the function: the mean-square spectral radius
rho(sum_t p_t A_t (x) A_t) of the loop re-assembled by ``networked_loop``, and the common-P
level of ``networked_certificate`` scanned over a grid of scalar gains (hand-set examples).
"""

import control
import numpy as np
import pytest

from qsec.ts import LmiError, TSModel, networked_certificate, networked_loop, pdc_delayed_filter


def scalar(a):
    m = TSModel([control.ss([[a]], [[1.0]], [[1.0]], [[0.0]], 1.0)])
    K = control.dlqr(a, 1.0, 1.0, 1.0)[0][None]
    L_kalman = control.dlqe(a, 1.0, 1.0, 1.0, 0.01)[0][None]
    return m, K, L_kalman


def net(uplink, downlink=(0.0, 0, 0)):
    return dict(Bw=[[1.0, 0.0]], Dw=[[0.0, 0.1]], Cz=[[1.0]], uplink=uplink, downlink=downlink)


def ms_radius(m, K, L, law):
    lp = networked_loop(m, K, L, **law)
    return max(float(max(abs(np.linalg.eigvals(
        sum(q * np.kron(a, a) for q, a in zip(lp.probabilities, lp.A[v]))))))
        for v in range(lp.n_vertices))


def test_delay_free_gain_fails_where_the_delay_aware_one_holds():
    # x+ = 1.5 x + u, half the measurements 1 or 2 samples late: Kalman gain 1.485
    m, K, L0 = scalar(1.5)
    law = net((0.5, 1, 2))
    assert ms_radius(m, K, L0, law) == pytest.approx(1.196, abs=1e-3)
    L, gamma, P, info = pdc_delayed_filter(m, K, **law)
    assert ms_radius(m, K, L, law) < 1
    cert = networked_certificate(networked_loop(m, K, L, **law))
    assert cert.proven and cert.rho_lmi == pytest.approx(gamma ** 2, rel=1e-4)
    assert all(i.ok for i in info) and "uplink (0.5, 1, 2)" in info[-1].problem


def test_level_matches_the_best_gain_of_a_grid():
    # the certificate's level over a grid of gains (step 0.02): minimum 50.4225 at L = 0.76-0.78;
    # the descent stops when a step gains less than rtol = 1e-4: within 0.1 % of it
    m, K, _ = scalar(1.2)
    law = net((0.5, 1, 2))
    grid = np.arange(0.6, 1.0001, 0.02)
    levels = [networked_certificate(networked_loop(m, K, [[[g]]], **law)).rho_lmi for g in grid]
    L, gamma, P, info = pdc_delayed_filter(m, K, **law)
    assert gamma ** 2 <= min(levels) * (1 + 1e-3)
    assert gamma ** 2 == pytest.approx(50.4275, rel=1e-3)     # measured, this implementation
    assert L[0, 0, 0] == pytest.approx(0.766, abs=0.01)


def test_never_worse_than_its_start():
    m, K, L0 = scalar(1.2)
    for law in (net((0.0, 0, 0)), net((0.2, 1, 2), downlink=(0.2, 1, 1))):
        start = networked_certificate(networked_loop(m, K, L0, **law)).rho_lmi
        _, gamma, _, _ = pdc_delayed_filter(m, K, L0=L0, **law)
        assert gamma ** 2 <= start * (1 + 1e-6)


def test_unstabilizable_law_is_an_error_naming_the_lmi():
    # no scalar gain stabilizes: the grid minimum of the radius is 1.039 (at L = 0.525)
    m, K, _ = scalar(1.5)
    law = net((0.5, 1, 3))
    assert min(ms_radius(m, K, [[[g]]], law) for g in np.linspace(0, 2, 81)) > 1.03
    with pytest.raises(LmiError, match="delay-aware observer LMI .*continuation stalled"):
        pdc_delayed_filter(m, K, **law)


def test_two_rules_pdc_gains_and_certificate():
    A1, A2 = [[1.0, 0.1], [0.0, 1.0]], [[1.0, 0.1], [-0.3, 0.95]]
    B, C = [[0.0], [0.1]], [[1.0, 0.0]]
    m = TSModel([control.ss(A, B, C, 0, 0.1) for A in (A1, A2)])
    K = np.stack([control.dlqr(A, B, np.eye(2), 1.0)[0] for A in (A1, A2)])
    law = dict(Bw=[[0.1, 0.0], [0.1, 0.0]], Dw=[[0.0, 0.1]], Cz=np.eye(2),
               uplink=(0.3, 1, 2), downlink=(0.1, 1, 1))
    L, gamma, P, info = pdc_delayed_filter(m, K, **law)
    assert L.shape == (2, 2, 1)
    cert = networked_certificate(networked_loop(m, K, L, **law))
    assert cert.proven and cert.rho_lmi == pytest.approx(gamma ** 2, rel=1e-4)
    Lc, gc, _, _ = pdc_delayed_filter(m, K, common=True, **law)
    assert Lc.shape == (1, 2, 1) and gamma <= gc * (1 + 1e-3)


@pytest.mark.parametrize("kwargs, match", [
    (dict(max_steps=0), "max_steps"),
    (dict(rtol=-1.0), "rtol"),
    (dict(L0=np.ones((2, 1, 1))), "L0"),
    (dict(uplink=(1.5, 1, 2)), "uplink"),
    (dict(Dw=[[0.0]]), "Dw"),
])
def test_bad_input_names_the_argument(kwargs, match):
    m, K, _ = scalar(1.2)
    law = {**net((0.5, 1, 2)), **kwargs}
    with pytest.raises(ValueError, match=match):
        pdc_delayed_filter(m, K, **law)


def test_rule_dependent_output_matrix_is_refused():
    m = TSModel([control.ss([[0.9]], [[1.0]], [[c]], [[0.0]], 1.0) for c in (1.0, 2.0)])
    with pytest.raises(ValueError, match="one output matrix C"):
        pdc_delayed_filter(m, [[[0.5]]], **net((0.5, 1, 2)))


# ----------------------------------------------------------------------------- networked_design

def test_networked_design_carries_both_laws_and_certifies():
    from qsec.ts import networked_design
    m, _, _ = scalar(1.2)
    law = net((0.5, 1, 2), downlink=(0.2, 1, 1))
    d = networked_design(m, [[1.0]], [[1.0]], **law)
    assert d.delays == {"controller": "delay-aware", "observer": "delay-aware"} and d.proven
    again = networked_certificate(networked_loop(m, d.K, d.L, **law))     # the same loop
    assert again.rho == pytest.approx(d.certificate.rho, rel=1e-6)
    assert ms_radius(m, d.K, d.L, law) < 1


def test_networked_design_names_the_delay_free_fallbacks():
    from qsec.ts import networked_design
    # no observer gain stabilizes this uplink law (test above): the delay-free filter is
    # named, and the loop has no certificate (its level LMI is infeasible), with the reason
    m, _, _ = scalar(1.5)
    d = networked_design(m, [[1.0]], [[1.0]], **net((0.5, 1, 3)))
    assert d.delays["controller"] == "delay-aware"
    assert d.delays["observer"].startswith("delay-free (delay-aware observer LMI")
    assert not d.proven and d.certificate is None and "infeasible" in d.reason
    # x+ = 3 x + u with 90 % of the inputs 1-2 samples late: the delay-aware LMI is infeasible
    m3 = TSModel([control.ss([[3.0]], [[1.0]], [[1.0]], [[0.0]], 1.0)])
    d3 = networked_design(m3, [[1.0]], [[1.0]], **net((0.0, 0, 0), downlink=(0.9, 1, 2)))
    assert d3.delays["controller"].startswith("delay-free (")
    assert "delay-aware guaranteed-cost LMI" in d3.delays["controller"]


def test_gradient_of_the_level_matches_finite_differences():
    # d rho*/dL from the SDP's duals against a central difference of rho*(L) itself
    from qsec.ts.delayed import _innovations, _level_and_gradient
    m, K, _ = scalar(1.2)
    law = net((0.5, 1, 2))
    labels, IW = _innovations(networked_loop(m, K, [[[0.0]]], **law), m.C[0],
                              np.array([[0.0, 0.1]]))

    def level(g):
        return _level_and_gradient(networked_loop(m, K, [[[g]]], **law), IW, labels, True, 1,
                                   "test")

    for g in (0.6, 1.0):
        grad = level(g)[2][0, 0, 0]
        fd = (level(g + 1e-3)[0] - level(g - 1e-3)[0]) / 2e-3
        assert grad == pytest.approx(fd, rel=2e-3)
