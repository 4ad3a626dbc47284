"""``dlcc study FILE``: a bad file exits 2 with one line per problem naming the field; a good one
runs its points on a process pool and writes the table as CSV (values, status, capacity, bound)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

from typer.testing import CliRunner

from app.cli import app
from tests.api.harness import quick_job


def _file(tmp_path: Path, axes: list[dict]) -> Path:
    path = tmp_path / "study.json"
    path.write_text(json.dumps({"name": "cli", "base": quick_job(), "axes": axes}))
    return path


def test_a_bad_study_file_exits_2_naming_each_problem(tmp_path: Path) -> None:
    path = _file(tmp_path, [{"path": "trajectory.durration", "values": [1]}])
    r = CliRunner().invoke(app, ["study", str(path)])
    assert r.exit_code == 2
    assert "error: axes.0.path: no field 'trajectory.durration'" in r.output
    (tmp_path / "broken.json").write_text('{"name": "x", "axes": [}')
    r = CliRunner().invoke(app, ["study", str(tmp_path / "broken.json")])
    assert r.exit_code == 2 and "not valid JSON" in r.output and "line 1, column 24" in r.output


def test_a_study_runs_on_a_pool_and_writes_its_table(tmp_path: Path) -> None:
    path = _file(tmp_path, [{"path": "tolerance", "values": [0.1, 0.15]}])
    out = tmp_path / "table.csv"
    r = CliRunner().invoke(app, ["study", str(path), "--workers", "2", "--out", str(out)])
    assert r.exit_code == 0, r.output
    rows = list(csv.DictReader(out.open()))
    assert [row["tolerance"] for row in rows] == ["0.1", "0.15"]
    assert [row["status"] for row in rows] == ["succeeded", "succeeded"]
    bounds = [float(row["open_loop_dlcc_kg"]) for row in rows]
    assert bounds[1] > bounds[0] > 0  # a wider tolerance band carries more
