"""A P of its own for each flown channel of ours_lmi (issue 14, item 4): the stored levels
re-proven here, independently of the continuation that found them.

References: a channel's rigorous lower bound (the H-infinity norm of the restricted loop's
delay-mean system, :func:`qsec.certify.mean_system_hinf`) cannot be beaten by any P; the level
with the design's own P is the channel table's (``data/design/channel_levels.csv``).
"""

import pytest

from qsec import certify
from qsec.certify.channels import channel_groups, restricted_loop
from qsec.gains import load_design
from qsec.model.params import paper_setup
from qsec.report.channel_certificates import (CHANNEL_CERTIFICATE_TABLE, FLOWN_CHANNELS,
                                              channel_certificate, load_channel_certificates,
                                              regenerate_channel_certificates)
from qsec.report.channels import CHANNEL_TABLE, load_channel_levels


def _prove(loop, P, rho):
    return certify.verify_certificate(loop, P, rho, congruence="P", precision="extended")


@pytest.fixture(scope="module")
def stored():
    return load_channel_certificates(CHANNEL_CERTIFICATE_TABLE)


@pytest.fixture(scope="module")
def lmi_loop():
    """ours_lmi's certificate loop at two rules: 11 (the scalar rho's worst) and 0 (hover)."""
    s = paper_setup()
    d = load_design("data/gains/ours_lmi", s)
    return certify.lifted_loop(s, d, vertices=[11, 0])


def test_every_flown_channel_has_a_proven_own_level(stored):
    table, manifest, Ps = stored
    assert set(table.input) == set(FLOWN_CHANNELS) and set(table.output) == {"tracking"}
    assert table.certified.all()
    assert (table.lower_bound <= table.own_P_level).all()
    assert (table.own_P_level <= table.design_P_level).all()
    # the design's P as in the channel table (its level there carries the same slack)
    levels, _ = load_channel_levels(CHANNEL_TABLE)
    for row in table.itertuples():
        ref = levels[(levels.design == row.design) & (levels.input == row.input)
                     & (levels.output == row.output)].level.iloc[0]
        assert row.design_P_level == pytest.approx(ref, rel=1e-6)
    assert set(Ps) == {(d, c) for d in manifest["designs"] for c in manifest["channels"]}


@pytest.mark.parametrize("channel", ["thrust", "r"])
def test_stored_own_P_is_proven_again(stored, lmi_loop, channel):
    table, _, Ps = stored
    row = table[(table.design == "ours_lmi") & (table.input == channel)].iloc[0]
    inputs, outputs = channel_groups(lmi_loop)
    sub = restricted_loop(lmi_loop, inputs[channel], outputs["tracking"])
    P = Ps[("ours_lmi", channel)]
    assert _prove(sub, P, row.own_P_level).passed            # 2 of the 16 distinct rules
    # below the rigorous bound of these two rules no P can be proven
    local = max(certify.mean_system_hinf(sub, v, 60)[0] for v in range(sub.n_vertices))
    assert local <= row.lower_bound
    assert not _prove(sub, P, 0.99 * local).passed


def test_bad_channel_and_existing_table(tmp_path):
    with pytest.raises(ValueError, match="channel"):
        channel_certificate(paper_setup(), "ours_lmi", "yaw ramp")
    out = tmp_path / "c.csv"
    out.write_text("stored\n")
    with pytest.raises(ValueError, match="force"):
        regenerate_channel_certificates(out)
    assert out.read_text() == "stored\n"
