"""The jobs table's state machine on a real SQLite file: claims are compare-and-set, the
result is written at most once, stale running jobs are requeued up to max attempts."""

from __future__ import annotations

import time

import pytest

from app.db.repo import IdempotencyConflict, JobStore
from tests.api.harness import small_job


def test_claim_is_exclusive_and_result_written_once(store: JobStore) -> None:
    job, created = store.create(small_job(), "one")
    assert created and job.status == "queued"
    claim = store.claim(job.id, "w1")
    assert claim is not None and claim.attempt == 1
    assert store.claim(job.id, "w2") is None  # a duplicate message is a no-op
    assert store.heartbeat(claim, progress=0.5, stage="bound", iteration=3) is False
    assert store.finish(claim, "succeeded", {"status": "succeeded", "dlcc_kg": 1.0, "bounds": {}}) is True
    assert store.finish(claim, "failed", {"status": "failed"}) is False
    row = store.get(job.id)
    assert row.status == "succeeded" and row.dlcc_kg == 1.0 and row.result["status"] == "succeeded"
    assert store.heartbeat(claim) is None  # no longer running: not ours


def test_stale_jobs_requeued_then_failed_after_max_attempts(store: JobStore) -> None:
    job, _ = store.create(small_job())
    first = store.claim(job.id, "w1")
    time.sleep(0.05)
    assert store.sweep_stale(heartbeat_timeout=0.01, max_attempts=2) == ([job.id], [])
    assert store.finish(first, "succeeded", {"status": "succeeded"}) is False  # the lost worker is fenced off
    second = store.claim(job.id, "w2")
    assert second is not None and second.attempt == 2
    time.sleep(0.05)
    assert store.sweep_stale(heartbeat_timeout=0.01, max_attempts=2) == ([], [job.id])
    assert store.get(job.id).status == "failed"


def test_cancel_and_idempotency(store: JobStore) -> None:
    job, _ = store.create(small_job(), idempotency_key="k")
    again, created = store.create(small_job(), idempotency_key="k")
    assert not created and again.id == job.id
    with pytest.raises(IdempotencyConflict):
        store.create(small_job("different"), idempotency_key="k")
    assert store.request_cancel(job.id).status == "cancelled"
    assert store.claim(job.id, "w") is None
    running, _ = store.create(small_job())
    claim = store.claim(running.id, "w")
    assert store.request_cancel(running.id).cancel_requested
    assert store.heartbeat(claim) is True


def test_orphaned_queued_jobs_are_found(store: JobStore) -> None:
    job, _ = store.create(small_job())
    time.sleep(0.05)
    assert store.orphaned_queued(older_than=0.01) == [job.id]
    assert store.orphaned_queued(older_than=60) == []
