"""Fixtures: a migrated SQLite file and a :class:`JobStore` over it."""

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
