"""Bad input gets one clear line, and nothing stored is lost.

Every row of the tables below is an input a user can type; each must fail with exit status
2 (command line) or ``ValueError`` (API), with the one-line message given here, before any
work is done and without a traceback. The last tests run every data-writing command against
the repository's ``data/`` and check that no stored byte changed.
"""

import hashlib
import json
import pathlib
import shutil

import numpy as np
import pytest

import qsec
from qsec.cli import main
from qsec.gains import load_certificate, load_design

ROOT = pathlib.Path(__file__).resolve().parents[1]
DATA = ROOT / "data"
EXISTING = str(ROOT / "README.md")

CLI_CASES = [
    # (argv, the one line on stderr, after "qsec <command>: error: ")
    (["simulate", "--runs", "-3"], "argument --runs: must be an integer >= 1, got '-3'"),
    (["simulate", "--runs", "many"], "argument --runs: must be an integer >= 1, got 'many'"),
    (["simulate", "--seed", "-1"], "argument --seed: must be an integer >= 0, got '-1'"),
    (["simulate", "--steps", "0"], "argument --steps: must be an integer >= 1, got '0'"),
    (["simulate", "--csv", "data/gains/ours_security.json"], "--csv data/gains/ours_security.json: inside the stored"),
    (["simulate", "--csv", "/nonexistent/dir/x.csv"], "--csv /nonexistent/dir/x.csv: folder /nonexistent/dir does not exist"),
    (["simulate", "--csv", str(ROOT / "tests")], "is a directory, a file name is needed"),
    (["simulate", "--csv", EXISTING], f"--csv {EXISTING}: exists; give another path or --force"),
    (["simulate", "--design", "no_such_design"], "no design 'no_such_design'"),
    (["simulate", "--data", "/nonexistent"], "--data /nonexistent: no such folder"),
    (["reproduce", "--runs-mc", "-3"], "argument --runs-mc: must be an integer >= 1, got '-3'"),
    (["reproduce", "--steps", "0"], "argument --steps: must be an integer >= 1, got '0'"),
    (["reproduce", "--seed", "-1"], "argument --seed: must be an integer >= 0, got '-1'"),
    (["reproduce", "--data", "/nonexistent"], "--data /nonexistent: no such folder"),
    (["reproduce", "--data", str(ROOT / "tests")], "has no gains"),
    (["reproduce", "--out", "data/figures"], "--out data/figures: inside the stored"),
    (["design", "--rules", "0"], "argument --rules: ours checks the membership mismatch over all 32 rules"),
    (["design", "--rules", "0,0", "--which", "conventional"], "argument --rules: distinct rules in [0, 31], got '0,0'"),
    (["design", "--rules", "a,b", "--which", "conventional"], "argument --rules: comma-separated integers in [0, 31], got 'a,b'"),
    (["design", "--rules", "0,40", "--which", "conventional"], "argument --rules: comma-separated integers in [0, 31], got '0,40'"),
    (["design", "--lag", "-1"], "argument --lag: must be an integer >= 0, got '-1'"),
    (["design", "--target-factor", "0.5"], "argument --target-factor: must be a number >= 1, got 0.5"),
    (["design", "--max-eval", "0"], "argument --max-eval: must be an integer >= 1, got '0'"),
    (["design", "--out", "data/gains"], "--out data/gains: inside the stored"),
    (["theorem3", "--lag", "-1"], "argument --lag: must be an integer in [0, 3], got -1"),
    (["theorem3", "--lag", "7"], "argument --lag: must be an integer in [0, 3], got 7"),
    (["theorem3", "--out", "data/theorem3/scs_d0.json"], "--out data/theorem3/scs_d0.json: inside the stored"),
    (["theorem3", "--out", EXISTING], f"--out {EXISTING}: exists; give another path or --force"),
    (["sweep", "--design", "ours_security", "--grid", "noise__measurement_noise_std=0.1",
      "--runs", "0"], "--runs: must be >= 1, got 0"),
    (["sweep", "--design", "ours_security", "--grid", "noise__measurement_noise_std=0.1",
      "--seed", "-1"], "--seed: must be >= 0, got -1"),
    (["sweep", "--design", "ours_security", "--grid", "bad"], "--grid 'bad': must be field=v1,v2,..."),
    (["sweep", "--design", "ours_security", "--grid", "noise__nope=1"], "NoiseParams.nope: no such parameter"),
    (["sweep", "--design", "ours_security", "--grid", "network__downlink_delay_bounds=5"],
     "NetworkParams.downlink_delay_bounds: must be two integers (d_m, d_M) in samples, got 5"),
    (["sweep", "--design", "ours_security", "--grid", "noise__measurement_noise_std=0.1",
      "--out", "data/reproduction/claims.csv"], "--out data/reproduction/claims.csv: inside the stored"),
    (["sweep", "--design", "ours_security", "--grid", "noise__measurement_noise_std=0.1",
      "--out", "x.txt"], "--out x.txt: must end in .csv or .parquet"),
    (["sweep", "--design", "nope", "--grid", "noise__measurement_noise_std=0.1"], "--design nope: no stored design"),
    (["sweep", "--regenerate"], "--out data/sweeps/noise_delay.csv: inside the stored"),
]


