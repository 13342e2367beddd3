"""The house: import-linter's contracts of pyproject.toml hold, and they can fail.

The contracts (layers along the data flow, the simulator free of cvxpy) are the package's
architecture; this test runs them in CI, and shows on a scratch copy of the package that an
upward import breaks them.
"""

import pathlib
import shutil
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
LINT_IMPORTS = pathlib.Path(sys.executable).with_name("lint-imports")

pytestmark = pytest.mark.skipif(not LINT_IMPORTS.exists(),
                                reason="import-linter is not installed (the test extra has it)")


def _lint(cwd: pathlib.Path) -> subprocess.CompletedProcess:
    # the package under cwd must be the one analysed, not the installed one
    env = {"PYTHONPATH": str(cwd), "PATH": str(LINT_IMPORTS.parent)}
    return subprocess.run([str(LINT_IMPORTS), "--no-cache"], cwd=cwd, env=env,
                          capture_output=True, text=True)


def test_contracts_are_kept():
    res = _lint(ROOT)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "0 broken" in res.stdout


@pytest.mark.parametrize("module, upward", [
    ("qsec/simulation/metrics.py", "from qsec import design  # upward: simulation -> design"),
    ("qsec/model/params.py", "import cvxpy  # forbidden below the design layer"),
])
def test_an_upward_import_breaks_the_contracts(tmp_path, module, upward):
    shutil.copytree(ROOT / "qsec", tmp_path / "qsec",
                    ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    target = tmp_path / module
    target.write_text(target.read_text() + f"\n{upward}\n")
    res = _lint(tmp_path)
    assert res.returncode != 0, "the contracts did not see an upward import"
    assert "BROKEN" in res.stdout
