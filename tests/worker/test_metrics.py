"""Issue 13, item 22: ``/metrics`` rendered by prometheus_client, and the counters of every
worker process summed into the API's one scrape (multiprocess mode)."""

from __future__ import annotations

import re

import pytest

from tests.api.harness import Service, quick_job


@pytest.mark.slow
def test_two_workers_report_into_one_scrape(service_factory) -> None:
    svc: Service = service_factory()
    svc.start_api()
    svc.start_worker()
    svc.start_worker()
    with svc.client() as c:
        doc = quick_job("metrics")
        doc["discretization"] = {"elements": 4, "degree": 3}
        ids = [svc.submit(c, doc)["id"] for _ in range(4)]
        for i in ids:
            svc.wait_status(c, i, {"succeeded", "infeasible", "failed", "cancelled"}, timeout=300)
        text = c.get("/metrics").text
    logs = svc.worker_logs()
    per_worker = [svc.log(f"worker-{i}.log").count("-> succeeded") for i in range(2)]
    assert sum(per_worker) == 4
    # the sum over both worker processes, as prometheus_client's text format writes it
    assert 'dlcc_worker_attempts_total{outcome="succeeded"} 4.0' in text, (text, logs)
    assert re.search(r"^dlcc_worker_attempt_seconds_count 4\.0$", text, re.M)
    assert 'dlcc_jobs{status="succeeded"} 4.0' in text
    assert "# TYPE dlcc_solve_seconds histogram" in text and "dlcc_solve_seconds_count 4.0" in text
    files = list((svc.data_dir / "metrics").glob("*.db"))
    assert len(files) >= 2, "one file per worker process"
