"""The ``dlcc`` command as a new user meets it, run as a real subprocess: ``--version``, help
without a ``<bool>`` on flags, every document error at once (exit 2), invalid JSON by line and
column; and the packaging metadata (SPDX license, bounded build backend)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((REPO / "pyproject.toml").read_text())


def _dlcc(*args: str, cwd: Path = REPO) -> subprocess.CompletedProcess[str]:
    path = os.pathsep.join(p for p in (str(REPO), os.environ.get("PYTHONPATH", "")) if p)
    env = {**os.environ, "PYTHONPATH": path, "COLUMNS": "120"}
    return subprocess.run(
        [sys.executable, "-m", "app.cli", *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=120
    )


def test_version_prints_the_package_version() -> None:
    r = _dlcc("--version")
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == f"dlcc {PYPROJECT['project']['version']}"


@pytest.mark.parametrize(
    "command", [[], ["solve"], ["serve"], ["worker"], ["gateway-sim"], ["db", "upgrade"], ["export"]]
)
def test_help_shows_no_bool_type_on_flags(command: list[str]) -> None:
    r = _dlcc(*command, "--help")
    assert r.returncode == 0, r.stderr
    assert "Usage:" in r.stdout and "--help" in r.stdout
    assert "<bool>" not in r.stdout and "BOOLEAN" not in r.stdout, r.stdout


def test_solve_reports_schema_and_formula_errors_together(tmp_path: Path) -> None:
    doc = {
        "robot": {"type": "preset", "name": "seed-2r"},
        "trajectory": {"type": "expression", "joints": ["t^2", "sin(t"], "duration": 1},
        "tolerance": -0.1,
    }
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(doc))
    r = _dlcc("solve", str(path))
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert lines == [
        "error: tolerance: Input should be greater than 0",
        "error: trajectory.joints.0: '^' is not a power operator here; write '**'",
        "error: trajectory.joints.1: not a valid formula ('(' was never closed at column 4)",
    ], r.stderr


def test_solve_names_line_and_column_of_invalid_json(tmp_path: Path) -> None:
    path = tmp_path / "broken.json"
    path.write_text('{"robot": {"type": "preset",\n  "name": }\n}')
    r = _dlcc("solve", str(path))
    assert r.returncode == 2
    assert r.stderr.strip() == f"error: {path}: not valid JSON: Expecting value at line 2, column 11"


def test_license_is_an_spdx_string_and_the_build_backend_is_bounded() -> None:
    project = PYPROJECT["project"]
    assert project["license"] == "MIT"  # SPDX expression, not the table form setuptools drops
    assert all((REPO / f).is_file() for f in project["license-files"])
    (setuptools,) = [r for r in PYPROJECT["build-system"]["requires"] if r.startswith("setuptools")]
    assert ">=77" in setuptools and "<" in setuptools.replace("<=", ""), setuptools
