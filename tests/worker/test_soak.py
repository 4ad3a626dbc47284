"""Soak with faults (issue 13, "done when"): 200 cheap jobs on Redis + PostgreSQL with 4 worker
processes while one worker is SIGKILLed every 5-10 s, PostgreSQL is stopped for 15 s once and
Redis is restarted once (losing every waiting message). Every job must end exactly once,
succeeded, with one stored result; no result may be computed twice because a write was given up;
the oldest job's wait is printed and bounded.

``DLCC_SOAK_JOBS`` lowers the job count for a try on a loaded machine; CI runs the 200.

Time is judged by progress, not by a fixed deadline: the run fails when no job has ended for
``STALL`` s (a stuck queue, a lost job) or after ``CAP`` s in all. A fixed 900 s deadline was
met in 4-7 min on an idle 2-core machine (402 s on 2026-12-21) but missed on one with a third of its CPU stolen
(tiny jobs took 10-18 s each under 4 workers and the kills), where nothing was wrong but speed;
speed is not what this test is about.

The services are private (their own PostgreSQL cluster and Redis server on free ports), so that
stopping them disturbs nothing else on the machine."""

from __future__ import annotations

import collections
import os
import random
import re
import signal
import threading
import time
import uuid
from collections.abc import Iterator
from datetime import datetime
from typing import Any

import httpx
import pytest
from sqlalchemy import create_engine, text

from app.db.models import TERMINAL_STATUSES
from tests.api.harness import AUTH, Service, quick_job
from tests.conftest import require
from tests.worker.private_services import PrivatePostgres, PrivateRedis, available

pytestmark = pytest.mark.full  # make test-all only: a long soak

JOBS = int(os.environ.get("DLCC_SOAK_JOBS", "200"))  # fewer only to try it on a busy machine
WORKERS = 4
SUBMIT_EVERY = 0.45  # s between submissions
PG_DOWN_AT, PG_DOWN_FOR = 25.0, 15.0  # s after the start
REDIS_RESTART_AT = 60.0
STALL = 300.0  # s without any job ending (a kill, the outage and a restart together take < 60 s)
CAP = 2700.0  # s for the whole run (4-7 min on an idle 2-core machine, 15+ min on a slow one)
PROGRESS_EVERY = 10.0  # s between counts of ended jobs


def tiny_job(i: int) -> dict[str, Any]:
    doc = quick_job(f"soak-{i}")
    doc["discretization"] = {"elements": 4, "degree": 3}
    return doc


@pytest.fixture
def private_services() -> Iterator[tuple[PrivatePostgres, PrivateRedis]]:
    require(available(), "initdb/pg_ctl (/usr/lib/postgresql/*/bin) and redis-server")
    pg, rd = PrivatePostgres(), PrivateRedis()
    try:
        pg.start()
        rd.start()
        yield pg, rd
    finally:
        rd.stop()
        pg.destroy()


class Submitter(threading.Thread):
    """Submits the jobs at a steady pace; honours 503 + Retry-After; one Idempotency-Key per job."""

    def __init__(self, svc: Service) -> None:
        super().__init__(daemon=True)
        self.svc = svc
        self.ids: list[str] = []
        self.unavailable = 0  # 503 answers (all with Retry-After)
        self.bad: list[str] = []  # any other non-202 answer

    def run(self) -> None:
        with httpx.Client(base_url=self.svc.base + "/api/v1", timeout=30) as c:
            for i in range(JOBS):
                key = f"soak-{uuid.uuid4()}"
                while True:
                    try:
                        r = c.post("/jobs", json=tiny_job(i), headers={**AUTH, "Idempotency-Key": key})
                    except httpx.HTTPError:
                        time.sleep(1.0)
                        continue
                    if r.status_code == 202:
                        self.ids.append(r.json()["id"])
                        break
                    if r.status_code == 503 and r.headers.get("Retry-After"):
                        self.unavailable += 1
                        time.sleep(min(float(r.headers["Retry-After"]), 2.0))
                        continue
                    self.bad.append(f"{r.status_code} {r.text[:200]}")
                    time.sleep(1.0)
                time.sleep(SUBMIT_EVERY)


class Progress:
    """Counts ended jobs every ``PROGRESS_EVERY`` s while PostgreSQL is up; knows when the last
    count rose (s, monotonic clock)."""

    def __init__(self, url: str, t0: float) -> None:
        self.url, self.ended, self.last_rise, self.last_check = url, 0, t0, t0

    def check(self, now: float, pg_up: bool) -> None:
        if not pg_up or now - self.last_check < PROGRESS_EVERY:
            return
        self.last_check = now
        try:
            ended = sum(r.status in TERMINAL_STATUSES for r in _rows(self.url))
        except Exception:  # the database restarting: count again next time
            return
        if ended > self.ended:
            self.ended, self.last_rise = ended, now


def _rows(url: str) -> list[Any]:
    engine = create_engine(url)
    try:
        with engine.connect() as c:
            return list(
                c.execute(
                    text(
                        "SELECT id, status, attempts, result IS NOT NULL AS has_result, error, "
                        "EXTRACT(EPOCH FROM created_at) AS created, "
                        "EXTRACT(EPOCH FROM finished_at - started_at) AS run FROM jobs"
                    )
                )
            )
    finally:
        engine.dispose()


