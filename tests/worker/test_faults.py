"""Worker-side faults of issue 13 (item 9 and the measured faults): JSON queue messages, orphans
re-enqueued in age order whatever the queue depth, one log line per outage, the result kept
until it is written, no message taken that cannot be claimed, the per-child memory limit."""

from __future__ import annotations

import json
import logging
import pickle
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from sqlalchemy import text

from app.db.migrate import upgrade
from app.db.repo import JobStore
from app.services.queue import JobQueue
from app.settings import Settings
from tests.api.harness import REPO, Service, quick_job, small_job, solver_children
from tests.conftest import require
from tests.worker.private_services import PrivatePostgres, PrivateRedis, available, postgres_bin
from worker.consumer import Worker
from worker.final_write import write_final


class _Boom:
    """Unpickling this would create a file: the proof that a message was executed."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def __reduce__(self):
        return (Path.touch, (self.path,))


@pytest.fixture
def settings(tmp_path: Path) -> Settings:
    return Settings(data_dir=tmp_path)


@pytest.fixture
def store(settings: Settings) -> Iterator[JobStore]:
    upgrade(settings.resolved_database_url)
    s = JobStore.from_url(settings.resolved_database_url)
    yield s
    s.dispose()


def test_messages_are_json_and_a_pickled_message_never_runs(settings: Settings, tmp_path: Path) -> None:
    q = JobQueue(settings)
    q.enqueue("job-1")
    assert q.storage.enqueued_items() == [b'{"job_id":"job-1"}']
    proof = tmp_path / "executed"
    q.storage.enqueue(pickle.dumps(_Boom(proof)))
    q.storage.enqueue(b'{"job_id": "x; rm -rf /"}')
    assert q.dequeue() == "job-1"
    assert q.dequeue() is None and q.dequeue() is None  # dropped, not run
    assert not proof.exists()


def _age(store: JobStore, job_id: str, seconds: float) -> None:
    with store.engine.begin() as c:
        c.execute(
            text("UPDATE jobs SET created_at = datetime('now', :d), enqueued_at = NULL WHERE id = :id"),
            {"d": f"-{seconds:g} seconds", "id": job_id},
        )


def test_orphans_are_reenqueued_first_in_age_order_while_newer_jobs_wait(
    settings: Settings, store: JobStore
) -> None:
    """Redis lost the messages of two old jobs; newer jobs keep arriving: the old ones go next."""
    worker = Worker(settings, name="sweeper")
    q = worker.queue
    oldest, _ = store.create(small_job("oldest"))
    older, _ = store.create(small_job("older"))
    _age(store, oldest.id, 90)
    _age(store, older.id, 60)
    newer = []
    for i in range(3):
        job, _ = store.create(small_job(f"newer {i}"))
        q.enqueue(job.id)
        newer.append(job.id)
    worker.sweep_once()
    assert [q.dequeue() for _ in range(5)] == [oldest.id, older.id, *newer]
    worker.sweep_once()  # their messages are out now, but they were re-enqueued just now
    assert q.depth() == 0
    worker.store.dispose()


def test_a_failing_queue_is_logged_once_and_retried_with_back_off(
    settings: Settings, store: JobStore, caplog: pytest.LogCaptureFixture
) -> None:
    dead = settings.model_copy(update={"queue_url": "redis://127.0.0.1:1/0", "heartbeat_backoff_max": 0.4})
    worker = Worker(dead, name="w")
    caplog.set_level(logging.INFO, "dlcc.worker")
    t0 = time.monotonic()
    for _ in range(5):
        assert worker._dequeue() is None
    elapsed = time.monotonic() - t0
    failures = [r for r in caplog.records if "queue read failed" in r.getMessage()]
    assert len(failures) == 1 and not any(r.exc_info for r in caplog.records)
    assert elapsed >= 0.2 + 0.4 + 0.4 + 0.4 + 0.4 - 0.1  # doubling from 0.2 s, capped at 0.4 s
    worker.store.dispose()


@pytest.fixture
def private_pg() -> Iterator[PrivatePostgres]:
    require(postgres_bin() is not None and available(), "initdb/pg_ctl (/usr/lib/postgresql/*/bin)")
    pg = PrivatePostgres()
    pg.start()
    try:
        yield pg
    finally:
        pg.destroy()


@pytest.mark.slow
def test_a_computed_result_survives_a_database_outage_longer_than_the_old_retries(
    private_pg: PrivatePostgres, tmp_path: Path
) -> None:
    """The old supervisor gave up after 4 tries (~7.5 s) and logged success; 12 s down now only
    delays the write."""
    upgrade(private_pg.url)
    store = JobStore.from_url(private_pg.url)
    settings = Settings(data_dir=tmp_path, database_url=private_pg.url, heartbeat_interval=0.2)
    job, _ = store.create(small_job())
    claim = store.claim(job.id, "w1")
    assert claim is not None
    private_pg.stop()
    outcome: list[bool] = []
    writer = threading.Thread(
        target=lambda: outcome.append(
            write_final(store, settings, claim, ("succeeded", {"status": "succeeded", "dlcc_kg": 2.5}, None))
        )
    )
    writer.start()
    time.sleep(12.0)
    assert writer.is_alive() and outcome == []  # still holding the result
    private_pg.start()
    writer.join(30)
    assert outcome == [True]
    row = store.get(job.id)
    assert row.status == "succeeded" and row.dlcc_kg == 2.5 and row.result["dlcc_kg"] == 2.5
    store.dispose()


@pytest.mark.slow
def test_no_message_is_lost_to_a_claim_during_a_database_outage(private_pg: PrivatePostgres, tmp_path: Path) -> None:
    """The old worker pulled every message while the database was down and dropped each on the
    failed claim; now at most one message per slot is held, and every job is claimed after."""
    upgrade(private_pg.url)
    settings = Settings(data_dir=tmp_path, database_url=private_pg.url, heartbeat_backoff_max=0.5)
    store = JobStore.from_url(private_pg.url)
    q = JobQueue(settings)
    ids = []
    for i in range(4):
        job, _ = store.create(quick_job(f"outage {i}"))
        q.enqueue(job.id)
        ids.append(job.id)
    private_pg.stop()
    worker = Worker(settings, concurrency=2, name="w")
    runner = threading.Thread(target=worker.run, daemon=True)
    runner.start()
    time.sleep(5.0)
    assert q.depth() >= 2  # two held (one per slot), the rest untouched
    private_pg.start()
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        rows = {store.get(i, full=False).status for i in ids}
        if rows <= {"succeeded", "failed", "infeasible"}:
            break
        time.sleep(0.5)
    worker.draining.set()
    runner.join(60)
    statuses = [store.get(i, full=False).status for i in ids]
    assert statuses == ["succeeded"] * 4, statuses
    store.dispose()


@pytest.mark.slow
def test_a_solver_child_over_its_memory_limit_fails_the_job_with_that_reason(service_factory) -> None:
    limit = 300_000_000  # bytes: below what importing the solver and building the NLP needs
    svc: Service = service_factory(job_memory_limit=limit)
    svc.start_api()
    worker = svc.start_worker()
    with svc.client() as c:
        job = svc.submit(c, quick_job("over the memory limit"))
        seen_limit = None
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and seen_limit is None:
            for pid in solver_children(worker.pid):
                try:
                    lines = Path(f"/proc/{pid}/limits").read_text().splitlines()
                except OSError:
                    continue
                soft = next(line for line in lines if line.startswith("Max address space")).split()[3]
                if soft.isdigit():  # "unlimited" until the child has set its limit
                    seen_limit = int(soft)
            if c.get(f"/jobs/{job['id']}").json()["status"] not in ("queued", "running"):
                break
            time.sleep(0.02)
        done = svc.wait_status(c, job["id"], {"succeeded", "infeasible", "failed", "cancelled"}, timeout=120)
    assert seen_limit in (None, limit)  # the OS holds the child to it (when seen alive)
    assert done["status"] == "failed"
    assert done["error"].startswith("memory limit exceeded (DLCC_JOB_MEMORY_LIMIT = 0.279 GiB)"), done["error"]


@pytest.mark.slow
def test_a_solve_out_of_memory_is_failed_with_the_memory_limit_not_reported_infeasible(service_factory) -> None:
    """Issue 28, item 5: under 400 MB MUMPS's allocation fails inside IPOPT, which ends the seed's
    bound solve Restoration_Failed at iteration 1; that was reported as an infeasible path with a
    physical reason. The same job under 2 GiB succeeds (so the path is feasible): under the small
    limit the job must fail, naming the memory limit."""
    document = json.loads((REPO / "examples" / "seed-harmonic.json").read_text())
    outcomes = {}
    for limit in (400_000_000, 2 * 2**30):
        svc: Service = service_factory(job_memory_limit=limit)
        svc.start_api()
        svc.start_worker()
        with svc.client() as c:
            job = svc.submit(c, document)
            outcomes[limit] = svc.wait_status(c, job["id"], {"succeeded", "infeasible", "failed"}, timeout=300)
        svc.stop()
    assert outcomes[2 * 2**30]["status"] == "succeeded", outcomes[2 * 2**30]
    small = outcomes[400_000_000]
    assert small["status"] == "failed", small
    assert small["error"].startswith("memory limit exceeded (DLCC_JOB_MEMORY_LIMIT = 0.373 GiB)"), small["error"]
    assert "Restoration_Failed at iteration" in small["error"], small["error"]


def test_the_queue_works_behind_requirepass_and_compose_sets_one(tmp_path: Path) -> None:
    import shutil

    import redis
    import yaml

    require(shutil.which("redis-server") is not None, "redis-server")
    server = PrivateRedis(password="s3cret-queue")
    server.start()
    try:
        anonymous = JobQueue(Settings(data_dir=tmp_path, queue_url=server.url.replace(":s3cret-queue@", "")))
        with pytest.raises(redis.exceptions.AuthenticationError):
            anonymous.enqueue("job-1")  # a writer without the password cannot plant messages
        q = JobQueue(Settings(data_dir=tmp_path, queue_url=server.url))
        q.enqueue("job-1")
        assert q.dequeue() == "job-1"
    finally:
        server.stop()
    compose = yaml.safe_load((Path(__file__).resolve().parents[2] / "docker" / "compose.yaml").read_text())
    assert "--requirepass" in " ".join(compose["services"]["redis"]["command"])
    assert compose["x-dlcc-env"]["DLCC_QUEUE_URL"].startswith("redis://:${REDIS_PASSWORD")


def test_a_slow_final_write_keeps_the_job_alive_for_the_sweeper(settings: Settings, store: JobStore) -> None:
    """Converting and storing a large result takes longer than the heartbeat timeout here; the
    old supervisor sent no heartbeat meanwhile, so a sweeper requeued the job and the computed
    result was refused."""
    timeout = 2.0  # s: longer than a garbage-collector pause of this process, shorter than the write
    fast = settings.model_copy(update={"heartbeat_interval": 0.05})
    from app.db.jsonsafe import jsonable

    sample = [[float(i), 0.5] for i in range(100_000)]
    t = time.monotonic()
    jsonable(sample)
    rows = min(2_000_000, int(100_000 * 3 * timeout / max(time.monotonic() - t, 1e-3)))  # ~3 timeouts
    big = {"status": "succeeded", "dlcc_kg": 1.0, "series": {"q": [[float(i), 0.5] for i in range(rows)]}}
    job, _ = store.create(small_job())
    claim = store.claim(job.id, "w1")
    t0 = time.monotonic()
    requeued: list[str] = []
    stop = threading.Event()

    def sweep() -> None:
        while not stop.is_set():
            requeued.extend(store.sweep_stale(heartbeat_timeout=timeout, max_attempts=3)[0])
            time.sleep(0.05)

    sweeper = threading.Thread(target=sweep, daemon=True)
    sweeper.start()
    try:
        written = write_final(store, fast, claim, ("succeeded", big, None))
    finally:
        stop.set()
        sweeper.join(10)
    elapsed = time.monotonic() - t0
    assert elapsed > timeout, f"the write took {elapsed:.2f} s: not slower than the timeout"
    assert requeued == [] and written
    row = store.get(job.id)
    assert row.status == "succeeded" and row.attempts == 1 and len(row.result["series"]["q"]) == rows


@pytest.mark.slow
def test_a_post_during_a_database_outage_gets_503_with_retry_after(
    service_factory, private_pg: PrivatePostgres
) -> None:
    """It got a plain-text 500; /health says which dependency is down."""
    from tests.api.harness import AUTH

    svc: Service = service_factory(database_url=private_pg.url)
    svc.migrate()
    svc.start_api()
    private_pg.stop()
    with svc.client() as c:
        r = c.post("/jobs", json=quick_job("during the outage"), headers=AUTH)
        health = c.get("/health")
    private_pg.start()
    assert r.status_code == 503 and r.headers["Retry-After"] == "5"
    assert r.json() == {"detail": "the database is unavailable; retry shortly (see /health)"}
    assert health.status_code == 503 and health.json()["database"].startswith("error: ")
