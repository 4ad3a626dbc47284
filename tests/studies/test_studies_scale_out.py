"""Issue 14, "Done when": the 40-point duration study on Redis (queue) + PostgreSQL (jobs,
studies) with 4 worker processes: every point ends exactly once (one attempt, one "-> succeeded"
line in the workers' logs), spread over more than one worker, and the table has every point."""

from __future__ import annotations

import collections
import re

import pytest

from tests.api.harness import Service
from tests.studies.cases import duration_study, submit, wait_finished

pytestmark = [pytest.mark.slow, pytest.mark.services, pytest.mark.timeout(2400)]


def test_forty_point_study_over_four_workers_on_redis_and_postgres(
    service_factory, redis_url: str, fresh_postgres: str, queue_name: str
) -> None:
    svc: Service = service_factory(database_url=fresh_postgres, queue_url=redis_url, queue_name=queue_name)
    svc.migrate()
    svc.start_api()
    for _ in range(4):
        svc.start_worker()
    with svc.client() as c:
        study = submit(c, duration_study())
        study = wait_finished(c, study["id"], timeout=1500)
        jobs = [c.get(f"/jobs/{p['job_id']}").json() for p in study["points"]]
        table = c.get(f"/studies/{study['id']}/table", params={"format": "csv"}).text
    ids = [p["job_id"] for p in study["points"]]
    assert study["done"] == study["total"] == 40 and study["counts"]["succeeded"] == 40, study["counts"]
    assert all(j["attempts"] == 1 and j["status"] == "succeeded" for j in jobs)
    assert len(table.strip().splitlines()) == 41
    logs = svc.worker_logs()
    done = collections.Counter(re.findall(r"job (\S+): attempt \d+ -> succeeded", logs))
    assert set(done) == set(ids) and set(done.values()) == {1}, "each point solved exactly once"
    per_worker = [svc.log(f"worker-{i}.log").count("-> succeeded") for i in range(4)]
    assert sum(per_worker) == 40 and sum(1 for n in per_worker if n) >= 2, per_worker
