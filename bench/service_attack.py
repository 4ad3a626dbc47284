"""The service under attack (issues 13 and 28, "Done when"): ``/health`` p99 < 50 ms and a normal
job still finishes while

- 4 clients send the slowest document that passes the limits (a 12-joint URDF arm with as many
  tool-space waypoints as the IK cap accepts, found by :func:`slowest_passing`: the most
  numerical IK a check may do) to ``POST /submit`` without a token
  (each with a valid page session and CSRF token: only the token is missing), from their own
  loopback address 127.0.0.2 (so the per-address 401 budget throttles them, not the others), and
- 4 more send it to ``POST /api/v1/jobs`` with the token (every one is checked in full),
- 8 clients post 786 kB bodies to ``POST /api/v1/jobs`` without a token (issue 28, item 1: a
  write is refused from its headers, before its body is read), from 127.0.0.3, and
- 8 clients download, over and over, the gain table (CSV and JSON) and an overlay plot of a job
  solved at 20 kHz (a ~4 MB table; issue 28, item 2: rendered once, then streamed from disk).

Real processes on loopback (an API and one worker on a temporary SQLite directory), bounded
loops (``--seconds`` per phase). By default (``--only each``) one service goes through five
phases: a baseline without attack (the machine's own latency), each kind alone, then all kinds at
once; each phase submits a normal job as it starts (so it is not queued behind the attack's
12-joint solves) and cancels the attack's jobs at its end. Each phase prints ``/health``'s p99
and the CPU that processes outside the bench took meanwhile (the target assumes an otherwise
idle machine); the exit status is 1 when an attacked phase's p99 is 50 ms or more or a normal job
did not succeed.

    python bench/service_attack.py [--seconds 30] [--waypoints N] [--only each|all|none|checks|bodies|downloads]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import re
import sys
import threading
import time
from collections import Counter

import httpx
import psutil
from _service import AUTH, Service, fmt_ms, median, percentile, quick_job, temp_service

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


KINDS = ("checks", "bodies", "downloads")
TARGET_P99_S = 0.050


def attackers(
    kind: str, base: str, doc: dict, big_body: bytes, big_job: str, end: float, out: Phase
) -> list[threading.Thread]:
    """The attacking clients of ``kind`` (one of :data:`KINDS`), not started."""
    if kind == "checks":
        return [
            threading.Thread(target=form_attacker, args=(base, json.dumps(doc), end, out.codes)) for _ in range(4)
        ] + [
            threading.Thread(target=api_attacker, args=(base, doc, end, out.codes, out.attack_ids, out.took))
            for _ in range(4)
        ]
    if kind == "bodies":
        return [threading.Thread(target=body_attacker, args=(base, big_body, end, out.codes)) for _ in range(8)]
    return [threading.Thread(target=download_attacker, args=(base, big_job, end, out.codes)) for _ in range(8)]


class Phase:
    """One run of some kinds of attack at once: what the clients got and what ``/health`` took."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.codes: Counter[str] = Counter()
        self.failures: Counter[str] = Counter()
        self.latencies: list[float] = []
        self.attack_ids: list[str] = []
        self.took: list[float] = []
        self.normal_status = "not run"
        self.normal_s = float("nan")
        self.others_cpu = float("nan")  # cores' worth of CPU taken by processes outside the service and bench

    @property
    def p99(self) -> float:
        return percentile(self.latencies, 99)

    @property
    def ok(self) -> bool:
        return self.p99 < TARGET_P99_S and self.normal_status == "succeeded" and not self.failures


class OthersCpu(threading.Thread):
    """Samples every process's CPU time each :data:`INTERVAL_S` s and sums what the processes
    outside this bench took (not its own, its children's, nor the background compiles the worker
    left running, which name the service's data directory): cores' worth, read by :meth:`cores`."""

    INTERVAL_S = 0.5

    def __init__(self, data_dir: str) -> None:
        super().__init__(daemon=True)
        self.data_dir = data_dir
        self.others = 0.0
        self._seen: dict[int, float] = {}
        self._stop_at = threading.Event()
        self._t0 = time.monotonic()
        self._sample()

    def _sample(self) -> None:
        mine = {os.getpid(), *(c.pid for c in psutil.Process().children(recursive=True))}
        seen: dict[int, float] = {}
        for proc in psutil.process_iter(["pid", "cmdline", "cpu_times"]):
            times = proc.info["cpu_times"]
            if times is None:
                continue
            seen[proc.pid] = used = times.user + times.system
            ours = proc.pid in mine or self.data_dir in " ".join(proc.info["cmdline"] or [])
            if not ours and proc.pid in self._seen:
                self.others += max(used - self._seen[proc.pid], 0.0)
        self._seen = seen

    def run(self) -> None:
        while not self._stop_at.wait(self.INTERVAL_S):
            self._sample()

    def cores(self) -> float:
        self._stop_at.set()
        self.join()
        return self.others / (time.monotonic() - self._t0)


