"""Scale-out: 20 jobs over 4 worker processes sharing local Redis (queue) and PostgreSQL
(jobs table). Each run uses its own huey name (Redis key prefix) and a fresh database
(the ``scale_out_service`` fixture)."""

from __future__ import annotations

import pytest

from tests.api.harness import Service, assert_each_succeeded_once, quick_job

pytestmark = pytest.mark.full  # make test-all only: multi-worker scale-out


@pytest.mark.slow
@pytest.mark.services
def test_twenty_jobs_over_four_workers_on_redis_and_postgres(scale_out_service: Service) -> None:
    svc = scale_out_service
    with svc.client() as c:
        ids = [svc.submit(c, quick_job(f"scale-{i}"))["id"] for i in range(20)]
        assert len(set(ids)) == 20
        finals = [
            svc.wait_status(c, i, {"succeeded", "infeasible", "failed", "cancelled"}, timeout=400)
            for i in ids
        ]
        assert [f["status"] for f in finals] == ["succeeded"] * 20, [f["error"] for f in finals]
        assert all(f["attempts"] == 1 for f in finals)
        listing = c.get("/jobs", params={"limit": 100}).json()
        assert listing["total"] == 20 and {j["id"] for j in listing["items"]} == set(ids)
        assert 'dlcc_jobs{status="succeeded"} 20' in c.get("/metrics").text
    assert_each_succeeded_once(svc, ids)
