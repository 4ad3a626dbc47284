"""The service under attack (issue 13, "Done when"): ``/health`` p99 < 50 ms and a normal job
still finishes while

- 4 clients send the slowest document that passes the limits (a 12-joint URDF arm with as many
  tool-space waypoints as the IK cap accepts, found by :func:`slowest_passing`: the most
  numerical IK a check may do) to ``POST /submit`` without a token
  (each with a valid page session and CSRF token: only the token is missing), from their own
  loopback address 127.0.0.2 (so the per-address 401 budget throttles them, not the others), and
- 4 more send it to ``POST /api/v1/jobs`` with the token (every one is checked in full),
- 8 clients post 786 kB bodies to ``POST /api/v1/jobs`` without a token (issue 28, item 1: a
  write is refused from its headers, before its body is read), from 127.0.0.3, and
- 8 clients download, over and over, the gain table (CSV and JSON) and an overlay plot of a job
  solved at 20 kHz (a ~7 MB table; issue 28, item 2: rendered once, then streamed from disk).

Real processes on loopback (an API and one worker on a temporary SQLite directory), bounded
loops (``--seconds``). The normal job is submitted as the attack starts (so it is not queued
behind the attack's 12-joint solves); the attack's jobs are cancelled at the end.

    python bench/service_attack.py [--seconds 30] [--waypoints N] [--only all|checks|bodies|downloads]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import re
import threading
import time
from collections import Counter

import httpx
from _service import AUTH, fmt_ms, median, percentile, quick_job, temp_service

from bench._attack_docs import slow_document

CSRF = re.compile(r'name="dlcc-csrf" content="([0-9a-f]+)"')


TOKENLESS_ADDRESS = "127.0.0.2"  # the tokenless clients' own (loopback) address


def form_attacker(base: str, body: str, end: float, codes: Counter[str]) -> None:
    transport = httpx.HTTPTransport(local_address=TOKENLESS_ADDRESS)
    with httpx.Client(base_url=base, timeout=60, transport=transport) as c:
        csrf = CSRF.search(c.get("/").text).group(1)  # type: ignore[union-attr]
        while time.monotonic() < end:
            r = c.post("/submit", data={"csrf": csrf, "mode": "json", "document": body, "token": ""})
            codes[f"/submit {r.status_code}"] += 1


def api_attacker(base: str, doc: dict, end: float, codes: Counter[str], ids: list[str], took: list[float]) -> None:
    with httpx.Client(base_url=base, timeout=120) as c:
        while time.monotonic() < end:
            t0 = time.perf_counter()
            r = c.post("/api/v1/jobs", json=doc, headers=AUTH)
            codes[f"/api/v1/jobs {r.status_code}"] += 1
            if r.status_code == 202:
                ids.append(r.json()["id"])
                took.append(time.perf_counter() - t0)


BIG_BODY_BYTES = 786_000
BODY_ADDRESS = "127.0.0.3"  # the tokenless big-body clients' own (loopback) address


def body_attacker(base: str, body: bytes, end: float, codes: Counter[str]) -> None:
    transport = httpx.HTTPTransport(local_address=BODY_ADDRESS)
    with httpx.Client(base_url=base, timeout=60, transport=transport) as c:
        while time.monotonic() < end:
            r = c.post("/api/v1/jobs", content=body, headers={"Content-Type": "application/json"})
            codes[f"big tokenless body {r.status_code}"] += 1


def download_attacker(base: str, job_id: str, end: float, codes: Counter[str]) -> None:
    paths = [
        (f"/api/v1/jobs/{job_id}/gains", {"format": "csv"}),
        (f"/api/v1/jobs/{job_id}/gains", {}),
        ("/api/v1/compare/plots/angles.png", {"ids": job_id}),
    ]
    with httpx.Client(base_url=base, timeout=60) as c:
        k = 0
        while time.monotonic() < end:
            path, params = paths[k % len(paths)]
            k += 1
            r = c.get(path, params=params)
            codes[f"download {path.rsplit('/', 1)[-1]} {r.status_code}"] += 1


def big_table_job(svc, api: httpx.Client) -> str:
    """A job whose gain table is sampled at 20 kHz (~7 MB of JSON), solved before the attack."""
    doc = quick_job("20 kHz gain table")
    doc["controller"]["rate_hz"] = 20_000.0
    job = svc.submit(api, doc)
    done = svc.wait_status(api, job["id"], {"succeeded", "failed", "infeasible"}, timeout=300)
    if done["status"] != "succeeded":
        raise SystemExit(f"the 20 kHz job ended {done['status']}: {done.get('error')}")
    size = len(api.get(f"/jobs/{job['id']}/gains").content)
    print(f"download target: job {job['id']}, gain table {size / 1e6:.1f} MB of JSON")
    return job["id"]


def prober(base: str, end: float, out: multiprocessing.Queue) -> None:
    """``/health`` every 20 ms from its own process (the attackers' threads do not share its GIL)."""
    latencies: list[float] = []
    failures: Counter[str] = Counter()
    with httpx.Client(base_url=base, timeout=10) as c:
        while time.monotonic() < end:
            t0 = time.perf_counter()
            r = c.get("/health")
            latencies.append(time.perf_counter() - t0)
            if r.status_code != 200:
                failures[str(r.status_code)] += 1
            time.sleep(0.02)
    out.put((latencies, dict(failures)))


def slowest_passing(most: int = 400) -> int:
    """The most tool waypoints of :func:`slow_document` that the service's checks accept (a
    refused document is answered in a millisecond: it is no attack on the checker)."""
    from app.services import validation
    from app.settings import Settings

    settings = Settings()
    for waypoints in range(most, 2, -1):
        if validation.check(slow_document(waypoints=waypoints), settings).ok:
            return waypoints
    raise SystemExit("no slow document passes the service's checks")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--waypoints", type=int, default=None, help="default: the most that pass (slowest_passing)")
    ap.add_argument(
        "--auth-failures-per-minute",
        type=int,
        default=20,
        help="DLCC_AUTH_FAILURES_PER_MINUTE (the service default; 1000000 = no 401 budget)",
    )
    ap.add_argument(
        "--only",
        choices=("all", "checks", "bodies", "downloads"),
        default="all",
        help="one kind of attack: the slow documents (checks), the big tokenless bodies, the big downloads",
    )
    args = ap.parse_args()
    waypoints = args.waypoints or slowest_passing()
    doc = slow_document(waypoints=waypoints, name="attack")
    print(f"attack document: 12 joints, {waypoints} tool waypoints")
    svc = temp_service(auth_failures_per_minute=args.auth_failures_per_minute)
    svc.start_api()
    svc.start_worker(concurrency=1)
    codes: Counter[str] = Counter()
    failures: Counter[str] = Counter()
    latencies: list[float] = []
    attack_ids: list[str] = []
    took: list[float] = []
    try:
        with svc.client() as api:
            big_job = big_table_job(svc, api)
            big_body = json.dumps(doc).encode()
            big_body += b" " * max(0, BIG_BODY_BYTES - len(big_body))
            end = time.monotonic() + args.seconds
            normal = svc.submit(api, quick_job("normal job under attack"))
            t_normal = time.perf_counter()
            threads: list[threading.Thread] = []
            if args.only in ("all", "checks"):
                threads += [
                    threading.Thread(target=form_attacker, args=(svc.base, json.dumps(doc), end, codes))
                    for _ in range(4)
                ]
                threads += [
                    threading.Thread(target=api_attacker, args=(svc.base, doc, end, codes, attack_ids, took))
                    for _ in range(4)
                ]
            for _ in range(8):
                if args.only in ("all", "bodies"):
                    threads.append(threading.Thread(target=body_attacker, args=(svc.base, big_body, end, codes)))
                if args.only in ("all", "downloads"):
                    threads.append(threading.Thread(target=download_attacker, args=(svc.base, big_job, end, codes)))
            results: multiprocessing.Queue = multiprocessing.Queue()
            probe = multiprocessing.get_context("fork").Process(target=prober, args=(svc.base, end, results))
            probe.start()
            for t in threads:
                t.start()
            done = svc.wait_status(api, normal["id"], {"succeeded", "failed", "infeasible"}, timeout=args.seconds + 120)
            normal_s = time.perf_counter() - t_normal
            for t in threads:
                t.join()
            got, lost = results.get(timeout=60)
            latencies.extend(got)
            failures.update(lost)
            probe.join(timeout=10)
            for job_id in attack_ids:
                api.post(f"/jobs/{job_id}/cancel", headers=AUTH)
        print(f"attack for {args.seconds:g} s: " + ", ".join(f"{k}: {v}" for k, v in sorted(codes.items())))
        print(
            f"/health: {len(latencies)} probes, median {fmt_ms(median(latencies))}, "
            f"p99 {fmt_ms(percentile(latencies, 99))}, max {fmt_ms(max(latencies))}, non-200: {dict(failures)}"
        )
        if took:
            print(f"accepted attack documents: {len(took)}, each answered in median {median(took):.1f} s (full check)")
        print(f"normal job: {done['status']} in {normal_s:.1f} s, solved while the attack ran")
        ok = percentile(latencies, 99) < 0.050 and done["status"] == "succeeded" and not failures
        print("PASS" if ok else "FAIL", "(target: /health p99 < 50 ms, the normal job succeeds)")
    finally:
        svc.stop()


if __name__ == "__main__":
    main()