def end_compiles(data_dir: str) -> None:
    """End the background compiles the worker left (they name the bench's temporary data directory,
    of no use once it is gone): they would load the machine for the next run."""
    for proc in psutil.process_iter(["cmdline"]):
        try:
            if data_dir in " ".join(proc.info["cmdline"] or []):
                proc.kill()
        except psutil.Error:
            pass


def run_phase(
    svc: Service, api: httpx.Client, kinds: tuple[str, ...], seconds: float, doc: dict, big_body: bytes, big_job: str
) -> Phase:
    """``kinds`` of attack at once for ``seconds`` while ``/health`` is probed and a normal job is
    solved; the attack's jobs are cancelled at the end."""
    out = Phase("+".join(kinds) or "none (baseline)")
    others = OthersCpu(str(svc.data_dir))
    others.start()
    end = time.monotonic() + seconds
    normal = svc.submit(api, quick_job(f"normal job under attack ({out.name})"))
    t_normal = time.perf_counter()
    threads = [t for kind in kinds for t in attackers(kind, svc.base, doc, big_body, big_job, end, out)]
    results: multiprocessing.Queue = multiprocessing.Queue()
    probe = multiprocessing.get_context("fork").Process(target=prober, args=(svc.base, end, results))
    probe.start()
    for t in threads:
        t.start()
    done = svc.wait_status(api, normal["id"], {"succeeded", "failed", "infeasible"}, timeout=seconds + 120)
    out.normal_status, out.normal_s = done["status"], time.perf_counter() - t_normal
    for t in threads:
        t.join()
    got, lost = results.get(timeout=60)
    out.latencies.extend(got)
    out.failures.update(lost)
    probe.join(timeout=10)
    out.others_cpu = others.cores()
    for job_id in out.attack_ids:
        api.post(f"/jobs/{job_id}/cancel", headers=AUTH)
    return out


def report(phase: Phase, seconds: float) -> None:
    lat = phase.latencies
    print(f"[{phase.name}] for {seconds:g} s: " + ", ".join(f"{k}: {v}" for k, v in sorted(phase.codes.items())))
    print(
        f"  /health: {len(lat)} probes, median {fmt_ms(median(lat))}, p99 {fmt_ms(phase.p99)}, "
        f"max {fmt_ms(max(lat, default=float('nan')))}, non-200: {dict(phase.failures)}"
    )
    if phase.took:
        print(f"  accepted attack documents: {len(phase.took)}, each answered in median {median(phase.took):.1f} s")
    print(
        f"  normal job: {phase.normal_status} in {phase.normal_s:.1f} s; other processes on the machine "
        f"took {phase.others_cpu:.2f} cores meanwhile"
    )


def main() -> None:
    ap = argparse.ArgumentParser(
        description="The service under attack: /health p99 under each kind of attack and all at once (< 50 ms)"
    )
    ap.add_argument("--seconds", type=float, default=30.0, help="length of each phase (s)")
    ap.add_argument("--waypoints", type=int, default=None, help="default: the most that pass (slowest_passing)")
    ap.add_argument(
        "--auth-failures-per-minute",
        type=int,
        default=20,
        help="DLCC_AUTH_FAILURES_PER_MINUTE (the service default; 1000000 = no 401 budget)",
    )
    ap.add_argument(
        "--only",
        choices=("each", "all", "none", *KINDS),
        default="each",
        help="each (default): a baseline without attack, every kind alone, then all at once; or one "
        "phase: all kinds at once, none (the baseline), or one kind: the slow documents (checks), the "
        "big tokenless bodies, the big downloads",
    )
    args = ap.parse_args()
    waypoints = args.waypoints or slowest_passing()
    doc = slow_document(waypoints=waypoints, name="attack")
    print(f"attack document: 12 joints, {waypoints} tool waypoints")
    if args.only == "each":
        plan: list[tuple[str, ...]] = [(), *((k,) for k in KINDS), KINDS]
    else:
        plan = [{"all": KINDS, "none": ()}.get(args.only, (args.only,))]
    svc = temp_service(auth_failures_per_minute=args.auth_failures_per_minute)
    svc.start_api()
    svc.start_worker(concurrency=1)
    phases: list[Phase] = []
    try:
        with svc.client() as api:
            big_job = big_table_job(svc, api)
            big_body = json.dumps(doc).encode()
            big_body += b" " * max(0, BIG_BODY_BYTES - len(big_body))
            for kinds in plan:
                phases.append(run_phase(svc, api, kinds, args.seconds, doc, big_body, big_job))
                report(phases[-1], args.seconds)
    finally:
        svc.stop()
        end_compiles(str(svc.data_dir))
    print(f"/health p99 (target < {TARGET_P99_S * 1000:g} ms under attack; the normal job succeeds):")
    for phase in phases:
        verdict = "baseline" if phase.name.startswith("none") else ("pass" if phase.ok else "FAIL")
        print(f"  {phase.name:<24} {fmt_ms(phase.p99):>10}  normal job {phase.normal_status:<10} {verdict}")
    attacked = [p for p in phases if not p.name.startswith("none")]
    ok = all(p.ok for p in attacked) and all(p.normal_status == "succeeded" for p in phases)
    print("PASS" if ok else "FAIL")
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
