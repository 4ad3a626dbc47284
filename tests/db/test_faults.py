"""Store-level faults of issue 13 (items 5 and 10): the database clock, the cancel race on
PostgreSQL, a cancel while the worker shuts down, SQLite's busy timeout."""

from __future__ import annotations

import threading
import time
from datetime import UTC, datetime, timedelta

from sqlalchemy import text

import app.db.repo as repo
from app.db.repo import JobStore
from app.settings import Settings
from tests.api.harness import small_job


def test_heartbeats_use_the_database_clock_not_the_hosts(pg_store: JobStore, monkeypatch) -> None:
    """A worker host whose clock runs 60 s late must not look dead to the sweeper."""
    job, _ = pg_store.create(small_job())
    late = datetime.now(UTC) - timedelta(seconds=60)
    monkeypatch.setattr(repo, "utcnow", lambda: late)  # this host's clock, 60 s behind
    claim = pg_store.claim(job.id, "late-host")
    assert claim is not None
    assert pg_store.heartbeat(claim) is False
    with pg_store.engine.connect() as c:
        skew = c.execute(text("SELECT EXTRACT(EPOCH FROM now() - heartbeat_at) FROM jobs")).scalar()
    assert abs(float(skew)) < 5.0  # the server's now(), not the host's late clock
    assert pg_store.sweep_stale(heartbeat_timeout=20, max_attempts=3) == ([], [])
    assert pg_store.get(job.id).status == "running"


def test_a_cancel_racing_a_sweep_on_postgres_is_not_lost(pg_store: JobStore) -> None:
    """The sweeper requeues the job (running -> queued) in a transaction that commits while the
    cancel waits on the row: the cancel must still land."""
    job, _ = pg_store.create(small_job())
    assert pg_store.claim(job.id, "w1") is not None
    sweeper = pg_store.engine.connect()
    tx = sweeper.begin()
    sweeper.execute(text("UPDATE jobs SET status = 'queued', worker_id = NULL WHERE id = :id"), {"id": job.id})
    done = threading.Event()
    threading.Thread(target=lambda: (pg_store.request_cancel(job.id), done.set()), daemon=True).start()
    time.sleep(0.5)
    assert not done.is_set()  # the cancel waits for the sweeper's row lock
    tx.commit()
    sweeper.close()
    assert done.wait(10)
    row = pg_store.get(job.id)
    assert row.status == "cancelled" and row.cancel_requested


def test_a_cancel_during_shutdown_ends_cancelled_not_queued_forever(store: JobStore) -> None:
    job, _ = store.create(small_job())
    claim = store.claim(job.id, "w1")
    assert claim is not None
    store.request_cancel(job.id)  # lands while the worker is stopping
    assert store.release(claim, "worker stopped; requeued") == "cancelled"
    row = store.get(job.id)
    assert row.status == "cancelled" and row.finished_at is not None
    assert store.orphaned_queued(older_than=0.0) == []


def test_a_queued_job_with_a_cancel_request_is_finished_by_the_sweeper(store: JobStore) -> None:
    """Left by an older worker: queued with cancel_requested, never claimable."""
    job, _ = store.create(small_job())
    with store.engine.begin() as c:
        c.execute(text("UPDATE jobs SET cancel_requested = 1 WHERE id = :id"), {"id": job.id})
    store.sweep_stale(heartbeat_timeout=20, max_attempts=3)
    assert store.get(job.id).status == "cancelled"


def test_release_without_a_cancel_requeues(store: JobStore) -> None:
    job, _ = store.create(small_job())
    claim = store.claim(job.id, "w1")
    assert store.release(claim, "worker stopped; requeued") == "queued"
    assert store.claim(job.id, "w2") is not None


def test_sqlite_busy_timeout_is_below_the_heartbeat_timeout(store: JobStore) -> None:
    with store.engine.connect() as c:
        busy_ms = c.exec_driver_sql("PRAGMA busy_timeout").scalar()
    assert busy_ms * 1e-3 <= Settings().heartbeat_timeout / 2
