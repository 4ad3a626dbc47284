"""A newcomer's first hour against a real uvicorn process (no worker unless started): every
field error in one answer, invalid JSON named by line and column, ``?wait=`` on the result
route, and the API docs link of every page landing on a working page."""

from __future__ import annotations

import re
import time

import httpx

from tests.api.harness import AUTH, quick_job, small_job

JSON = {**AUTH, "content-type": "application/json"}


def _fields(r: httpx.Response) -> dict[str, str]:
    assert r.status_code == 422, r.text
    return {e["field"]: e["reason"] for e in r.json()["detail"]}


def test_schema_and_formula_errors_come_in_one_answer(client: httpx.Client) -> None:
    doc = small_job("every error at once")
    doc["trajectory"] = {"type": "expression", "joints": ["t^2", "sin(t"], "duration": 1}
    doc["tolerance"] = -0.1
    doc["robot"]["links"][0]["mass"] = -2
    fields = _fields(client.post("/jobs", json=doc, headers=AUTH))
    assert "greater than 0" in fields["tolerance"]
    assert "greater than or equal to 0" in fields["robot.links.0.mass"]
    assert "'^' is not a power operator" in fields["trajectory.joints.0"]
    assert "never closed" in fields["trajectory.joints.1"]
    # a document the schema accepts: both formulas are still named together
    doc = small_job("formulas only")
    doc["trajectory"] = {"type": "expression", "joints": ["t^2", "cos(t)^2"], "duration": 1}
    fields = _fields(client.post("/jobs", json=doc, headers=AUTH))
    assert set(fields) == {"trajectory.joints.0", "trajectory.joints.1"}, fields


def test_invalid_json_names_line_and_column(client: httpx.Client) -> None:
    body = b'{"robot": {"type": "preset",\n  "name": }\n}'
    fields = _fields(client.post("/jobs", content=body, headers=JSON))
    assert list(fields) == ["body"], fields
    reason = fields["body"]
    assert "line 2, column 11" in reason and "Expecting value" in reason, reason
    assert not re.search(r"\b9\b", " ".join(fields)), fields


def test_result_wait_returns_when_the_job_ends_and_is_capped(api_only, client: httpx.Client) -> None:
    job = api_only.submit(client, quick_job("waited for"))
    t0 = time.monotonic()
    r = client.get(f"/jobs/{job['id']}/result", params={"wait": 1.5})  # no worker yet: still queued
    waited = time.monotonic() - t0
    assert r.status_code == 409 and 1.4 <= waited < 10, (r.status_code, waited)
    assert client.get(f"/jobs/{job['id']}/result", params={"wait": 61}).status_code == 422  # capped at 60 s
    api_only.start_worker()
    with httpx.Client(base_url=client.base_url, timeout=90) as slow:
        r = slow.get(f"/jobs/{job['id']}/result", params={"wait": 60})
    assert r.status_code == 200, r.text
    result = r.json()
    assert result["status"] in {"succeeded", "infeasible"} and client.get(f"/jobs/{job['id']}").json()[
        "dlcc_kg"
    ] == result["dlcc_kg"]


def test_api_docs_link_of_every_page_works_offline(api_only) -> None:
    with httpx.Client(base_url=api_only.base, timeout=30) as pages:
        job = pages.post("/api/v1/jobs", json=quick_job("docs link"), headers=AUTH).json()
        for path in ("/", "/compare", f"/jobs/{job['id']}", f"/compare?ids={job['id']}"):
            html = pages.get(path).text
            links = re.findall(r'href="([^"]*docs[^"]*)"', html)
            assert links, path
            for href in links:
                docs = pages.get(href)
                assert docs.status_code == 200 and "swagger-ui" in docs.text, href
                assets = re.findall(r'(?:src|href)="(/[^"]+\.(?:js|css))"', docs.text)
                assert assets and all(pages.get(a).status_code == 200 for a in assets), assets
                assert "http://" not in docs.text and "https://" not in docs.text  # no CDN: works offline
