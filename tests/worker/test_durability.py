"""Durability with real processes on temporary SQLite files: a worker SIGKILLed mid-solve,
cancel of a running solve, API restart, the hard time limit."""

from __future__ import annotations

import os
import signal
import time

import pytest

from tests.api.harness import AUTH, Service, job_child, pid_alive, quick_job, slow_job, small_job, solver_children

SLOW_ELEMENTS = int(os.environ.get("DLCC_TEST_SLOW_ELEMENTS", "200"))


@pytest.mark.slow
def test_sigkill_mid_solve_then_fresh_worker_finishes_exactly_once(service_factory) -> None:
    svc: Service = service_factory(heartbeat_timeout=3, max_attempts=3)
    svc.start_api()
    first = svc.start_worker()
    with svc.client() as c:
        job = svc.submit(c, small_job("killed mid-solve"))
        svc.wait_mid_solve(c, job["id"])
        children = solver_children(first.pid)
        assert children, "the solve runs in a child process"
        first.send_signal(signal.SIGKILL)
        first.wait(timeout=10)
        deadline = time.monotonic() + 5
        while any(pid_alive(p) for p in children) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not any(pid_alive(p) for p in children), "the solver child dies with its worker"
        assert c.get(f"/jobs/{job['id']}").json()["status"] == "running"  # nobody knows yet

        svc.start_worker()  # its sweeper requeues the stale job after the heartbeat timeout
        done = svc.wait_status(c, job["id"], {"succeeded", "infeasible", "failed", "cancelled"}, timeout=240)
        assert done["status"] in ("succeeded", "infeasible"), done
        assert done["attempts"] == 2
        assert c.get(f"/jobs/{job['id']}/result").status_code == 200
        logs = svc.worker_logs(until=f"job {job['id']}: attempt 2 -> ")
        assert logs.count(f"job {job['id']}: attempt 2 started") == 1
        assert logs.count(f"job {job['id']}: attempt 2 -> ") == 1
        assert f"job {job['id']}: attempt 1 -> " not in logs  # the killed attempt never wrote
        metrics = c.get("/metrics").text
        assert "dlcc_solve_seconds_count 1" in metrics  # one result


@pytest.mark.slow
def test_cancel_of_running_solve_ends_within_2s(service_factory) -> None:
    svc: Service = service_factory()
    svc.start_api()
    w = svc.start_worker()
    with svc.client() as c:
        job = svc.submit(c, slow_job(SLOW_ELEMENTS, "cancel me"))
        svc.wait_mid_solve(c, job["id"])
        child = job_child(svc, job["id"])
        assert child in solver_children(w.pid)
        t0 = time.monotonic()
        r = c.post(f"/jobs/{job['id']}/cancel", headers=AUTH)
        assert r.status_code == 202 and r.json()["cancel_requested"]
        done = svc.wait_status(c, job["id"], {"cancelled", "succeeded", "failed"}, timeout=10, poll=0.02)
        elapsed = time.monotonic() - t0
        assert done["status"] == "cancelled"
        assert elapsed < 2.0, f"cancel took {elapsed:.2f} s"
        assert not pid_alive(child), "the solver child was stopped"
        assert c.get(f"/jobs/{job['id']}/result").status_code == 409
        # The worker is free again: a quick job still runs.
        nxt = svc.submit(c, quick_job("after cancel"))
        assert (
            svc.wait_status(c, nxt["id"], {"succeeded", "infeasible", "failed"}, timeout=180)["status"]
            != "failed"
        )


@pytest.mark.full  # make test-all only: a long durability run
@pytest.mark.slow
def test_api_restart_loses_no_job(service_factory) -> None:
    svc: Service = service_factory()
    svc.start_api()
    with svc.client() as c:
        ids = [svc.submit(c, quick_job(f"restart-{i}"))["id"] for i in range(2)]
    svc.kill_api(signal.SIGKILL)
    svc.start_api()
    svc.start_worker()
    with svc.client() as c:
        ids.append(svc.submit(c, quick_job("after restart"))["id"])
        svc.kill_api(signal.SIGTERM)
        svc.start_api()
        for job_id in ids:
            done = svc.wait_status(c, job_id, {"succeeded", "infeasible", "failed", "cancelled"}, timeout=240)
            assert done["status"] == "succeeded" and done["attempts"] == 1, done
        assert c.get("/jobs").json()["total"] == 3


def test_hard_time_limit_stops_a_solve(service_factory) -> None:
    svc: Service = service_factory(job_time_limit=1.5)
    svc.start_api()
    svc.start_worker()
    with svc.client() as c:
        job = svc.submit(c, slow_job(SLOW_ELEMENTS, "too slow"))
        done = svc.wait_status(c, job["id"], {"failed", "succeeded", "cancelled"}, timeout=60)
        assert done["status"] == "failed" and "time limit" in done["error"]


def test_queued_job_cancel_is_immediate_and_never_runs(service_factory) -> None:
    svc: Service = service_factory()
    svc.start_api()
    with svc.client() as c:
        job = svc.submit(c, small_job("never"))
        assert c.post(f"/jobs/{job['id']}/cancel", headers=AUTH).json()["status"] == "cancelled"
        svc.start_worker()
        time.sleep(1.5)
        job = c.get(f"/jobs/{job['id']}").json()
        assert job["status"] == "cancelled" and job["attempts"] == 0
