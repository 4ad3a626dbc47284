"""Fixtures: a migrated SQLite file and a :class:`JobStore` over it; the same over a fresh
PostgreSQL database (``pg_store``); ``each_store``, a test run once on each."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from app.db.migrate import upgrade
from app.db.repo import JobStore


@pytest.fixture
def store(tmp_path: Path) -> Iterator[JobStore]:
    url = f"sqlite:///{tmp_path / 'jobs.db'}"
    upgrade(url)
    s = JobStore.from_url(url)
    yield s
    s.dispose()


@pytest.fixture
def pg_store(fresh_postgres: str) -> Iterator[JobStore]:
    upgrade(fresh_postgres)
    store = JobStore.from_url(fresh_postgres)
    yield store
    store.dispose()


@pytest.fixture(params=["sqlite", "postgres"])
def each_store(request: pytest.FixtureRequest) -> JobStore:
    """``store`` (SQLite), then ``pg_store`` (PostgreSQL): the test runs once on each backend."""
    return request.getfixturevalue("store" if request.param == "sqlite" else "pg_store")
