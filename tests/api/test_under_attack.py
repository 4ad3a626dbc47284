"""A real API process under slow or oversized requests (issue 13, items 1 and 13): ``/health``
keeps answering while documents that take seconds to check are being checked, and a chunked
body over the limit is a 413 like a declared one."""

from __future__ import annotations

import statistics
import threading
import time
from collections.abc import Iterator

import httpx
import pytest

from bench._attack_docs import slow_document
from tests.api.harness import AUTH, Service


@pytest.fixture(scope="module")
def service(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Service]:
    # the IK cap raised above the default so that the attack document is slow to check
    limits = {"max_body_bytes": 500_000, "validation_workers": 1, "max_ik_work": 100_000_000}
    svc = Service(tmp_path_factory.mktemp("attack"), **limits)
    svc.start_api()
    yield svc
    svc.stop()


def test_health_stays_fast_while_a_slow_validation_runs(service: Service) -> None:
    """Two checks of a 12-joint, 120-waypoint tool path (seconds of IK each) run while /health
    is polled: /health answers (median < 50 ms, 95th percentile < 250 ms on a loaded CI host)
    in a small fraction of the checks' duration (> 2 s); before, a check stalled it throughout."""
    doc = slow_document(waypoints=120)
    done: list[tuple[int, float]] = []

    def submit() -> None:
        t0 = time.perf_counter()
        r = httpx.post(f"{service.base}/api/v1/jobs", json=doc, headers=AUTH, timeout=120)
        done.append((r.status_code, time.perf_counter() - t0))

    submitters = [threading.Thread(target=submit) for _ in range(2)]
    for t in submitters:
        t.start()
    latencies = []
    with httpx.Client(base_url=service.base, timeout=30) as c:
        time.sleep(0.3)  # the checks are under way
        while any(t.is_alive() for t in submitters):
            t0 = time.perf_counter()
            assert c.get("/health").status_code == 200
            latencies.append(time.perf_counter() - t0)
            time.sleep(0.02)
    for t in submitters:
        t.join()
    assert sorted(code for code, _ in done) == [202, 202], done
    slowest_check = max(s for _, s in done)
    assert slowest_check > 2.0 and len(latencies) > 20, (slowest_check, len(latencies))
    p95 = sorted(latencies)[int(0.95 * len(latencies))]
    assert p95 < 0.25 and statistics.median(latencies) < 0.05, (p95, statistics.median(latencies), max(latencies))


def test_a_chunked_body_over_the_limit_is_413(service: Service) -> None:
    def chunks() -> Iterator[bytes]:
        yield b'{"name": "'
        for _ in range(300):
            yield b"x" * 10_000
        yield b'"}'

    for path, kind in (("/api/v1/jobs", "application/json"), ("/submit", "application/x-www-form-urlencoded")):
        r = httpx.post(f"{service.base}{path}", content=chunks(), headers={**AUTH, "content-type": kind}, timeout=30)
        assert r.status_code == 413, (path, r.status_code, r.text[:200])
        assert "500000 bytes" in r.json()["detail"]
    assert "Traceback" not in service.log("api.log")
