"""The worker process: ``concurrency`` slots fed from the queue, plus a sweeper thread.

Signals: the first SIGINT drains (no new jobs, running ones finish); a second SIGINT, or
SIGTERM, stops now (solver children are killed and their jobs go back to the queue).

Faults: a message is taken from the queue only while the database answers, and a message whose
claim fails for a database error is kept and retried (given back on shutdown), never dropped.
Queue, heartbeat and sweeper failures are retried with back-off and logged once per outage.
The sweeper re-enqueues orphans (queued jobs whose message is in no queue) oldest first, at the
front of the queue, whatever the queue depth.
"""

from __future__ import annotations

import logging
import os
import signal
import socket
import threading
import time
from types import FrameType

from app.db.repo import Claim, JobStore
from app.services.queue import JobQueue
from app.settings import Settings
from app.solver.parallel import share_cores
from worker import metrics
from worker.backoff import Backoff
from worker.spares import Spares
from worker.supervisor import Attempt

ORPHAN_AGE = 5.0  # s: a queued job whose message is in no queue this long is re-enqueued

log = logging.getLogger("dlcc.worker")


class Worker:
    """Claims job ids from the queue and runs each in a supervised child process."""

    def __init__(self, settings: Settings, concurrency: int = 1, name: str | None = None) -> None:
        if concurrency < 1:
            raise ValueError("concurrency must be at least 1")
        self.settings = settings
        self.concurrency = concurrency
        self.worker_id = name or f"{socket.gethostname()}:{os.getpid()}"
        self.store = JobStore.from_url(settings.resolved_database_url)
        self.queue = JobQueue(settings)
        self.draining = threading.Event()
        self.stop_now = threading.Event()
        self._slots = threading.Semaphore(concurrency)
        self._active: set[threading.Thread] = set()
        self._lock = threading.Lock()
        self.jobs_done = 0
        self.spares: Spares | None = None  # started by run() (settings.spare_children)
        most = settings.heartbeat_backoff_max
        self._queue_backoff = Backoff("queue read", log, maximum=most)
        self._db_backoff = Backoff("database", log, maximum=most)
        self._sweep_backoff = Backoff("sweeper pass", log, maximum=most)

    # ------------------------------------------------------------------ signals
    def install_signal_handlers(self) -> None:
        signal.signal(signal.SIGINT, self._on_sigint)
        signal.signal(signal.SIGTERM, self._on_sigterm)

    def _on_sigint(self, _sig: int, _frame: FrameType | None) -> None:
        if self.draining.is_set():
            log.warning("second SIGINT: stopping now")
            self.stop_now.set()
        else:
            log.warning("SIGINT: draining (running jobs finish; SIGINT again to stop now)")
            self.draining.set()

    def _on_sigterm(self, _sig: int, _frame: FrameType | None) -> None:
        log.warning("SIGTERM: stopping now")
        self.draining.set()
        self.stop_now.set()

    # ------------------------------------------------------------------ main loop
    def run(self) -> None:
        log.info("worker %s: %d slot(s), queue %s", self.worker_id, self.concurrency, self._queue_label())
        sweeper = threading.Thread(target=self._sweep_loop, daemon=True, name="sweeper")
        sweeper.start()
        if self.settings.spare_children:
            self.spares = Spares(self.settings, self.concurrency)
            self.spares.start()
        try:
            while not self.draining.is_set():
                if not self._slots.acquire(timeout=0.2):
                    continue
                if not self._database_answers():
                    self._slots.release()
                    continue
                job_id = self._dequeue()
                if job_id is None:
                    self._slots.release()
                    if self._sqlite_queue:
                        self.draining.wait(self.settings.poll_interval)
                    continue
                if self.draining.is_set():  # got a message while starting to drain: give it back
                    self.queue.enqueue(job_id)
                    self._slots.release()
                    break
                t = threading.Thread(target=self._handle, args=(job_id,), name=f"job-{job_id[:8]}")
                with self._lock:
                    self._active.add(t)
                t.start()
        finally:
            self._wait_active()
            if self.spares is not None:
                self.spares.close()
            self.store.dispose()
            log.info("worker %s: stopped after %d job(s)", self.worker_id, self.jobs_done)

    @property
    def _sqlite_queue(self) -> bool:
        return not self.settings.queue_url

    def _queue_label(self) -> str:
        return (
            self.settings.queue_url.split("@")[-1]
            if self.settings.queue_url
            else str(self.settings.queue_file)
        )

    def _dequeue(self) -> str | None:
        try:
            job_id = self.queue.dequeue()
        except Exception as exc:
            metrics.dependency_failed("queue")
            self.draining.wait(self._queue_backoff.failed(exc))
            return None
        self._queue_backoff.succeeded()
        return job_id

    def _database_answers(self) -> bool:
        """True when the database answered the last call (or answers a ping now); else waits
        the back-off delay: no message is taken while no claim can be made."""
        if not self._db_backoff.failing:
            return True
        try:
            self.store.ping()
        except Exception as exc:
            self.draining.wait(self._db_backoff.failed(exc))
            return False
        self._db_backoff.succeeded()
        return True

    def _claim(self, job_id: str) -> Claim | None:
        """Claim ``job_id``, retrying database errors with back-off while the message is held;
        on shutdown the message goes back to the queue. None when it is not claimable."""
        while True:
            try:
                claim = self.store.claim(job_id, self.worker_id)
            except Exception as exc:
                metrics.dependency_failed("database")
                delay = self._db_backoff.failed(exc)
                if self.stop_now.is_set() or self.draining.is_set():
                    self._enqueue_quietly(job_id)
                    return None
                self.stop_now.wait(delay)
                continue
            self._db_backoff.succeeded()
            return claim

    def _wait_active(self) -> None:
        while True:
            with self._lock:
                threads = list(self._active)
            if not threads:
                return
            for t in threads:
                t.join(timeout=0.2)

    def _handle(self, job_id: str) -> None:
        try:
            claim = self._claim(job_id)
            if claim is None:
                log.info("job %s: not claimable (duplicate message, cancelled or finished)", job_id)
                return
            log.info("job %s: attempt %d started", job_id, claim.attempt)
            t0 = time.monotonic()
            attempt = Attempt(self.store, self.settings, claim, self.stop_now, self.spares)
            outcome = attempt.run()
            log.info("job %s: attempt %d -> %s", job_id, claim.attempt, outcome)
            metrics.attempt_ended(outcome, time.monotonic() - t0)
            attempt.write_downloads()
            if outcome == "released":
                self._enqueue_quietly(job_id, front=True)
        except Exception:
            log.exception("job %s: supervisor crashed", job_id)
        finally:
            self.jobs_done += 1
            with self._lock:
                self._active.discard(threading.current_thread())
            self._slots.release()

    def _enqueue_quietly(self, job_id: str, front: bool = False) -> None:
        try:
            self.queue.enqueue(job_id, front=front)
            self.store.mark_enqueued(job_id)
        except Exception as exc:
            log.warning("job %s: could not re-enqueue (%s); the sweeper will", job_id, type(exc).__name__)

    # ------------------------------------------------------------------ sweeper
    def sweep_once(self, stale: bool = True) -> None:
        """Requeue stale running jobs (unless ``stale`` is False); re-enqueue queued jobs whose
        message was lost."""
        requeued, failed = (
            self.store.sweep_stale(self.settings.heartbeat_timeout, self.settings.max_attempts) if stale else ([], [])
        )
        for job_id in requeued:
            log.warning("job %s: worker lost; requeued", job_id)
            self._enqueue_quietly(job_id, front=True)  # older than what waits: next in line
        for job_id in failed:
            log.error("job %s: worker lost too many times; failed", job_id)
        candidates = self.store.orphaned_queued(older_than=ORPHAN_AGE, limit=1000)
        if not candidates:
            return
        waiting = self.queue.pending()
        orphans = [j for j in candidates if j not in waiting]  # oldest first
        if not orphans:
            return
        for job_id in orphans:
            log.warning("job %s: queued but not in the queue; re-enqueued at the front", job_id)
        try:
            self.queue.enqueue_front(orphans)
        except Exception as exc:
            log.warning("could not re-enqueue %d orphan(s) (%s); next sweep", len(orphans), type(exc).__name__)
            return
        for job_id in orphans:
            self.store.mark_enqueued(job_id)

    def _sweep_loop(self) -> None:
        """Sweep every interval. After an outage of the database the stale sweep waits a grace
        period: the live workers' heartbeats could not be written either, and get the time of
        a few heartbeats (and their back-off) to land before anyone is taken for dead."""
        interval = self.settings.resolved_sweep_interval
        grace = 4 * self.settings.heartbeat_interval + 2 * self.settings.heartbeat_backoff_max
        stale_after = 0.0
        while not self.draining.is_set():
            wait = interval
            try:
                recovering = self._sweep_backoff.failing
                self.sweep_once(stale=not recovering and time.monotonic() >= stale_after)
                if recovering:
                    stale_after = time.monotonic() + grace
                self._sweep_backoff.succeeded()
            except Exception as exc:
                wait = max(interval, self._sweep_backoff.failed(exc))
            self.draining.wait(wait)


def run_worker(settings: Settings, concurrency: int = 1) -> None:
    """Entry point of ``dlcc worker``: configure logging, run until drained or stopped."""
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    settings.ensure_data_dir()
    metrics.configure(settings)
    os.environ.update(share_cores(concurrency))  # the job children of this worker share the cores
    w = Worker(settings, concurrency)
    w.install_signal_handlers()
    t0 = time.monotonic()
    try:
        w.run()
    finally:
        metrics.process_exited()
    log.info("worker ran %.1f s", time.monotonic() - t0)
