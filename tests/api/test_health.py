"""``/health`` from memory (:mod:`app.api.health`), on a real SQLite store and queue: it says
what the last checks found, a failure seen by a request at once, and a check that stops
answering as unavailable; a check that began before a failure cannot overwrite it."""

from __future__ import annotations

import time
from pathlib import Path

from sqlalchemy.exc import OperationalError

from app.api.health import HealthMonitor
from app.db.migrate import upgrade
from app.db.repo import JobStore
from app.services.queue import JobQueue
from app.settings import Settings
from tests.api.security_app import app_client


def _parts(tmp_path: Path) -> tuple[JobStore, JobQueue]:
    settings = Settings(data_dir=tmp_path, env="test")
    upgrade(settings.resolved_database_url)
    return JobStore.from_url(settings.resolved_database_url), JobQueue(settings)


def test_health_reports_the_last_checks_and_a_failure_seen_by_a_request_at_once(tmp_path: Path) -> None:
    store, queue = _parts(tmp_path)
    queue.enqueue("a-job-id")
    monitor = HealthMonitor(store, queue, interval_s=3600)  # no background re-check in this test
    monitor.start()
    try:
        assert monitor.answer() == ({"status": "ok", "database": "ok", "queue": "ok", "queue_depth": 1}, 200)
        before = time.monotonic()
        monitor.failed("database", OperationalError("SELECT 1", {}, Exception("down")))
        body, status = monitor.answer()
        assert status == 503 and body["database"] == "error: OperationalError" and body["queue"] == "ok"
        # a check that started before the failure was seen does not overwrite it
        from app.api.health import _Observation

        monitor._record("database", _Observation(before, None))
        assert monitor.answer()[1] == 503
        monitor.check()  # a later check that succeeds: ok again
        assert monitor.answer()[1] == 200
    finally:
        monitor.close()
        store.dispose()


def test_health_says_unavailable_when_its_checks_stop_answering(tmp_path: Path) -> None:
    store, queue = _parts(tmp_path)
    monitor = HealthMonitor(store, queue, interval_s=0.05, stale_s=0.2)
    monitor.start()
    try:
        time.sleep(0.3)
        assert monitor.answer()[1] == 200  # the thread keeps the answer fresh
    finally:
        monitor.close()  # the checks stop: the last answer ages
    time.sleep(0.4)
    body, status = monitor.answer()
    assert status == 503 and body["database"].startswith("error: no answer for"), body
    store.dispose()


def test_the_health_route_answers_from_the_monitor_at_both_paths(tmp_path: Path) -> None:
    with app_client(tmp_path) as c:
        root, api = c.get("/health"), c.get("/api/v1/health")
        assert root.status_code == api.status_code == 200 and root.json()["database"] == "ok"
        c.app.state.health.failed("queue", ConnectionError("redis gone"))
        r = c.get("/health")
        assert r.status_code == 503 and r.json()["queue"] == "error: ConnectionError" and "queue_depth" not in r.json()
