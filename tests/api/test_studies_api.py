"""Issue 14: ``/api/v1/studies`` over a real API process (no workers): the token, 201 with the
study and its Location, the table as JSON and CSV, cancel of every queued point, and 422 bodies
naming the bad axis or point; the schemas are in openapi.json for generated clients."""

from __future__ import annotations

import csv
import io

import httpx

from tests.api.harness import AUTH, small_job


def _body(axes: list[dict]) -> dict:
    return {"name": "api study", "base": small_job(), "axes": axes}


def test_submit_read_table_and_cancel_a_study(client: httpx.Client) -> None:
    body = _body([{"path": "trajectory.duration", "values": [0.5, 1.0]}, {"path": "tolerance", "values": [0.1, 0.2]}])
    assert client.post("/studies", json=body).status_code == 401
    r = client.post("/studies", json=body, headers=AUTH)
    assert r.status_code == 201, r.text
    study = r.json()
    assert r.headers["location"] == f"/api/v1/studies/{study['id']}"
    assert (study["total"], study["done"], study["status"]) == (4, 0, "queued")
    assert [p["values"] for p in study["points"]][1] == {"trajectory.duration": 0.5, "tolerance": 0.2}
    job = client.get(f"/jobs/{study['points'][3]['job_id']}").json()
    assert job["status"] == "queued" and "trajectory.duration=1.0, tolerance=0.2" in job["name"]

    rows = list(csv.DictReader(io.StringIO(client.get(f"/studies/{study['id']}/table?format=csv").text)))
    assert [r["tolerance"] for r in rows] == ["0.1", "0.2", "0.1", "0.2"] and rows[0]["status"] == "queued"
    assert client.get(f"/studies/{study['id']}/table").json()["points"] == study["points"]
    assert study["id"] in {s["id"] for s in client.get("/studies").json()["items"]}

    assert client.post(f"/studies/{study['id']}/cancel").status_code == 401
    cancelled = client.post(f"/studies/{study['id']}/cancel", headers=AUTH).json()
    assert cancelled["status"] == "cancelled" and cancelled["counts"]["cancelled"] == 4 and cancelled["done"] == 4
    assert client.get("/studies/no-such-study").status_code == 404


def test_bad_axes_and_points_are_422_naming_them(client: httpx.Client) -> None:
    cases = [
        ([{"path": "trajectory.durration", "values": [1]}], "axes.0.path", "no field 'trajectory.durration'"),
        ([{"path": "tolerance", "values": [0.1, -1]}], "points.1.tolerance", "at tolerance = -1: "),
        ([{"path": "tolerance", "values": [0.1], "num": 3}], "axes.0", "give either values or start"),
        ([{"path": "tolerance", "start": 0.1, "stop": 0.2}], "axes.0", "give values, or all of start, stop and num"),
    ]
    before = client.get("/jobs").json()["total"]
    for axes, field, words in cases:
        r = client.post("/studies", json=_body(axes), headers=AUTH)
        assert r.status_code == 422, r.text
        (problem,) = r.json()["detail"]
        assert problem["field"] == field and words in problem["reason"], problem
    assert client.get("/jobs").json()["total"] == before  # nothing stored


def test_the_study_models_are_in_the_openapi_schema(client: httpx.Client) -> None:
    spec = client.get("/openapi.json").json()
    post = spec["paths"]["/api/v1/studies"]["post"]
    assert post["requestBody"]["content"]["application/json"]["schema"]["$ref"].endswith("/StudyRequest")
    assert post["responses"]["201"]["content"]["application/json"]["schema"]["$ref"].endswith("/StudyView")
    assert {"StudyAxis", "StudyPointView", "StudyList"} <= set(spec["components"]["schemas"])
    assert "/api/v1/studies/{study_id}/table" in spec["paths"]
