"""Worker metrics through ``prometheus_client`` in multiprocess mode: every worker process writes
its counters to files in one directory (``DLCC_METRICS_DIR``, default ``<DATA_DIR>/metrics``), and
the API's ``/metrics`` sums them in the same scrape as its own numbers.

``configure`` must run before the first metric is created (prometheus_client picks the
multiprocess value class from ``PROMETHEUS_MULTIPROC_DIR`` when its values are first made).
Each process's files are named after :func:`process_identifier` (host name and pid), not the pid
alone: workers in separate containers share the directory (docker/compose.yaml) and their pids
repeat from container to container."""

from __future__ import annotations

import os
import socket
from functools import lru_cache
from typing import Any

from app.settings import Settings

ATTEMPT_BUCKETS = (1.0, 2.5, 5.0, 10.0, 30.0, 60.0, 120.0, 300.0, 600.0, 1800.0, 3600.0)


def configure(settings: Settings) -> None:
    """Point prometheus_client at the shared metrics directory (created if missing)."""
    path = settings.resolved_metrics_dir
    path.mkdir(parents=True, exist_ok=True)
    os.environ.setdefault("PROMETHEUS_MULTIPROC_DIR", str(path))
    from prometheus_client import values

    values.ValueClass = values.MultiProcessValue(process_identifier=process_identifier)


def process_identifier() -> str:
    """This process's name in the shared metrics directory: ``<host name>-<pid>``."""
    return f"{socket.gethostname()}-{os.getpid()}"


@lru_cache(maxsize=1)
def _metrics() -> dict[str, Any]:
    from prometheus_client import Counter, Histogram

    return {
        "attempts": Counter("dlcc_worker_attempts", "Job attempts ended, by outcome.", ["outcome"]),
        "seconds": Histogram(
            "dlcc_worker_attempt_seconds", "Wall time of one job attempt (s).", buckets=ATTEMPT_BUCKETS
        ),
        "failures": Counter(
            "dlcc_worker_dependency_failures", "Failed calls to the database or the queue.", ["dependency"]
        ),
    }


def attempt_ended(outcome: str, seconds: float) -> None:
    m = _metrics()
    m["attempts"].labels(outcome=outcome).inc()
    m["seconds"].observe(seconds)


def dependency_failed(dependency: str) -> None:
    _metrics()["failures"].labels(dependency=dependency).inc()


def process_exited() -> None:
    """Drop this process's live gauges (counters stay summed in the scrape)."""
    if os.environ.get("PROMETHEUS_MULTIPROC_DIR"):
        from prometheus_client import multiprocess

        multiprocess.mark_process_dead(process_identifier())
