"""One id rule (app.schemas.ids) everywhere an id arrives: the API's and the pages' paths, the
gateway's ``job_id``, the compare page's ``ids`` and the queue's messages. Before, the API and the
gateway took ``[0-9A-Za-z-]{1,64}``, the queue also ``_ . :``, and the compare pages only
lower-case UUIDs; each case below is now answered alike in every place."""

from __future__ import annotations

import uuid
from pathlib import Path

import pytest
from pydantic import ValidationError

from app.schemas.gateway import GatewayRunRequest
from app.schemas.ids import is_id
from app.services import queue
from tests.api.harness import AUTH
from tests.api.security_app import app_client

VALID = [str(uuid.uuid4()), "00000000-0000-0000-0000-000000000000", "ABC-def-9", "x" * 64]
REFUSED = ["job_1", "a.b:c", "x" * 65, "jobs/1", "é"]


def test_every_place_accepts_and_refuses_the_same_ids(tmp_path: Path) -> None:
    with app_client(tmp_path) as c:
        for job_id in VALID + REFUSED:
            ok = job_id in VALID
            assert is_id(job_id) is ok, job_id
            assert (queue.decode(queue.encode(job_id)) == job_id) is ok, job_id
            if ok:
                assert GatewayRunRequest(port="virtual", job_id=job_id).job_id == job_id
            else:
                with pytest.raises(ValidationError):
                    GatewayRunRequest(port="virtual", job_id=job_id)
            if "/" in job_id:
                continue  # a path separator is another route, not an id
            # a well-formed id the store does not hold is a 404; a malformed one a 422 naming it
            for path in (f"/api/v1/jobs/{job_id}", f"/api/v1/studies/{job_id}", f"/jobs/{job_id}"):
                r = c.get(path, headers=AUTH)
                assert r.status_code == (404 if ok else 422), (path, r.status_code, r.text[:200])
            compare = c.get("/compare", params={"ids": job_id}, headers=AUTH)
            assert compare.status_code in (200, 404), compare.text[:200]


def test_a_stored_job_id_passes_every_check(tmp_path: Path) -> None:
    from tests.services.conftest import finished_job

    with app_client(tmp_path) as c:
        job = finished_job(c.app.state.store, "failed", None, error="solver reported failure")
        assert is_id(job.id) and queue.decode(queue.encode(job.id)) == job.id
        assert c.get(f"/api/v1/jobs/{job.id}", headers=AUTH).json()["id"] == job.id
        assert c.get(f"/jobs/{job.id}", headers=AUTH).status_code == 200
        assert GatewayRunRequest(port="virtual", job_id=job.id).job_id == job.id
