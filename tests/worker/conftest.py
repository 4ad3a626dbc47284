"""Fixtures: a temporary service (SQLite files) whose processes are stopped after the test; the
scale-out service, an API and four worker processes on local Redis and PostgreSQL."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from tests.api.harness import Service

SCALE_OUT_WORKERS = 4


@pytest.fixture
def service_factory(tmp_path: Path) -> Iterator[Callable[..., Service]]:
    made: list[Service] = []

    def make(**settings: Any) -> Service:
        svc = Service(tmp_path / f"svc{len(made)}", **settings)
        made.append(svc)
        return svc

    yield make
    for svc in made:
        svc.stop()


@pytest.fixture
def scale_out_service(
    service_factory: Callable[..., Service], redis_url: str, fresh_postgres: str, queue_name: str
) -> Service:
    """A migrated service with its API and :data:`SCALE_OUT_WORKERS` worker processes sharing
    local Redis (queue; this test's own huey name) and a fresh PostgreSQL database (jobs)."""
    svc = service_factory(database_url=fresh_postgres, queue_url=redis_url, queue_name=queue_name)
    svc.migrate()
    svc.start_api()
    for _ in range(SCALE_OUT_WORKERS):
        svc.start_worker()
    return svc
