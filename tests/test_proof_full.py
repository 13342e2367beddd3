"""The full floating-point proof of both shipped certificates, at all 32 rules (slow: about 30 s).

Notebook 03 re-proves a sample of 4 rules; this test re-proves all 32 and checks that the
sample's choice of the worst rule (the stored ``perturbation.limited_by`` vertex) is the proof's
worst rule. Reference values: the certificate reports stored in data/gains/*.json by
``qsec design`` (worst margin ``verified.worst_equilibrated_relative``).
Deselected by default (``-m 'not slow'`` in pyproject.toml); run with ``pytest -m slow``.
"""

import pathlib

import numpy as np
import pytest

from qsec import certify
from qsec.gains import load_certificate, load_design
from qsec.model.params import paper_setup

pytestmark = pytest.mark.slow
GAINS = pathlib.Path(__file__).resolve().parents[1] / "data" / "gains"


@pytest.mark.parametrize("name", ["ours_security", "conventional"])
def test_shipped_certificate_proven_at_all_rules(name):
    setup = paper_setup()
    d = load_design(GAINS / name, setup)
    cert = d.info["certificate"]
    P, rho = load_certificate(GAINS / name)          # checked against its manifest
    loop = certify.lifted_loop(setup, d)
    assert loop.n_vertices == 32
    ver = certify.verify_certificate(loop, P, rho, cert["relative_margin"], congruence="P",
                                     precision="extended")
    assert ver.passed and ver.verified.all()
    assert np.isclose(ver.worst_relative(), cert["verified"]["worst_equilibrated_relative"],
                      rtol=1e-6)
    # notebook 03's sample contains this rule as "the worst one"
    assert cert["perturbation"]["limited_by"] == f"vertex {int(np.argmax(ver.equilibrated_relative))}"
    # and the proof can fail: half the level is not proven with the same P
    assert not certify.verify_certificate(loop, P, 0.5 * rho, congruence="P").passed
