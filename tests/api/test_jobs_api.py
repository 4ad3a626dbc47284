"""The jobs API against a real uvicorn process (no worker): auth, validation, idempotency,
listing, cancel of queued jobs, health and metrics."""

from __future__ import annotations

import subprocess
import sys
import uuid

import httpx

from tests.api.harness import AUTH, REPO, Service, small_job


def test_writes_without_token_get_401(client: httpx.Client) -> None:
    assert client.post("/jobs", json=small_job()).status_code == 401
    bad = client.post("/jobs", json=small_job(), headers={"Authorization": "Bearer wrong"})
    assert bad.status_code == 401
    assert bad.headers["www-authenticate"] == "Bearer"
    assert client.post(f"/jobs/{uuid.uuid4()}/cancel").status_code == 401
    assert client.get("/jobs").status_code == 200  # reads are open


def test_submit_answers_202_with_location(client: httpx.Client) -> None:
    r = client.post("/jobs", json=small_job("located"), headers=AUTH)
    assert r.status_code == 202
    job = r.json()
    assert job["status"] == "queued" and job["attempts"] == 0
    assert r.headers["location"] == f"/api/v1/jobs/{job['id']}"
    got = client.get(f"/jobs/{job['id']}").json()
    assert got["name"] == "located" and got["created_at"].endswith("Z") or "+00:00" in got["created_at"]


def test_bad_input_is_422_naming_field_and_reason(client: httpx.Client) -> None:
    doc = small_job()
    doc["robot"]["links"][0]["length"] = -1
    r = client.post("/jobs", json=doc, headers=AUTH)
    assert r.status_code == 422
    fields = {e["field"]: e["reason"] for e in r.json()["detail"]}
    assert "robot.links.0.length" in fields and "greater than 0" in fields["robot.links.0.length"]

    r = client.post("/jobs", content=b"{not json", headers={**AUTH, "content-type": "application/json"})
    assert r.status_code == 422

    doc = small_job()
    doc["discretization"]["elements"] = 1000  # above DLCC_MAX_ELEMENTS=500 of this server
    r = client.post("/jobs", json=doc, headers=AUTH)
    assert r.status_code == 422
    assert r.json()["detail"][0]["field"] == "discretization.elements"

    doc = small_job()
    doc["trajectory"]["joints"].append({"amplitude": 1})  # 3 joints for a 2-link arm: a SpecError
    r = client.post("/jobs", json=doc, headers=AUTH)
    assert r.status_code == 422, r.text
    assert r.json()["detail"][0]["field"].startswith("trajectory")


def test_body_too_large_is_413(client: httpx.Client) -> None:
    doc = small_job()
    doc["name"] = "x" * 300_000
    assert client.post("/jobs", json=doc, headers=AUTH).status_code == 413


def test_idempotency_key_replays_the_same_job(client: httpx.Client) -> None:
    key = {"Idempotency-Key": f"k-{uuid.uuid4()}"}
    a = client.post("/jobs", json=small_job("idem"), headers={**AUTH, **key})
    b = client.post("/jobs", json=small_job("idem"), headers={**AUTH, **key})
    assert a.status_code == b.status_code == 202
    assert a.json()["id"] == b.json()["id"]
    assert b.headers.get("idempotent-replayed") == "true"
    c = client.post("/jobs", json=small_job("other body"), headers={**AUTH, **key})
    assert c.status_code == 409


def test_list_newest_first_paginated_and_filtered(client: httpx.Client) -> None:
    ids = [client.post("/jobs", json=small_job(f"list-{i}"), headers=AUTH).json()["id"] for i in range(3)]
    page = client.get("/jobs", params={"limit": 2}).json()
    assert [j["id"] for j in page["items"]] == ids[::-1][:2]
    assert page["total"] >= 3 and page["next"]
    page2 = client.get("/jobs", params={"limit": 2, "offset": 2}).json()
    assert page2["items"][0]["id"] == ids[0]
    cancelled = client.post(f"/jobs/{ids[1]}/cancel", headers=AUTH)
    assert cancelled.status_code == 202 and cancelled.json()["status"] == "cancelled"
    only = client.get("/jobs", params={"status": "cancelled"}).json()
    assert ids[1] in [j["id"] for j in only["items"]]
    assert all(j["status"] == "cancelled" for j in only["items"])
    assert client.get("/jobs", params={"status": "bogus"}).status_code == 422


def test_result_and_gains_of_unfinished_job_are_409(client: httpx.Client) -> None:
    job_id = client.post("/jobs", json=small_job(), headers=AUTH).json()["id"]
    assert client.get(f"/jobs/{job_id}/result").status_code == 409
    assert client.get(f"/jobs/{job_id}/gains", params={"format": "csv"}).status_code == 409
    assert client.get(f"/jobs/{uuid.uuid4()}").status_code == 404
    assert client.get(f"/jobs/{uuid.uuid4()}/result").status_code == 404


def test_health_metrics_openapi(client: httpx.Client) -> None:
    h = client.get("/health").json()
    assert h["status"] == "ok" and h["database"] == "ok"
    m = client.get("/metrics")
    assert m.headers["content-type"].startswith("text/plain")
    assert 'dlcc_jobs{status="queued"}' in m.text and "dlcc_solve_seconds_bucket" in m.text
    assert "dlcc_queue_depth" in m.text
    spec = client.get("/openapi.json").json()
    post = spec["paths"]["/api/v1/jobs"]["post"]
    assert "seed" in post["requestBody"]["content"]["application/json"]["examples"]


def test_default_token_refused_outside_development(api_only: Service) -> None:
    env = {k: v for k, v in api_only.env.items() if k != "DLCC_API_TOKEN"}
    env["DLCC_ENV"] = "production"
    r = subprocess.run(
        [sys.executable, "-m", "app.cli", "serve", "--workers", "0", "--port", "1"],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode != 0
    assert "DLCC_API_TOKEN" in r.stderr