@pytest.mark.parametrize("argv, message", CLI_CASES, ids=[" ".join(a) for a, _ in CLI_CASES])
def test_bad_command_line_is_one_line_and_exit_2(capsys, monkeypatch, argv, message):
    monkeypatch.chdir(ROOT)
    try:
        status = main(list(argv))
    except SystemExit as exc:      # argparse errors
        status = exc.code
    assert status == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith(f"qsec {argv[0]}") and ": error: " in lines[0]
    assert message in lines[0], lines[0]
    assert "Traceback" not in captured.out + captured.err


def _setup():
    return qsec.paper_setup()


def _design():
    return load_design(DATA / "gains" / "conventional", _setup())


API_CASES = [
    (lambda: qsec.simulate(_setup(), _design(), steps=0), "steps: must be an integer >= 1, got 0"),
    (lambda: qsec.simulate(_setup(), _design(), runs=0), "runs: must be an integer >= 1, got 0"),
    (lambda: qsec.simulate(_setup(), _design(), seed=-1), "seed: must be an integer >= 0 or a SeedSequence, got -1"),
    (lambda: _setup().with_changes(network__downlink_delay_bounds=5),
     "NetworkParams.downlink_delay_bounds: must be two integers (d_m, d_M) in samples, got 5"),
    (lambda: _setup().with_changes(network__uplink_delay_probability=1.5),
     "NetworkParams.uplink_delay_probability: probability must lie in [0, 1], got 1.5"),
    (lambda: _setup().with_changes(nope__x=1), "Setup.nope: no such parameter group"),
    (lambda: _setup().with_changes(quadrotor__mass=-1), "QuadrotorParams.mass: must be > 0, got -1"),
    (lambda: qsec.sweep(_setup(), _design(), {"noise__nope": [1]}, runs=1),
     "NoiseParams.nope: no such parameter"),
    # issue 15: plant and model apart, the start-up hold, listed grids, the robustness map
    (lambda: qsec.simulate(_setup(), _design(), steps=5, model_setup="paper"),
     "model_setup: must be a Setup, 'flown' or None, got 'paper'"),
    (lambda: qsec.simulate(_setup(), _design(), steps=5, model_setup=_setup().with_changes(
        attacks__actuator_coefficients=(0.9, 0.06, 0.04), attacks__sensor_coefficients=(0.96, 0.02, 0.02))),
     "model_setup.attacks: the model has lag d = 2, the flown setup d = 3; they must agree"),
    (lambda: _design().with_model({"mass": 2.0}),
     "ObserverBasedDesign.model_setup: must be a Setup or None, got dict"),
    (lambda: _setup().with_changes(network__pre_flight_history="hover"),
     "NetworkParams.pre_flight_history: must be one of ('zero', 'first_packet'), got 'hover'"),
    (lambda: qsec.sweep(_setup(), _design(), [{"quadrotor__mass": 2.0},
                                              {"quadrotor__inertia": (1, 1, 2)}], runs=1),
     "grid[1]: fields ['quadrotor__inertia'] differ from grid[0]'s ['quadrotor__mass']"),
    (lambda: qsec.sweep(_setup(), _design(), {"quadrotor__mass": [2.0]}, runs=1, model_setup=1),
     "model_setup: must be a Setup, 'flown' or None, got 1"),
    (lambda: __import__("qsec.report.robustness", fromlist=["x"]).robustness_points(
        _setup(), mass_factors=(-1,)), "mass_factors: factors must be finite and > 0, got (-1.0,)"),
]


