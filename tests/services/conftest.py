"""Fixtures of the service tests: settings on a temporary data directory, a migrated SQLite
store, the SQLite queue, and jobs finished through the store's own worker-side calls."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from app.db.migrate import upgrade
from app.db.models import Job
from app.db.repo import JobStore
from app.services.queue import JobQueue
from app.settings import Settings
from tests.api.harness import small_job


@pytest.fixture
def settings(tmp_path: Path) -> Settings:
    return Settings(data_dir=tmp_path, max_elements=500)


@pytest.fixture
def store(settings: Settings) -> Iterator[JobStore]:
    upgrade(settings.resolved_database_url)
    s = JobStore.from_url(settings.resolved_database_url)
    yield s
    s.dispose()


@pytest.fixture
def queue(settings: Settings) -> JobQueue:
    return JobQueue(settings)


def finished_job(store: JobStore, status: str, result: dict[str, Any] | None, error: str | None = None) -> Job:
    """A job claimed by a worker and finished with ``result`` (the worker's own store calls)."""
    job, _ = store.create(small_job(f"{status} job"))
    claim = store.claim(job.id, "test-worker")
    assert claim is not None
    assert store.finish(claim, status, result, error)
    row = store.get(job.id)
    assert row is not None
    return row
