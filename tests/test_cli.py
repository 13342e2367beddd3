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


def test_simulate_flies_a_stored_design(capsys, tmp_path):
    csv = tmp_path / "runs.csv"
    assert main(["simulate", "--design", "conventional", "--runs", "2", "--seed", "3",
                 "--steps", "150", "--csv", str(csv)]) == 0
    out = capsys.readouterr().out
    assert "design: conventional (certified)" in out
    assert "runs: 2, seed: 3, steps: 150, diverged: 0" in out
    assert "MISE_a" not in out, "a design without attack states shows no attack MISE"
    import pandas as pd
    table = pd.read_csv(csv)
    assert table["design"].tolist() == ["conventional"] * 2 and table["run"].tolist() == [0, 1]


def test_simulate_default_is_ours_and_standin_stays_available(capsys):
    assert main(["simulate", "--runs", "1", "--steps", "50"]) == 0
    assert "design: ours_security (" in capsys.readouterr().out
    assert main(["simulate", "--design", "standin", "--runs", "1", "--steps", "50"]) == 0
    assert "design: standin_security" in capsys.readouterr().out


@pytest.mark.parametrize("argv, message", [
    (["simulate", "--runs", "-3"], "argument --runs: must be an integer >= 1, got '-3'"),
    (["simulate", "--runs", "many"], "argument --runs: must be an integer >= 1, got 'many'"),
    (["simulate", "--seed", "-1"], "argument --seed: must be an integer >= 0, got '-1'"),
    (["simulate", "--steps", "0"], "argument --steps: must be an integer >= 1, got '0'"),
])
def test_simulate_bad_numbers_exit_2_with_one_line(capsys, argv, message):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.strip().splitlines() == [f"qsec simulate: error: {message}"]


def test_simulate_unknown_design_exits_2_with_one_line(capsys):
    assert main(["simulate", "--design", "no_such_design", "--runs", "1"]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and "no design 'no_such_design'" in lines[0]
    assert "ours_security" in lines[0] and "standin" in lines[0]
    assert "Traceback" not in captured.out + captured.err
