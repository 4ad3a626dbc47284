"""Issue 14, "Done when": the 40-point duration study on Redis (queue) + PostgreSQL (jobs,
studies) with 4 worker processes: every point ends exactly once (one attempt, one "-> succeeded"
line in the workers' logs), spread over more than one worker, and the table has every point."""

from __future__ import annotations

import pytest

from tests.api.harness import Service, assert_each_succeeded_once
from tests.studies.cases import duration_study, submit, wait_finished

# make test-all only: studies flows
pytestmark = [pytest.mark.full, pytest.mark.slow, pytest.mark.services, pytest.mark.timeout(2400)]


def test_forty_point_study_over_four_workers_on_redis_and_postgres(scale_out_service: Service) -> None:
    svc = scale_out_service
    with svc.client() as c:
        study = submit(c, duration_study())
        study = wait_finished(c, study["id"], timeout=1500)
        jobs = [c.get(f"/jobs/{p['job_id']}").json() for p in study["points"]]
        table = c.get(f"/studies/{study['id']}/table", params={"format": "csv"}).text
    ids = [p["job_id"] for p in study["points"]]
    assert study["done"] == study["total"] == 40 and study["counts"]["succeeded"] == 40, study["counts"]
    assert all(j["attempts"] == 1 and j["status"] == "succeeded" for j in jobs)
    assert len(table.strip().splitlines()) == 41
    assert_each_succeeded_once(svc, ids)
