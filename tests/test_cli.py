"""The qsec command line: subcommands exist and report what they compute."""

import pytest

from qsec.cli import main


def test_help_lists_subcommands(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for cmd in ("reproduce", "design", "theorem3", "observability", "simulate"):
        assert cmd in out


def test_observability_command(capsys):
    assert main(["observability"]) == 0
    out = capsys.readouterr().out
    assert "theorem2_holds_for: 0" in out and "pbh_full_rank_for: 32" in out


def test_unknown_command_fails():
    with pytest.raises(SystemExit) as exc:
        main(["fly"])
    assert exc.value.code != 0


def test_design_and_theorem3_help(capsys):
    for cmd in ("design", "theorem3"):
        with pytest.raises(SystemExit) as exc:
            main([cmd, "--help"])
        assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "--observer" in out and "--lag" in out
