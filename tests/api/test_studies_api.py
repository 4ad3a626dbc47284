"""Issue 14: ``/api/v1/studies`` over a real API process (no workers): the token, 201 with the
study and its Location, the table as JSON and CSV, cancel of every queued point, and 422 bodies
naming the bad axis or point; the schemas are in openapi.json for generated clients. Issue 30:
cancelling a finished study (a real worker ran its points) is a 409, as for a finished job."""

from __future__ import annotations

import csv
import io
import time
from collections.abc import Iterator

import httpx
import pytest

from tests.api.harness import AUTH, Service, quick_job, small_job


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
    again = client.post(f"/studies/{study['id']}/cancel", headers=AUTH)  # idempotent, like a job's
    assert again.status_code == 202 and again.json()["status"] == "cancelled"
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


@pytest.fixture(scope="module")
def with_worker(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Service]:
    svc = Service(tmp_path_factory.mktemp("api-worker"), max_elements=500)
    svc.start_api()
    svc.start_worker(concurrency=1)
    yield svc
    svc.stop()


def test_cancelling_a_finished_study_is_a_409_like_a_finished_job(with_worker: Service) -> None:
    with with_worker.client() as c:
        body = {"name": "finished study", "base": quick_job(), "axes": [{"path": "tolerance", "values": [0.1, 0.2]}]}
        study = c.post("/studies", json=body, headers=AUTH).json()
        deadline = time.monotonic() + 120
        while (view := c.get(f"/studies/{study['id']}").json())["status"] != "finished":
            assert time.monotonic() < deadline, view
            time.sleep(0.2)
        assert view["counts"]["succeeded"] == 2, view
        job = view["points"][0]["job_id"]
        assert c.post(f"/jobs/{job}/cancel", headers=AUTH).status_code == 409  # what a finished job answers

        r = c.post(f"/studies/{study['id']}/cancel", headers=AUTH)
        assert r.status_code == 409, r.text
        assert "already finished" in r.text
        after = c.get(f"/studies/{study['id']}").json()
        assert after["status"] == "finished" and after["counts"]["succeeded"] == 2 and after["counts"]["cancelled"] == 0
        assert c.post("/studies/no-such-study/cancel", headers=AUTH).status_code == 404
