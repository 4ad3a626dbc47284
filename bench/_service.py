"""Shared helpers for the service benchmarks: real API and worker processes on a temporary
SQLite data directory (see tests/api/harness.py)."""

from __future__ import annotations

import statistics
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import httpx

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tests.api.harness import AUTH, Service, quick_job, slow_job, small_job

__all__ = [
    "AUTH",
    "Service",
    "quick_job",
    "small_job",
    "slow_job",
    "temp_service",
    "running_service",
    "percentile",
    "fmt_ms",
]


def temp_service(**settings: object) -> Service:
    return Service(Path(tempfile.mkdtemp(prefix="dlcc-bench-")), **settings)


@contextmanager
def running_service(workers: int, settle: float = 2.0) -> Iterator[tuple[Service, httpx.Client]]:
    """A temporary service with its API and ``workers`` worker processes, and a client to it,
    yielded once the workers had ``settle`` s to start their loops; stopped on leaving."""
    svc = temp_service()
    svc.start_api()
    for _ in range(workers):
        svc.start_worker()
    try:
        with svc.client() as c:
            time.sleep(settle)
            yield svc, c
    finally:
        svc.stop()


def percentile(values: list[float], q: float) -> float:
    """Nearest-rank percentile, q in 0..100."""
    if not values:
        return float("nan")
    ordered = sorted(values)
    k = max(0, min(len(ordered) - 1, int(round(q / 100 * len(ordered) + 0.5)) - 1))
    return ordered[k]


def fmt_ms(seconds: float) -> str:
    return f"{seconds * 1000:.1f} ms"


def median(values: list[float]) -> float:
    return statistics.median(values) if values else float("nan")
