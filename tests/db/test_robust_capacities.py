"""``JobStore.robust_capacities``: the one field of the result JSON the jobs list needs, read the
same way on SQLite and PostgreSQL."""

from __future__ import annotations

from app.db.repo import JobStore
from tests.api.harness import small_job


def _finish(store: JobStore, name: str, result: dict) -> str:
    job, _ = store.create(small_job(name))
    claim = store.claim(job.id, "test-worker")
    assert claim is not None and store.finish(claim, "succeeded", result, None)
    return job.id


def _check(store: JobStore) -> None:
    robust = _finish(store, "robust", {"status": "succeeded", "dlcc_kg": 1.25, "robust_dlcc_kg": 1.25})
    plain = _finish(store, "plain", {"status": "succeeded", "dlcc_kg": 2.0})
    nulled = _finish(store, "null", {"status": "succeeded", "robust_dlcc_kg": None})
    assert store.robust_capacities([robust, plain, nulled, "no-such-job"]) == {robust: 1.25}
    assert store.robust_capacities([]) == {}


def test_robust_capacities_on_sqlite(store: JobStore) -> None:
    _check(store)


def test_robust_capacities_on_postgres(pg_store: JobStore) -> None:
    _check(pg_store)
