"""``dlcc export`` run as a real subprocess: the files it writes, what it refuses (unverified,
infeasible or failed results unless ``--force``, tables over the limits, bad input: exit 2 with
the field named) and the ``.mat`` / ``.npz`` arrays against the gain-table document they came from."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import zlib
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.io import loadmat

from app.export.slot import encode_slot

REPO = Path(__file__).resolve().parents[2]
FIXTURE = REPO / "tests" / "web" / "fixtures" / "seed-harmonic-robust.result.json"


def _dlcc(*args: str) -> subprocess.CompletedProcess[str]:
    path = os.pathsep.join(p for p in (str(REPO), os.environ.get("PYTHONPATH", "")) if p)
    env = {**os.environ, "PYTHONPATH": path, "COLUMNS": "120"}
    return subprocess.run([sys.executable, "-m", "app.cli", "export", *args], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=300)  # fmt: skip


@pytest.fixture(scope="module")
def result() -> dict[str, Any]:
    return json.loads(FIXTURE.read_text())


def _write(tmp_path: Path, doc: dict[str, Any], name: str = "result.json") -> Path:
    p = tmp_path / name
    p.write_text(json.dumps(doc))
    return p


def _define(header: str, name: str) -> str:
    m = re.search(rf"^#define {name} (\S+)", header, re.M)
    assert m, name
    return m.group(1)


def test_export_writes_the_library_with_the_tables_constants(tmp_path: Path, result: dict[str, Any]) -> None:
    r = _dlcc(str(FIXTURE), "--c", str(tmp_path / "c"))
    assert r.returncode == 0, r.stderr
    names = {p.name for p in (tmp_path / "c").iterdir()}
    assert names == {"dlcc_controller.h", "dlcc_controller.c", "dlcc_table.c", "example_main.c", "Makefile"}
    h = (tmp_path / "c" / "dlcc_controller.h").read_text()
    g = result["gains"]
    assert int(_define(h, "DLCC_N")) == g["dof"]
    assert int(_define(h, "DLCC_ROWS").rstrip("u")) == len(g["time"])
    assert float(_define(h, "DLCC_PAYLOAD_KG")) == g["payload_kg"]
    assert float(_define(h, "DLCC_TOLERANCE_RAD")) == g["tolerance"]
    assert int(_define(h, "DLCC_TABLE_CRC32").rstrip("u"), 16) == zlib.crc32(encode_slot(g))
    rows, m = len(g["time"]), len(g["basis"])
    values = np.concatenate([np.ravel(g[k]) for k in ("coefficients", "u_ff", "x_ref")])
    exact = np.array_equal(values.astype(np.float32).astype(np.float64), values)  # this fixture predates as_stored
    assert ("typedef float dlcc_table_real;" in h) == exact
    assert int(_define(h, "DLCC_TABLE_BYTES").rstrip("u")) == (4 if exact else 8) * rows * (m + 3 * g["dof"])
    assert int(_define(h, "DLCC_FORCED")) == 0


@pytest.mark.parametrize(
    ("change", "words"),
    [
        ({"verification.passed": False}, "did not pass verification"),
        ({"status": "infeasible"}, "infeasible"),
        ({"status": "failed", "message": "IPOPT: Maximum_Iterations_Exceeded"}, "Maximum_Iterations_Exceeded"),
    ],
)
def test_unverified_results_are_refused_unless_forced(
    tmp_path: Path, result: dict[str, Any], change: dict[str, Any], words: str
) -> None:
    doc = json.loads(json.dumps(result))
    for key, value in change.items():
        if key == "verification.passed":
            doc["verification"]["passed"] = value
        else:
            doc[key] = value
    src = _write(tmp_path, doc)
    r = _dlcc(str(src), "--c", str(tmp_path / "c"))
    assert r.returncode == 2 and r.stderr.startswith("error: status: ") and words in r.stderr, r.stderr
    assert "Traceback" not in r.stderr and not (tmp_path / "c").exists()
    forced = _dlcc(str(src), "--c", str(tmp_path / "c"), "--force")
    assert forced.returncode == 0, forced.stderr
    assert "UNVERIFIED" in forced.stderr
    h = (tmp_path / "c" / "dlcc_controller.h").read_text()
    assert _define(h, "DLCC_FORCED") == "1" and "EXPORTED UNVERIFIED" in h and words in h


def test_a_result_without_a_gain_table_names_it(tmp_path: Path, result: dict[str, Any]) -> None:
    doc = {**result, "status": "failed", "gains": None}
    r = _dlcc(str(_write(tmp_path, doc)), "--c", str(tmp_path / "c"), "--force")
    assert r.returncode == 2 and r.stderr.startswith("error: gains: "), r.stderr


@pytest.mark.parametrize(
    ("option", "field"), [(("--max-rows", "1000"), "gains.time"), (("--max-bytes", "100000"), "gains.coefficients")]
)
def test_a_table_over_the_limit_names_the_field(tmp_path: Path, option: tuple[str, str], field: str) -> None:
    r = _dlcc(str(FIXTURE), "--c", str(tmp_path / "c"), *option)  # 1001 rows, 128128 bytes
    assert r.returncode == 2 and r.stderr.startswith(f"error: {field}: ") and option[0] in r.stderr, r.stderr
    assert not (tmp_path / "c").exists()


def test_bad_input_is_one_line_naming_the_problem(tmp_path: Path) -> None:
    assert _dlcc(str(FIXTURE)).stderr.startswith("error: --c, --mat or --npz")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    r = _dlcc(str(bad), "--c", str(tmp_path / "c"))
    assert r.returncode == 2 and "not valid JSON" in r.stderr
    job = json.loads((REPO / "examples" / "seed-harmonic.json").read_text())
    job["tolerance"] = -1
    r = _dlcc(str(_write(tmp_path, job, "job.json")), "--c", str(tmp_path / "c"))
    assert r.returncode == 2 and r.stderr.startswith("error: tolerance: ") and "Traceback" not in r.stderr


def test_a_job_document_is_solved_first(tmp_path: Path) -> None:
    job = json.loads((REPO / "examples" / "seed-harmonic.json").read_text())
    job["discretization"] = {"elements": 20, "degree": 3, "scheme": "radau"}
    job["verification"] = {"robustness": False}
    r = _dlcc(str(_write(tmp_path, job, "job.json")), "--c", str(tmp_path / "c"))
    assert r.returncode == 0, r.stderr
    h = (tmp_path / "c" / "dlcc_controller.h").read_text()
    assert int(_define(h, "DLCC_N")) == 2 and _define(h, "DLCC_FORCED") == "0"


def test_mat_and_npz_hold_the_gain_table(tmp_path: Path, result: dict[str, Any]) -> None:
    r = _dlcc(str(FIXTURE), "--mat", str(tmp_path / "t.mat"), "--npz", str(tmp_path / "t.npz"))
    assert r.returncode == 0, r.stderr
    g = result["gains"]
    mat = loadmat(tmp_path / "t.mat")
    npz = np.load(tmp_path / "t.npz")
    for arrays in (mat, npz):
        assert np.array_equal(np.ravel(arrays["time"]), g["time"])
        assert np.array_equal(arrays["coefficients"], g["coefficients"])
        assert np.array_equal(arrays["u_ff"], g["u_ff"])
        assert np.array_equal(arrays["x_ref"], g["x_ref"])
        assert np.array_equal(arrays["q_d"], g["q_d"])
        assert np.array_equal(arrays["basis"], g["basis"])
        assert np.allclose(np.asarray(arrays["R_inverse"]) @ np.asarray(g["R"]), np.eye(g["dof"]), atol=1e-12)
        assert float(np.ravel(arrays["sign"])[0]) == g["sign"]
        assert float(np.ravel(arrays["payload_kg"])[0]) == g["payload_kg"]
        assert str(np.ravel(arrays["coordinates"])[0]) == g["coordinates"]
