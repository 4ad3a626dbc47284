"""A real API process (issue 28, item 1): an API write without the token is answered from its
headers, before a byte of its body is read; large bodies with the token are decoded and
validated off the event loop; ``/health`` stays fast while tokenless clients post large bodies."""

from __future__ import annotations

import json
import socket
import threading
import time
from collections.abc import Iterator

import httpx
import pytest

from tests.api.harness import AUTH, Service, small_job

JSON_AUTH = {**AUTH, "Content-Type": "application/json"}
BIG = 800_000  # bytes of a large body: more than the off-loop threshold, less than the body limit


@pytest.fixture(scope="module")
def service(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Service]:
    svc = Service(tmp_path_factory.mktemp("gate"), max_body_bytes=1_000_000, auth_failures_per_minute=100_000)
    svc.start_api()
    yield svc
    svc.stop()


def _headers_only(service: Service, path: str, authorization: str | None, timeout: float = 5.0) -> tuple[int, str]:
    """Send a POST's headers, declaring a large body, and never send the body: the status line
    and headers of whatever the server answers within ``timeout`` s (a read would wait forever)."""
    host, port = service.base.removeprefix("http://").split(":")
    lines = [
        f"POST {path} HTTP/1.1",
        f"Host: {host}:{port}",
        "Content-Type: application/json",
        f"Content-Length: {BIG}",
    ]
    if authorization:
        lines.append(f"Authorization: {authorization}")
    with socket.create_connection((host, int(port)), timeout=timeout) as s:
        s.sendall(("\r\n".join(lines) + "\r\n\r\n").encode())
        answer = b""
        while b"\r\n\r\n" not in answer:
            chunk = s.recv(4096)
            if not chunk:
                break
            answer += chunk
    head = answer.split(b"\r\n\r\n")[0].decode("latin-1")
    return int(head.split()[1]), head.lower()


def _padded(doc: dict) -> str:
    """``doc`` as JSON of at least :data:`BIG` bytes (trailing whitespace is valid JSON)."""
    text = json.dumps(doc)
    return text + " " * (BIG - len(text))


@pytest.mark.parametrize("path", ["/api/v1/jobs", "/api/v1/studies", "/api/v1/jobs/abc/cancel"])
def test_tokenless_write_is_refused_before_its_body_is_sent(service: Service, path: str) -> None:
    t0 = time.perf_counter()
    status, head = _headers_only(service, path, authorization=None)
    took = time.perf_counter() - t0
    assert status == 401 and "www-authenticate: bearer" in head, head
    assert took < 3.0, took  # answered without waiting for the 800 kB that never came
    status, head = _headers_only(service, path, authorization="Bearer not-the-token")
    assert status == 401 and "www-authenticate: bearer" in head, head


def test_throttled_address_gets_429_before_its_body(tmp_path_factory: pytest.TempPathFactory) -> None:
    svc = Service(tmp_path_factory.mktemp("gate429"), max_body_bytes=1_000_000, auth_failures_per_minute=2)
    svc.start_api()
    try:
        codes = [_headers_only(svc, "/api/v1/jobs", "Bearer wrong")[0] for _ in range(3)]
        assert codes == [401, 401, 429], codes
        status, head = _headers_only(svc, "/api/v1/jobs", None)
        assert status == 429 and "retry-after:" in head, head
    finally:
        svc.stop()


def test_large_bodies_with_the_token_are_checked_as_before(service: Service) -> None:
    """A valid 800 kB document (the off-loop path) is accepted; an invalid one names its field."""
    with service.client() as c:
        ok = c.post("/jobs", content=_padded(small_job("big body")), headers=JSON_AUTH)
        assert ok.status_code == 202, ok.text
        assert c.post(f"/jobs/{ok.json()['id']}/cancel", headers=AUTH).status_code == 202
        bad_doc = small_job("big bad body")
        bad_doc["tolerance"] = -1.0
        bad = c.post("/jobs", content=_padded(bad_doc), headers=JSON_AUTH)
        assert bad.status_code == 422, bad.text
        fields = [d["field"] for d in bad.json()["detail"]]
        assert fields == ["tolerance"], bad.json()
        broken = c.post("/jobs", content=_padded({})[:-10] + "{", headers=JSON_AUTH)
        assert broken.status_code == 422 and "not valid JSON" in broken.json()["detail"][0]["reason"], broken.text


def test_health_stays_fast_while_tokenless_clients_post_large_bodies(service: Service) -> None:
    """8 tokenless clients post 800 kB bodies for 4 s while ``/health`` is polled every 20 ms:
    its 95th percentile stays under 250 ms (on a loaded 2-core CI host; before the gate each
    body was parsed on the event loop and the 99th percentile passed 1.4 s)."""
    body = _padded(small_job("tokenless"))
    end = time.monotonic() + 4.0
    codes: list[int] = []

    def attacker() -> None:
        with httpx.Client(base_url=service.base, timeout=30) as c:
            while time.monotonic() < end:
                r = c.post("/api/v1/jobs", content=body, headers={"Content-Type": "application/json"})
                codes.append(r.status_code)

    threads = [threading.Thread(target=attacker) for _ in range(8)]
    for t in threads:
        t.start()
    latencies = []
    with httpx.Client(base_url=service.base, timeout=30) as c:
        time.sleep(0.2)
        while time.monotonic() < end:
            t0 = time.perf_counter()
            assert c.get("/health").status_code == 200
            latencies.append(time.perf_counter() - t0)
            time.sleep(0.02)
    for t in threads:
        t.join()
    assert codes and set(codes) <= {401, 429}, set(codes)
    p95 = sorted(latencies)[int(0.95 * len(latencies))]
    assert len(latencies) > 20 and p95 < 0.25, (len(latencies), p95, max(latencies))