@pytest.mark.parametrize("call, message", API_CASES, ids=[m for _, m in API_CASES])
def test_bad_api_input_raises_value_error_naming_the_field(call, message):
    with pytest.raises(ValueError) as exc:
        call()
    assert message in str(exc.value)
    assert "\n" not in str(exc.value)


def _copy_design(tmp_path, name="ours_security"):
    for suffix in (".json", ".npz"):
        shutil.copy(DATA / "gains" / f"{name}{suffix}", tmp_path / f"{name}{suffix}")
    shutil.copy(DATA / "gains" / f"{name}_certificate.npz", tmp_path / f"{name}_certificate.npz")
    return tmp_path / name


def _edit_manifest(stem, edit):
    path = stem.with_suffix(".json")
    manifest = json.loads(path.read_text())
    edit(manifest)
    path.write_text(json.dumps(manifest, indent=2, sort_keys=True))


@pytest.mark.parametrize("edit, message", [
    (lambda m: m.update(rho=1.0), "ours_security.json: rho: edited since the manifest was written"),
    (lambda m: m.update(label="better"), "ours_security.json: label: edited since"),
    (lambda m: m["info"].update(x=1), "ours_security.json: info: edited since"),
    (lambda m: m.pop("name"), "ours_security.json: name: removed since"),
    (lambda m: m.update(extra=1), "ours_security.json: extra: added since"),
    (lambda m: m.pop("field_sha256"), "ours_security.json: field_sha256: missing; the manifest is not sealed"),
])
def test_an_edited_manifest_is_refused_naming_file_and_field(tmp_path, edit, message):
    stem = _copy_design(tmp_path)
    _edit_manifest(stem, edit)
    with pytest.raises(ValueError) as exc:
        load_design(stem, _setup())
    assert message in str(exc.value)


def test_a_changed_certificate_is_refused(tmp_path):
    stem = _copy_design(tmp_path)
    P, rho = load_certificate(stem)                     # the stored one loads
    np.savez(tmp_path / "ours_security_certificate.npz", P=2 * P, rho=np.array(rho))
    with pytest.raises(ValueError, match="ours_security_certificate.npz: sha256 .* the file was changed"):
        load_certificate(stem)


def _tree_digest(root: pathlib.Path) -> dict:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def test_no_refused_command_touches_stored_data(capsys, monkeypatch):
    """Every refusal of the table leaves data/ and paper_figures/ byte for byte."""
    monkeypatch.chdir(ROOT)
    before = {d: _tree_digest(ROOT / d) for d in ("data", "paper_figures")}
    for argv, _ in CLI_CASES:
        try:
            main(list(argv))
        except SystemExit:
            pass
    from qsec.report import robustness       # the stored robustness table, without --force
    assert robustness.main([]) == 2
    assert "force: data/design/robustness_map.csv exists" in capsys.readouterr().err
    capsys.readouterr()
    assert {d: _tree_digest(ROOT / d) for d in ("data", "paper_figures")} == before
