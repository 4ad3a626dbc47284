"""Fixtures: a migrated SQLite file and a :class:`JobStore` over it; the same over a fresh
PostgreSQL database (``pg_store``)."""

from __future__ import annotations

import uuid
from collections.abc import Iterator
from pathlib import Path

import psycopg
import pytest
from sqlalchemy.engine import make_url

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
def pg_store(postgres_url: str) -> Iterator[JobStore]:
    url = make_url(postgres_url)
    name = f"dlcc_test_{uuid.uuid4().hex[:12]}"
    admin = url.set(drivername="postgresql").render_as_string(hide_password=False)
    with psycopg.connect(admin, autocommit=True) as conn:
        conn.execute(f'CREATE DATABASE "{name}"')
    db = url.set(database=name).render_as_string(hide_password=False)
    upgrade(db)
    store = JobStore.from_url(db)
    yield store
    store.dispose()
    with psycopg.connect(admin, autocommit=True) as conn:
        conn.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')
