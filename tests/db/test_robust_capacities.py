"""``JobStore.robust_capacities``: the one field of the result JSON the jobs list needs, read the
same way on SQLite and PostgreSQL."""

from __future__ import annotations

import uuid
from collections.abc import Iterator

import psycopg
import pytest
from sqlalchemy.engine import make_url

from app.db.migrate import upgrade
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


@pytest.fixture
def postgres_store(postgres_url: str) -> Iterator[JobStore]:
    url = make_url(postgres_url)
    name = f"dlcc_test_{uuid.uuid4().hex[:12]}"
    admin = url.set(drivername="postgresql").render_as_string(hide_password=False)
    with psycopg.connect(admin, autocommit=True) as conn:
        conn.execute(f'CREATE DATABASE "{name}"')
    db = url.set(database=name).render_as_string(hide_password=False)
    upgrade(db)
    s = JobStore.from_url(db)
    yield s
    s.dispose()
    with psycopg.connect(admin, autocommit=True) as conn:
        conn.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')


def test_robust_capacities_on_postgres(postgres_store: JobStore) -> None:
    _check(postgres_store)
