"""The core flow against real processes: submit -> a worker solves -> result and gains
(JSON and CSV) fetched; progress is visible while running."""

from __future__ import annotations

import csv
import io
import time

from app.services import downloads
from tests.api.harness import AUTH, Service, small_job


def test_submit_solve_fetch_result_and_gains(service_factory) -> None:
    svc: Service = service_factory(heartbeat_timeout=20)
    svc.start_api()
    svc.start_worker()
    with svc.client() as c:
        job = svc.submit(c, small_job("flow"))
        done = svc.wait_status(c, job["id"], {"succeeded", "infeasible", "failed"}, timeout=180)
        assert done["status"] == "succeeded", done
        assert done["attempts"] == 1 and done["progress"] == 1.0
        assert done["dlcc_kg"] is not None and done["dlcc_kg"] > 0
        assert done["summary"]["solve_seconds"] > 0 and done["finished_at"]

        result = c.get(f"/jobs/{job['id']}/result").json()
        assert result["status"] == "succeeded" and result["dlcc_kg"] == done["dlcc_kg"]
        assert "verification" in result and "bounds" in result

        # the worker writes the JSON download once the outcome is logged: the API streams that file
        written = downloads.gains_path(svc.data_dir, job["id"], "json")
        svc.worker_logs(until=f"job {job['id']}: attempt 1 -> succeeded")
        deadline = time.monotonic() + 10
        while not written.exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        assert written.exists()
        gains = c.get(f"/jobs/{job['id']}/gains")
        assert gains.status_code == 200 and gains.headers["content-type"].startswith("application/json")
        table = gains.json()
        assert table["coefficients"] and table["time"] and gains.content == written.read_bytes()
        assert table == result["gains"]

        as_csv = c.get(f"/jobs/{job['id']}/gains", params={"format": "csv"})
        assert as_csv.status_code == 200 and as_csv.headers["content-type"].startswith("text/csv")
        rows = [r for r in csv.reader(io.StringIO(as_csv.text)) if r and not r[0].startswith("#")]
        assert len(rows) >= 2

        assert (
            c.post(
                f"/jobs/{job['id']}/cancel", headers=AUTH
            ).status_code
            == 409
        )
        metrics = c.get("/metrics").text
        assert 'dlcc_jobs{status="succeeded"} 1' in metrics
        assert "dlcc_solve_seconds_count 1" in metrics
