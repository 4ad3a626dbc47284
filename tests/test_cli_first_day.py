"""The CLI of a newcomer's first day (issue 30, item 8), through the ``dlcc`` entry point: the
library robots listed, fields overridden with ``--set`` in the study path syntax, an unknown
field answered with the one meant (CLI and API alike), an example in every command's help, and
``make run PORT=...``."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import pytest

from tests.api.harness import AUTH, small_job
from tests.api.security_app import app_client
from tests.test_cli import REPO, _dlcc

SEED = REPO / "examples" / "seed-harmonic.json"


def test_robots_lists_the_library_arms() -> None:
    r = _dlcc("robots", "--json")
    assert r.returncode == 0, r.stderr
    listing = json.loads(r.stdout)
    assert listing["installed"] is True
    dof = {arm["name"]: arm["dof"] for arm in listing["robots"]}
    assert dof["ur5"] == 6 and dof["panda"] == 7 and dof["z1"] == 6  # the makers' joint counts
    table = _dlcc("robots")
    assert table.returncode == 0 and "tool0" in table.stdout and "panda_hand" in table.stdout


def test_set_overrides_fields_before_solving(tmp_path: Path) -> None:
    r = _dlcc(
        "solve", str(SEED), "--json",
        "--set", "discretization.elements=12",
        "--set", "verification.robustness=false",
        "--set", "name=overridden seed",
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    result = json.loads(r.stdout)
    assert result["spec"]["discretization"]["elements"] == 12
    assert result["spec"]["name"] == "overridden seed"
    assert json.loads(SEED.read_text())["discretization"]["elements"] != 12  # the file is untouched


@pytest.mark.parametrize(
    ("assignment", "words"),
    [
        ("trajectory.durration=2", "no field 'trajectory.durration'; did you mean `duration`?"),
        ("tolerance=-1", "error: tolerance: Input should be greater than 0"),
        ("tolerance", "--set tolerance: expected PATH=VALUE"),
        ("trajectory.joints.5.amplitude=1", "no element 'trajectory.joints.5' (the list has 2 elements)"),
    ],
)
def test_set_refusals_name_the_path_and_the_reason(assignment: str, words: str) -> None:
    r = _dlcc("solve", str(SEED), "--set", assignment)
    assert r.returncode == 2 and words in r.stderr, r.stderr


def test_an_unknown_field_suggests_the_one_meant_in_the_cli(tmp_path: Path) -> None:
    doc = json.loads(SEED.read_text())
    doc["tolerence"] = 0.1
    doc["discretization"]["elments"] = 30
    doc["zzz"] = 1
    path = tmp_path / "typo.json"
    path.write_text(json.dumps(doc))
    r = _dlcc("solve", str(path))
    assert r.returncode == 2
    assert "error: tolerence: unknown field; did you mean `tolerance`?" in r.stderr
    assert "error: discretization.elments: unknown field; did you mean `elements`?" in r.stderr
    assert "error: zzz: unknown field\n" in r.stderr  # nothing close: no guess


def test_an_unknown_field_suggests_the_one_meant_in_the_api(tmp_path: Path) -> None:
    doc = small_job("typo")
    doc["robot"] = {"type": "urdf", "urdf": "<robot/>", "joints": ["a"], "tool": "b", "payload_ofset": [0, 0, 0]}
    doc["tolerence"] = 0.1
    with app_client(tmp_path) as c:
        r = c.post("/api/v1/jobs", json=doc, headers=AUTH)
    assert r.status_code == 422
    found = {e["field"]: e["reason"] for e in r.json()["detail"]}
    assert found["tolerence"] == "unknown field; did you mean `tolerance`?"
    assert found["robot.payload_ofset"] == "unknown field; did you mean `payload_offset`?"


@pytest.mark.parametrize(
    "command",
    [["solve"], ["robots"], ["study"], ["load-diagram"], ["serve"], ["worker"], ["gateway-sim"], ["compose-env"],
     ["export"], ["db", "upgrade"]],
)  # fmt: skip
def test_every_command_help_carries_an_example(command: list[str]) -> None:
    r = _dlcc(*command, "--help")
    text = " ".join(r.stdout.split())
    assert r.returncode == 0 and ("Example: dlcc" in text or "Example: DLCC_" in text), r.stdout


def test_make_run_takes_the_port() -> None:
    if shutil.which("make") is None:
        pytest.skip("make is not installed")
    r = subprocess.run(["make", "-n", "run", "PORT=8001"], cwd=REPO, capture_output=True, text=True, check=True)
    assert "dlcc serve --host 127.0.0.1 --port 8001" in r.stdout
