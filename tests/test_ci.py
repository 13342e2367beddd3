""".ci/run runs exactly the test command that README.md gives."""

import pathlib

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _readme_test_command() -> str:
    lines = (ROOT / "README.md").read_text().splitlines()
    i = lines.index("<!-- test-command -->")
    return next(l for l in lines[i + 1:] if l.strip() and not l.startswith("```")).strip()


def test_ci_runs_the_readme_test_command():
    cmd = _readme_test_command()
    assert "pytest" in cmd
    ci_lines = [l.strip() for l in (ROOT / ".ci" / "run").read_text().splitlines()]
    assert cmd in ci_lines, f".ci/run must contain the README's test command verbatim: {cmd}"
