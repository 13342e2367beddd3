"""certify_design's riccati_tol: the default gives the stored Kalman designs' certificates, the LMI
designs pass LMI_RICCATI_TOL (theirs)."""

import pytest


@pytest.mark.parametrize("tol", [None, 1e-10])
def test_riccati_tol_reaches_the_averaged_riccati(monkeypatch, tol):
    """certify_design's riccati_tol (default 1e-11: the stored certificates) is the one used."""
    import types

    from qsec import certify
    from qsec.certify.bounds import RiccatiResult
    from qsec.design import certificate

    seen = {}

    def fake(*args, **kw):
        seen.update(kw)
        return RiccatiResult(None, False, 0, "stub")

    monkeypatch.setattr(certify, "riccati_policy_iteration", fake)
    data = (None, None, None, (), None)
    extra = () if tol is None else (tol,)
    best, history = certificate._common_P_search(None, types.SimpleNamespace(n_inputs=2), data,
                                                 1.0, 10, 1e-9, 1e-10, None, *extra)
    assert best is None and history[0]["result"] == "averaged Riccati infeasible"
    assert seen["tol"] == (1e-11 if tol is None else tol)


def test_lmi_designs_certify_at_the_named_riccati_tol(monkeypatch):
    """The LMI designs' certificates use LMI_RICCATI_TOL (their stored certificates were made
    with it); the Kalman designs keep certify_design's default."""
    from qsec.design import lmi_designs
    from qsec.design.weights import LMI_RICCATI_TOL

    seen = {}

    class Stop(Exception):
        pass

    def fake_certify(setup, gains, **kw):
        seen.update(kw)
        raise Stop

    monkeypatch.setattr(lmi_designs, "certify_design", fake_certify)
    monkeypatch.setattr(lmi_designs, "pdc_gains", lambda *a, **k: (None, {}))
    with pytest.raises(Stop):
        lmi_designs.pdc_conventional_design()
    assert seen["riccati_tol"] == LMI_RICCATI_TOL == 1e-10
