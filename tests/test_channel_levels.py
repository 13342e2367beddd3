"""Per-channel levels certified with a design's P (qsec.certify.channels; issue 14 item 4).

References: the Schur-complement level is homogeneous (doubling an input's columns
multiplies it by exactly 4: hand-computed from R_I + S_I^T (-X_O)^-1 S_I); no P proves a level
below the rigorous delay-mean lower bound.
"""

import dataclasses

import numpy as np
import pytest

from qsec import certify
from qsec.gains import load_certificate, load_design
from qsec.model.params import paper_setup


@pytest.fixture(scope="module")
def conventional():
    s = paper_setup()
    d = load_design("data/gains/conventional", s)
    P, rho = load_certificate("data/gains/conventional")
    loop = certify.lifted_loop(s, d, vertices=[0, 10])
    return loop, P, rho


def test_groups_name_every_input_once(conventional):
    loop, _, _ = conventional
    inputs, outputs = certify.channel_groups(loop)
    cols = np.concatenate(list(inputs.values()))
    assert sorted(cols.tolist()) == list(range(loop.n_inputs))
    assert set(outputs) == {"tracking", "state estimation"}      # no attack states


def test_channel_level_is_certified_and_bounded(conventional):
    loop, P, rho = conventional
    inputs, outputs = certify.channel_groups(loop)
    sub = certify.restricted_loop(loop, inputs["thrust"], outputs["tracking"])
    level = certify.channel_level(sub, P)
    lb = max(certify.mean_system_hinf(sub, v, 60)[0] for v in range(sub.n_vertices))
    assert lb <= level <= rho
    assert certify.verify_certificate(sub, P, level * 1.000001, congruence="P").passed
    assert not certify.verify_certificate(sub, P, 0.5 * lb, congruence="P").passed
    # homogeneity: twice the input columns, four times the level
    doubled = dataclasses.replace(sub, B=2 * sub.B)
    assert certify.channel_level(doubled, P) == pytest.approx(4 * level, rel=1e-9)


def test_channel_levels_rows(conventional):
    loop, P, _ = conventional
    sub = certify.select_vertices(loop, [0])
    rows = certify.channel_levels(sub, P, n_freq=30, design="conventional", precision="double")
    assert len(rows) == 7 * 2
    assert all(r["certified"] and r["level"] >= r["lower_bound"] for r in rows)
