"""One attempt of one job: the solver runs in a child process that this thread supervises.

The supervisor heartbeats the job row, copies throttled progress into it, polls
``cancel_requested`` (every ``heartbeat_interval``, so a cancel lands well within 2 s), enforces
the hard time limit by killing the child, and writes the final status and result in one
transaction, guarded by the claim's fencing token (worker id + attempt).
"""

from __future__ import annotations

import json
import logging
import os
import queue
import subprocess
import sys
import threading
import time
from functools import partial
from typing import Any

from app.db.models import JobStatus
from app.db.repo import Claim, JobStore
from app.settings import Settings
from worker.procutil import child_preexec

log = logging.getLogger("dlcc.worker")

RESULT_STATUSES = {s.value for s in JobStatus} - {JobStatus.queued.value, JobStatus.running.value}


class Attempt:
    """Run ``claim`` to completion (or cancellation, time limit, loss, shutdown)."""

    def __init__(self, store: JobStore, settings: Settings, claim: Claim, stop_now: threading.Event) -> None:
        self.store = store
        self.settings = settings
        self.claim = claim
        self.stop_now = stop_now
        self.messages: queue.Queue[dict[str, Any] | None] = queue.Queue()
        self.proc: subprocess.Popen[bytes] | None = None

    # ------------------------------------------------------------------ child process
    def _spawn(self) -> None:
        read_fd, write_fd = os.pipe()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "worker.child", str(write_fd)],
            stdin=subprocess.PIPE,
            stdout=subprocess.DEVNULL,
            pass_fds=(write_fd,),
            preexec_fn=partial(child_preexec, os.getpid()),  # needed for PDEATHSIG
            close_fds=True,
        )
        os.close(write_fd)
        threading.Thread(target=self._read, args=(read_fd,), daemon=True, name="child-reader").start()
        assert self.proc.stdin is not None
        try:
            self.proc.stdin.write(json.dumps(self.claim.document).encode())
            self.proc.stdin.close()
        except BrokenPipeError:
            pass

    def _read(self, fd: int) -> None:
        with os.fdopen(fd, "r", encoding="utf-8") as fh:
            for line in fh:
                try:
                    self.messages.put(json.loads(line))
                except json.JSONDecodeError:
                    log.warning("job %s: unreadable message from solver child", self.claim.job_id)
        self.messages.put(None)

    def _kill(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
        if self.proc is not None:
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                log.error("job %s: solver child %s did not die", self.claim.job_id, self.proc.pid)

    # ------------------------------------------------------------------ supervision
    def run(self) -> str:
        """Returns what happened: a final job status, ``released`` or ``lost``."""
        job = self.claim.job_id
        self._spawn()
        assert self.proc is not None
        started = time.monotonic()
        deadline = started + self.settings.job_time_limit
        next_beat = started
        progress: dict[str, Any] | None = None
        outcome: dict[str, Any] | None = None
        eof = False
        try:
            while True:
                try:
                    msg = self.messages.get(timeout=0.05)
                except queue.Empty:
                    msg = {}
                if msg is None:
                    eof = True
                elif msg.get("type") == "progress":
                    progress = msg
                elif msg.get("type") in ("result", "error"):
                    outcome = msg
                if eof and (self.proc.poll() is not None or self._wait_exit(1.0)):
                    break
                now = time.monotonic()
                if self.stop_now.is_set():
                    self._kill()
                    self.store.release(self.claim, "worker stopped; requeued")
                    return "released"
                if now >= deadline:
                    self._kill()
                    limit = self.settings.job_time_limit
                    self._finish(JobStatus.failed, None, f"time limit exceeded ({limit:g} s); solver stopped")
                    return JobStatus.failed.value
                if now >= next_beat:
                    next_beat = now + self.settings.heartbeat_interval
                    verdict = self._beat(progress)
                    if verdict is None:
                        self._kill()
                        log.warning("job %s: no longer owned by this worker; abandoned", job)
                        return "lost"
                    if verdict:
                        self._kill()
                        self._finish(JobStatus.cancelled, None, None, message="cancelled on request")
                        return JobStatus.cancelled.value
        finally:
            self._kill()
        return self._conclude(outcome, self.proc.returncode)

    def _wait_exit(self, timeout: float) -> bool:
        assert self.proc is not None
        try:
            self.proc.wait(timeout=timeout)
            return True
        except subprocess.TimeoutExpired:
            return False

    def _beat(self, progress: dict[str, Any] | None) -> bool | None:
        try:
            if progress is None:
                return self.store.heartbeat(self.claim)
            return self.store.heartbeat(
                self.claim,
                progress=progress.get("fraction"),
                stage=progress.get("stage"),
                iteration=progress.get("iteration"),
                message=progress.get("message"),
            )
        except Exception:  # database hiccup: keep solving, the heartbeat timeout is generous
            log.exception("job %s: heartbeat failed", self.claim.job_id)
            return False

    def _finish(
        self, status: str, result: dict[str, Any] | None, error: str | None, message: str | None = None
    ) -> None:
        for delay in (0.0, 0.5, 2.0, 5.0):
            time.sleep(delay)
            try:
                if not self.store.finish(self.claim, status, result, error):
                    log.warning(
                        "job %s: final write refused (no longer ours or already written)", self.claim.job_id
                    )
                elif message:
                    self.store.set_message(self.claim.job_id, message)
                return
            except Exception:
                log.exception("job %s: final write failed; retrying", self.claim.job_id)

    def _conclude(self, outcome: dict[str, Any] | None, returncode: int | None) -> str:
        if outcome is not None and outcome.get("type") == "result":
            result = outcome.get("result") or {}
            status = str(result.get("status", "failed"))
            if status not in RESULT_STATUSES:
                status = JobStatus.failed.value
            error = None
            if status == JobStatus.infeasible:
                error = str((result.get("infeasibility") or {}).get("reason") or result.get("message") or "")
            elif status == JobStatus.failed:
                error = str(result.get("message") or "solver reported failure")
            self._finish(status, result, error or None)
            return status
        if outcome is not None and outcome.get("type") == "error":
            if outcome.get("kind") == "spec":
                error = f"{outcome.get('field')}: {outcome.get('message')}"
            else:
                error = str(outcome.get("message"))
                log.error("job %s: solver raised\n%s", self.claim.job_id, outcome.get("traceback", ""))
            self._finish(JobStatus.failed, None, error)
            return JobStatus.failed.value
        self._finish(JobStatus.failed, None, f"solver process exited with code {returncode} and no result")
        return JobStatus.failed.value
