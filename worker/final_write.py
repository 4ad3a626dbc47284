"""The final write of an attempt: the computed result is kept until it is stored.

While the write is tried (a large result takes time to convert and store; the database may be
down), a keeper thread goes on heartbeating the job, so the sweeper never mistakes the attempt
for a dead one. Failed tries are retried with back-off for as long as the claim holds: the write
is given up only when the database says the job is no longer this attempt's (requeued by a
sweeper after a silence longer than the heartbeat timeout, or finished elsewhere), never because
of a number of tries. On a shutdown request the retries stop after one heartbeat timeout.
"""

from __future__ import annotations

import gc
import logging
import threading
import time
from typing import Any

from app.db.repo import Claim, JobStore
from app.settings import Settings
from worker.backoff import Backoff

log = logging.getLogger("dlcc.worker")


class _LeaseKeeper(threading.Thread):
    """Heartbeats ``claim`` every ``interval`` s until stopped or the job is no longer ours."""

    def __init__(self, store: JobStore, claim: Claim, interval: float, backoff_max: float) -> None:
        super().__init__(daemon=True, name=f"lease-{claim.job_id[:8]}")
        self.store, self.claim, self.interval = store, claim, interval
        self.done = threading.Event()
        self.lost = threading.Event()
        self.backoff = Backoff(f"job {claim.job_id}: heartbeat during the final write", log, maximum=backoff_max)

    def run(self) -> None:
        wait = 0.0  # at once: the attempt may have been busy since its last heartbeat
        while not self.done.wait(wait):
            try:
                if self.store.heartbeat(self.claim) is None:
                    self.lost.set()
                    return
                self.backoff.succeeded()
                wait = self.interval
            except Exception as exc:  # the write loop reports the outage; keep trying
                wait = self.backoff.failed(exc)


def write_final(
    store: JobStore,
    settings: Settings,
    claim: Claim,
    final: tuple[str, dict[str, Any] | None, str | None],
    message: str | None = None,
    stopping: threading.Event | None = None,
) -> bool:
    """Store ``final`` = (status, result, error) for ``claim``; True once written, False when the
    job turned out to be no longer ours (the write is then refused, not lost: someone else owns
    the job)."""
    status, result, error = final
    keeper = _LeaseKeeper(store, claim, settings.heartbeat_interval, settings.heartbeat_backoff_max)
    keeper.start()
    backoff = Backoff(f"job {claim.job_id}: final write", log, first=0.5, maximum=settings.heartbeat_backoff_max)
    give_up_at: float | None = None
    try:
        while True:
            try:
                if _finish_without_gc_pauses(store, claim, status, result, error):
                    backoff.succeeded()
                    _set_message(store, claim, message)
                    return True
                log.warning("job %s: final write refused (no longer ours or already written)", claim.job_id)
                return False
            except Exception as exc:
                delay = backoff.failed(exc)
            if keeper.lost.is_set():
                log.warning("job %s: requeued elsewhere while its result was being written", claim.job_id)
                return False
            if stopping is not None and stopping.is_set() and give_up_at is None:
                give_up_at = time.monotonic() + settings.heartbeat_timeout
            if give_up_at is not None and time.monotonic() > give_up_at:
                log.error("job %s: worker stopping; result not written (the job will be run again)", claim.job_id)
                return False
            time.sleep(delay)
    finally:
        keeper.done.set()


def _finish_without_gc_pauses(
    store: JobStore, claim: Claim, status: str, result: dict[str, Any] | None, error: str | None
) -> bool:
    """:meth:`JobStore.finish` with the cyclic garbage collector paused: converting a large
    result allocates millions of objects, and the collections that triggers hold the GIL for
    seconds, starving the lease keeper's heartbeats."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        return store.finish(claim, status, result, error)
    finally:
        if enabled:
            gc.enable()


def _set_message(store: JobStore, claim: Claim, message: str | None) -> None:
    if not message:
        return
    try:
        store.set_message(claim.job_id, message)
    except Exception:  # cosmetic: the status and result are stored
        log.warning("job %s: could not store the final message", claim.job_id)
