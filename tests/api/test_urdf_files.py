"""A URDF from a file (issue 30, item 7): ``robot.urdf_file`` (relative to the job document) and
``--urdf FILE`` in the CLI, a multipart upload on ``POST /api/v1/jobs`` and on the submit form;
a path in a document sent to the service is refused, never read from the server's disk."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from tests.api.harness import AUTH
from tests.api.security_app import app_client, page_csrf
from tests.test_cli import REPO, _dlcc

URDF = REPO / "examples" / "urdf" / "seed2r.urdf"


def _job(**robot: object) -> dict:
    doc = json.loads((REPO / "examples" / "seed-harmonic.json").read_text())
    doc["robot"] = {"type": "urdf", "joints": ["shoulder", "elbow"], "tool": "tool", "gravity": [0, -9.81, 0], **robot}
    doc["actuators"] = [{"stall_torque": 50.0, "no_load_speed": 5.6}] * 2
    doc["discretization"]["elements"] = 10
    doc["verification"] = {"robustness": False}
    return doc


def test_urdf_file_relative_to_the_document_solves_like_the_inline_urdf(tmp_path: Path) -> None:
    (tmp_path / "arms").mkdir()
    shutil.copy(URDF, tmp_path / "arms" / "seed.urdf")
    (tmp_path / "job.json").write_text(json.dumps(_job(urdf_file="arms/seed.urdf")))
    (tmp_path / "inline.json").write_text(json.dumps(_job(urdf=URDF.read_text())))
    from_file = _dlcc("solve", str(tmp_path / "job.json"), "--json", cwd=REPO)
    inline = _dlcc("solve", str(tmp_path / "inline.json"), "--json", cwd=REPO)
    assert from_file.returncode == 0 and inline.returncode == 0, from_file.stderr + inline.stderr
    a, b = json.loads(from_file.stdout), json.loads(inline.stdout)
    assert a["status"] == b["status"] == "succeeded"
    assert a["dlcc_kg"] == pytest.approx(b["dlcc_kg"], rel=1e-9)
    assert a["spec"]["robot"]["urdf"] == URDF.read_text() and a["spec"]["robot"].get("urdf_file") is None


def test_cli_urdf_refusals_name_the_field(tmp_path: Path) -> None:
    (tmp_path / "job.json").write_text(json.dumps(_job(urdf_file="missing.urdf")))
    r = _dlcc("solve", str(tmp_path / "job.json"))
    assert r.returncode == 2
    assert f"robot.urdf_file: cannot read {tmp_path / 'missing.urdf'} (No such file or directory)" in r.stderr
    (tmp_path / "bin.urdf").write_bytes(b"\xff\xfe\x00")
    r = _dlcc("solve", str(tmp_path / "job.json"), "--urdf", str(tmp_path / "bin.urdf"))
    assert r.returncode == 2 and "--urdf: " in r.stderr and "is not UTF-8 text" in r.stderr
    planar = json.loads((REPO / "examples" / "seed-harmonic.json").read_text())
    (tmp_path / "planar.json").write_text(json.dumps(planar))
    r = _dlcc("solve", str(tmp_path / "planar.json"), "--urdf", str(URDF))
    assert r.returncode == 2 and "only a robot of type urdf reads a URDF file" in r.stderr


def test_the_cli_option_reads_the_file_and_its_joints_are_checked(tmp_path: Path) -> None:
    doc = _job(urdf="<robot name='placeholder'/>")
    doc["robot"]["joints"] = ["shoulder", "no_such_joint"]
    (tmp_path / "job.json").write_text(json.dumps(doc))
    r = _dlcc("solve", str(tmp_path / "job.json"), "--urdf", str(URDF))
    assert r.returncode == 2
    assert "no_such_joint" in r.stderr  # the file's joints were read: the placeholder has none at all


def test_the_service_never_reads_a_path(tmp_path: Path) -> None:
    secret = tmp_path / "server-side.urdf"
    secret.write_text(URDF.read_text())
    with app_client(tmp_path) as c:
        r = c.post("/api/v1/jobs", json=_job(urdf="<robot/>", urdf_file=str(secret)), headers=AUTH)
    assert r.status_code == 422
    reasons = {e["field"]: e["reason"] for e in r.json()["detail"]}
    assert reasons["robot.urdf_file"].startswith("a file path is never read here")


def test_multipart_upload_is_the_same_job_as_inline_json(tmp_path: Path) -> None:
    doc = _job()
    with app_client(tmp_path) as c:
        files = {"document": (None, json.dumps(doc)), "urdf": ("seed.urdf", URDF.read_bytes(), "application/xml")}
        up = c.post("/api/v1/jobs", files=files, headers=AUTH)
        assert up.status_code == 202, up.text
        stored = c.app.state.store.get(up.json()["id"]).document
        assert stored["robot"]["urdf"] == URDF.read_text()
        inline = c.post("/api/v1/jobs", json=_job(urdf=URDF.read_text()), headers=AUTH)
        assert inline.status_code == 202
        assert c.app.state.store.get(inline.json()["id"]).document == stored
        refusals = [
            ({"urdf": ("seed.urdf", URDF.read_bytes())}, "document", "the job document (JSON) is required"),
            ({"document": (None, "{not json"), "urdf": ("a.urdf", b"<robot/>")}, "document", "not valid JSON"),
            ({"document": (None, json.dumps(doc)), "urdf": ("a.urdf", b"\xff\xfe")}, "urdf", "not UTF-8 text"),
            ({"document": (None, json.dumps(doc)), "urdf": ("a.urdf", b"  ")}, "urdf", "the URDF file is empty"),
            (
                {"document": (None, (REPO / "examples" / "seed-harmonic.json").read_text()), "urdf": ("a", b"<r/>")},
                "robot.type",
                "a URDF upload needs a robot of type urdf",
            ),
            ({"document": (None, json.dumps(doc)), "other": (None, "x")}, "other", "unknown form part"),
        ]
        for parts, field, words in refusals:
            r = c.post("/api/v1/jobs", files=parts, headers=AUTH)
            assert r.status_code == 422, (field, r.text)
            assert any(e["field"] == field and words in e["reason"] for e in r.json()["detail"]), r.text
        tokenless = c.post("/api/v1/jobs", files={"document": (None, json.dumps(doc))})
        assert tokenless.status_code == 401


def test_the_submit_form_takes_a_urdf_file(tmp_path: Path) -> None:
    doc = _job()
    with app_client(tmp_path) as c:
        assert 'enctype="multipart/form-data"' in c.get("/").text and 'name="urdf"' in c.get("/").text
        fields = {"csrf": page_csrf(c), "mode": "json", "document": json.dumps(doc), "token": "x"}
        fields["token"] = AUTH["Authorization"].removeprefix("Bearer ")
        r = c.post("/submit", data=fields, files={"urdf": ("seed.urdf", URDF.read_bytes())}, follow_redirects=False)
        assert r.status_code == 303, r.text[:2000]
        job_id = r.headers["location"].rsplit("/", 1)[-1]
        assert c.app.state.store.get(job_id).document["robot"]["urdf"] == URDF.read_text()
        bad = c.post(
            "/submit",
            data={**fields, "csrf": page_csrf(c)},
            files={"urdf": ("seed.urdf", b"\xff\xfe")},
            follow_redirects=False,
        )
        assert bad.status_code == 422 and "not UTF-8 text" in bad.text
