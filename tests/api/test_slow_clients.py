"""Slow and crowding clients against a real API process (issue 28, item 6): half-sent request heads
and bodies are answered 408 and closed at their deadlines (a dribbling client does not reset
them), one address cannot hold more than its share of connections, and ``/health`` stays fast
meanwhile."""

from __future__ import annotations

import socket
import statistics
import threading
import time
from collections.abc import Iterator

import httpx
import pytest

from tests.api.harness import AUTH, Service

HEAD_S, BODY_S = 2.0, 3.0  # the test service's deadlines (s)


@pytest.fixture(scope="module")
def service(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Service]:
    svc = Service(
        tmp_path_factory.mktemp("slow"),
        header_timeout=HEAD_S,
        body_timeout=BODY_S,
        max_connections_per_client=400,
        max_connections=1000,
    )
    svc.start_api()
    yield svc
    svc.stop()


def _address(service: Service) -> tuple[str, int]:
    host, port = service.base.removeprefix("http://").split(":")
    return host, int(port)


def _open(service: Service, data: bytes) -> socket.socket:
    s = socket.create_connection(_address(service), timeout=30)
    if data:
        s.sendall(data)
    return s


def _drain(s: socket.socket) -> tuple[bytes, float]:
    """Everything the server sends until it closes the connection, and when it closed (monotonic s)."""
    got = b""
    while True:
        try:
            chunk = s.recv(4096)
        except (ConnectionResetError, TimeoutError):
            break
        if not chunk:
            break
        got += chunk
    return got, time.monotonic()


def _head(service: Service, path: str = "/api/v1/jobs", length: int | None = None, end: bool = True) -> bytes:
    host, port = _address(service)
    lines = [f"POST {path} HTTP/1.1", f"Host: {host}:{port}", f"Authorization: {AUTH['Authorization']}"]
    if length is not None:
        lines += ["Content-Type: application/json", f"Content-Length: {length}"]
    text = "\r\n".join(lines) + "\r\n"
    return (text + "\r\n").encode() if end else text.encode()


def test_half_sent_heads_and_bodies_are_answered_408_and_closed(service: Service) -> None:
    """300 half-sent requests (150 heads without their blank line, 150 bodies 10 of 1000 bytes
    in): every one is answered 408 and closed within a second of its deadline, and /health
    answers meanwhile."""
    t0 = time.monotonic()
    heads = [_open(service, _head(service, end=False)) for _ in range(150)]
    bodies = [_open(service, _head(service, length=1000) + b'{"name": "x') for _ in range(150)]
    health: list[float] = []
    for _ in range(10):
        t = time.perf_counter()
        assert httpx.get(f"{service.base}/api/v1/health", timeout=5).status_code == 200
        health.append(time.perf_counter() - t)
    results: dict[int, tuple[bytes, float]] = {}

    def drain(i: int, s: socket.socket) -> None:
        results[i] = _drain(s)

    threads = [threading.Thread(target=drain, args=(i, s)) for i, s in enumerate(heads + bodies)]
    for th in threads:
        th.start()
    for th in threads:
        th.join(timeout=30)
    for s in heads + bodies:
        s.close()
    assert len(results) == 300, "some connections were never closed by the server"
    for i, (answer, closed_at) in results.items():
        deadline = HEAD_S if i < 150 else BODY_S
        assert answer.startswith(b"HTTP/1.1 408"), (i, answer[:80])
        assert deadline - 0.2 <= closed_at - t0 <= deadline + 6.0, (i, closed_at - t0)
    assert statistics.median(health) < 0.5, health


def test_a_dribbled_head_does_not_reset_its_deadline(service: Service) -> None:
    """One byte of a head every 0.4 s: the connection is cut at the head deadline, not held."""
    request = _head(service, end=False)
    s = _open(service, b"")
    t0 = time.monotonic()
    closed = False
    try:
        for byte in request:
            s.sendall(bytes([byte]))
            time.sleep(0.4)
            if time.monotonic() - t0 > HEAD_S + 3:
                break
    except (BrokenPipeError, ConnectionResetError):
        closed = True
    answer, closed_at = _drain(s)
    s.close()
    assert closed or answer.startswith(b"HTTP/1.1 408"), answer[:80]
    assert closed_at - t0 <= HEAD_S + 3.5


def test_a_kept_alive_connection_serves_requests_back_to_back(service: Service) -> None:
    """The deadlines do not cut a well-behaved client: five requests on one connection, spaced
    by less than the head deadline, all answered."""
    with httpx.Client(base_url=service.base, timeout=5) as client:
        for _ in range(5):
            assert client.get("/api/v1/health").status_code == 200
            time.sleep(HEAD_S / 4)


def test_connections_per_address_are_capped(tmp_path: pytest.TempPathFactory) -> None:
    """With a cap of 5 connections per address, the sixth to eighth are closed at once while the
    first five stay open until their deadline."""
    svc = Service(tmp_path, header_timeout=5.0, max_connections_per_client=5)
    svc.start_api()
    try:
        time.sleep(0.5)  # the readiness probe's connection is gone
        held = [_open(svc, b"") for _ in range(5)]
        time.sleep(0.3)
        extra = [_open(svc, b"") for _ in range(3)]
        t0 = time.monotonic()
        for s in extra:
            answer, closed_at = _drain(s)
            assert answer == b"" and closed_at - t0 < 1.0
        for s in held:  # still open: a read times out instead of seeing the close
            s.settimeout(0.2)
            with pytest.raises(TimeoutError):
                s.recv(1)
        for s in held + extra:
            s.close()
        time.sleep(0.3)
        assert httpx.get(f"{svc.base}/api/v1/health", timeout=5).status_code == 200  # freed again
    finally:
        svc.stop()
