"""Shared test helpers.

Tests that need Redis, PostgreSQL or chromium call :func:`require` (or use the fixtures below):
when the service is absent they are skipped with a one-line reason, unless
``DLCC_REQUIRE_SERVICES=1`` (set by ``.ci/run``), in which case the absence is a failure.
``fresh_postgres`` is a new, empty PostgreSQL database dropped after the test; ``queue_name`` a
unique huey name (Redis key prefix) whose keys are deleted after the test.
"""

from __future__ import annotations

import os
import shutil
import socket
import uuid
from collections.abc import Iterator

import psycopg
import pytest
import redis
from sqlalchemy.engine import make_url

REQUIRE_SERVICES = os.environ.get("DLCC_REQUIRE_SERVICES", "") not in ("", "0", "false", "no")

# Compiled NLP functions (app.solver.nlp.compiled) are off unless the environment names a cache: a
# library compiled in the background and picked up by a later build would change the iterates
# between two runs that a test compares. tests/solver/test_compiled.py sets its own.
os.environ.setdefault("DLCC_FUNCTION_CACHE", "off")


def require(available: bool, what: str) -> None:
    if available:
        return
    if REQUIRE_SERVICES:
        pytest.fail(f"{what} is required (DLCC_REQUIRE_SERVICES=1) but not available", pytrace=False)
    pytest.skip(f"{what} not available")


def port_open(host: str, port: int, timeout: float = 0.5) -> bool:
    try:
        with socket.create_connection((host, port), timeout=timeout):
            return True
    except OSError:
        return False


@pytest.fixture
def redis_url() -> str:
    require(port_open("127.0.0.1", 6379), "Redis on 127.0.0.1:6379")
    return "redis://127.0.0.1:6379/0"


@pytest.fixture
def postgres_url() -> str:
    require(port_open("127.0.0.1", 5432), "PostgreSQL on 127.0.0.1:5432")
    return "postgresql+psycopg://postgres@127.0.0.1:5432/test"


@pytest.fixture
def fresh_postgres(postgres_url: str) -> Iterator[str]:
    url = make_url(postgres_url)
    name = f"dlcc_test_{uuid.uuid4().hex[:12]}"
    admin = url.set(drivername="postgresql").render_as_string(hide_password=False)
    with psycopg.connect(admin, autocommit=True) as conn:
        conn.execute(f'CREATE DATABASE "{name}"')
    yield url.set(database=name).render_as_string(hide_password=False)
    with psycopg.connect(admin, autocommit=True) as conn:
        conn.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')


@pytest.fixture
def queue_name(redis_url: str) -> Iterator[str]:
    name = f"dlcc-test-{uuid.uuid4().hex[:12]}"
    yield name
    client = redis.Redis.from_url(redis_url)
    keys = list(client.scan_iter(match=f"*{name}*"))
    if keys:
        client.delete(*keys)


@pytest.fixture
def chromium_path() -> str:
    path = shutil.which("chromium") or ("/usr/bin/chromium" if os.path.exists("/usr/bin/chromium") else None)
    require(path is not None, "chromium (/usr/bin/chromium)")
    return path  # type: ignore[return-value]


# The heaviest files first (seconds of test time each, 2-core machine): pytest-xdist hands whole
# files (``--dist loadfile``) to its processes as they free up, so a heavy file collected last
# would run alone at the end. The `full` ones lead for `make test-all`. Order within a file is kept.
HEAVY_FIRST = (
    "tests/studies/test_studies_flow.py",
    "tests/api/test_schemathesis.py",
    "tests/worker/test_soak.py",
    "tests/solver/test_pipeline.py",
    "tests/solver/test_robust_capacity.py",
    "tests/worker/test_durability.py",
    "tests/studies/test_studies_scale_out.py",
    "tests/api/test_robots.py",
    "tests/worker/test_serve.py",
    "tests/solver/test_between_nodes.py",
    "tests/web/test_study_page.py",
    "tests/worker/test_faults.py",
    "tests/web/test_browser.py",
    "tests/worker/test_scale_out.py",
    "tests/web/test_browser_arms.py",
    "tests/solver/test_deployed_oracle.py",
    "tests/gateway/test_as_deployed.py",
    "tests/api/test_documents_hardening.py",
    "tests/web/test_arms_3d.py",
    "tests/api/test_security.py",
    "tests/api/test_gateway_api.py",
    "tests/api/test_under_attack.py",
    "tests/web/test_deploy_page.py",
    "tests/worker/test_flow.py",
    "tests/worker/test_child.py",
)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    rank = {path: i for i, path in enumerate(HEAVY_FIRST)}
    items.sort(key=lambda item: rank.get(item.nodeid.split("::", 1)[0], len(rank)))