def _first_starts(logs: str) -> dict[str, float]:
    """Job id -> epoch (s) of its first "attempt 1 started" log line (worker logs: local time)."""
    out: dict[str, float] = {}
    for stamp, job_id in re.findall(r"^(\S+ \S+) INFO dlcc.worker: job (\S+): attempt 1 started", logs, re.M):
        t = datetime.strptime(stamp, "%Y-%m-%d %H:%M:%S,%f").astimezone().timestamp()
        out[job_id] = min(t, out.get(job_id, t))
    return out


def _all_logs(svc: Service) -> str:
    return "\n".join(
        (svc.data_dir / f"worker-{i}.log").read_text(errors="replace") for i in range(len(svc.workers))
    )


@pytest.mark.slow
@pytest.mark.services
@pytest.mark.timeout(CAP + 300)
def test_soak_200_jobs_through_kills_a_database_outage_and_a_redis_restart(
    service_factory, private_services: tuple[PrivatePostgres, PrivateRedis]
) -> None:
    pg, rd = private_services
    svc: Service = service_factory(
        database_url=pg.url, queue_url=rd.url, queue_name="soak", max_attempts=10, heartbeat_timeout=20
    )
    svc.migrate()
    svc.start_api()
    alive = [svc.start_worker() for _ in range(WORKERS)]
    rng = random.Random(13)
    submitter = Submitter(svc)
    t0 = time.monotonic()
    submitter.start()
    kills, next_kill = 0, t0 + rng.uniform(5, 10)
    pg_down = pg_done = redis_done = False
    health_during_outage: list[int] = []
    progress = Progress(pg.url, t0)
    with svc.client() as c:
        while True:
            now = time.monotonic()
            progress.check(now, pg_up=not pg_down or pg_done)
            stalled, ended = now - progress.last_rise, progress.ended
            assert stalled < STALL, f"no job ended for {stalled:.0f} s ({ended} ended)\n{_all_logs(svc)[-4000:]}"
            assert now - t0 < CAP, f"not done after {CAP} s ({ended} ended)\n{_all_logs(svc)[-4000:]}"
            if not pg_down and now - t0 >= PG_DOWN_AT:
                pg.stop()
                pg_down = True
                time.sleep(2.0)
                health_during_outage.append(c.get("/health").status_code)
            elif pg_down and not pg_done and now - t0 >= PG_DOWN_AT + PG_DOWN_FOR:
                pg.start()
                pg_done = True
            if not redis_done and now - t0 >= REDIS_RESTART_AT:
                rd.stop()
                rd.start()
                redis_done = True
            if now >= next_kill:
                victim = alive.pop(rng.randrange(len(alive)))
                victim.send_signal(signal.SIGKILL)
                victim.wait(timeout=10)
                kills += 1
                alive.append(svc.start_worker())
                next_kill = now + rng.uniform(5, 10)
            if pg_done and not submitter.is_alive() and len(submitter.ids) == JOBS:
                rows = _rows(pg.url)
                if rows and all(r.status in TERMINAL_STATUSES for r in rows):
                    break
            time.sleep(0.5)
    duration = time.monotonic() - t0
    rows = _rows(pg.url)
    logs = _all_logs(svc)
    first_start = _first_starts(logs)
    # queue wait: from submission to the first start (later attempts follow kills, not the queue)
    waits = sorted(first_start[r.id] - float(r.created) for r in rows)
    print(
        f"\nsoak: {len(rows)} jobs, {kills} SIGKILLs, PostgreSQL down {PG_DOWN_FOR:g} s, Redis restarted; "
        f"oldest wait {waits[-1]:.1f} s (median {waits[len(waits) // 2]:.1f} s), duration {duration:.0f} s, "
        f"503 answers during the outage {submitter.unavailable}, max attempts {max(r.attempts for r in rows)}, "
        f"load average {os.getloadavg()[0]:.1f}"
    )
    assert submitter.bad == []
    assert submitter.unavailable > 0, "a POST during the outage is answered 503 with Retry-After"
    assert health_during_outage == [503]
    assert len(rows) == JOBS and {r.id for r in rows} == set(submitter.ids), "one row per submitted job"
    assert collections.Counter(r.status for r in rows) == {"succeeded": JOBS}, [r.error for r in rows if r.error]
    assert all(r.has_result for r in rows)
    done = collections.Counter(re.findall(r"job (\S+): attempt \d+ -> succeeded", logs))
    assert max(done.values()) == 1, "no job finished twice"
    for given_up in ("final write refused", "result not written", "requeued elsewhere while its result"):
        assert given_up not in logs, "a computed result was given up"
    assert kills >= int(duration / 10) - 1
    # FIFO worst case: every job's run on the 4 workers, each kill silencing a slot for up to one
    # heartbeat timeout, plus the outage; a job starved behind newer ones exceeds it
    mean_run = sum(float(r.run) for r in rows) / len(rows)
    bound = (JOBS * mean_run + kills * 20) / WORKERS + PG_DOWN_FOR + 30
    assert waits[-1] < bound, f"the oldest job waited {waits[-1]:.0f} s (bound {bound:.0f} s)"
    # no job is overtaken by more than a few newer ones (orphans go back at the front, oldest first)
    created = {r.id: float(r.created) for r in rows}
    overtaken = max(
        sum(1 for k in rows if created[k.id] > created[j.id] and first_start[k.id] < first_start[j.id])
        for j in rows
    )
    print(f"soak: at most {overtaken} newer jobs started before an older one")
    assert overtaken <= 3 * WORKERS + 10
