"""One attempt of one job: the solver runs in a child process that this thread supervises.

The supervisor heartbeats the job row, copies throttled progress into it, polls
``cancel_requested`` (every ``heartbeat_interval``, so a cancel lands well within 2 s), enforces
the hard time limit by killing the child, and writes the final status and result in one
transaction, guarded by the claim's fencing token (worker id + attempt), keeping the result
until it is stored (:mod:`worker.final_write`). Each child runs under the address-space limit
``DLCC_JOB_MEMORY_LIMIT``; a child that hits it ends the job as failed with that reason.
"""

from __future__ import annotations

import collections
import json
import logging
import os
import queue
import subprocess
import sys
import threading
import time
from typing import Any

from app.db.models import JobStatus
from app.db.repo import Claim, JobStore
from app.schemas.errors import public_error
from app.services import downloads
from app.settings import Settings
from worker.backoff import Backoff
from worker.child import is_memory_failure
from worker.final_write import write_final
from worker.spares import Spares, start_child

log = logging.getLogger("dlcc.worker")

RESULT_STATUSES = {s.value for s in JobStatus} - {JobStatus.queued.value, JobStatus.running.value}
STALL_S = 15.0  # s without a message from a child at its memory limit before it is taken as stuck
ALLOC_HEADROOM = 160 * 2**20  # bytes: less address space left than OpenBLAS's 128 MiB buffer + slack
STDERR_LINES = 40  # last lines of a child's stderr kept for the failure reason
EXIT_GRACE_S = 5.0  # s a child may take to exit after its final message before it is killed


class Attempt:
    """Run ``claim`` to completion (or cancellation, time limit, loss, shutdown)."""

    def __init__(
        self, store: JobStore, settings: Settings, claim: Claim, stop_now: threading.Event, spares: Spares | None = None
    ) -> None:
        self.store = store
        self.spares = spares
        self.settings = settings
        self.claim = claim
        self.stop_now = stop_now
        self.messages: queue.Queue[dict[str, Any] | None] = queue.Queue()
        self.proc: subprocess.Popen[bytes] | None = None
        self.stderr_tail: collections.deque[str] = collections.deque(maxlen=STDERR_LINES)
        self.started_solver = False  # the child got through its imports ("ready")
        self.beats = Backoff(f"job {claim.job_id}: heartbeat", log, maximum=settings.heartbeat_backoff_max)
        self._beat_delay = settings.heartbeat_interval  # s until the next try after a failed heartbeat
        self.stored: dict[str, Any] | None = None  # the result this attempt wrote, for its downloads

    # ------------------------------------------------------------------ child process
    def _spawn(self) -> None:
        """The job's child: a spare that is already imported (:mod:`worker.spares`), or a new one."""
        child = self.spares.take() if self.spares is not None else None
        how = "a spare, started ahead"
        if child is None:
            child, how = start_child(self.settings), "started for it"
        self.proc = child.proc
        log.info("job %s: solver child %d (%s)", self.claim.job_id, child.proc.pid, how)
        threading.Thread(target=self._read, args=(child.messages_fd,), daemon=True, name="child-reader").start()
        self._stderr_reader = threading.Thread(target=self._read_stderr, daemon=True, name="child-stderr")
        self._stderr_reader.start()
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

    def _read_stderr(self) -> None:
        """Pass the child's stderr on to ours, keeping its last lines: a native library that
        gives up on an allocation says so there, then exits without a message."""
        assert self.proc is not None and self.proc.stderr is not None
        for raw in self.proc.stderr:
            self.stderr_tail.append(raw.decode("utf-8", "replace"))
            try:
                sys.stderr.write(self.stderr_tail[-1])
            except Exception:  # our own stderr gone: keep reading, or the child would block
                pass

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
        last_word_at: float | None = None  # when the child sent its final message or closed its pipe
        heard_at = started  # when the child last sent anything
        eof = False
        try:
            while True:
                try:
                    msg = self.messages.get(timeout=0.05)
                except queue.Empty:
                    msg = {}
                if msg != {}:
                    heard_at = time.monotonic()
                if msg is None:
                    eof = True
                elif msg.get("type") == "progress":
                    progress = msg
                elif msg.get("type") == "ready":
                    self.started_solver = True
                elif msg.get("type") in ("result", "error"):
                    outcome = msg
                if (msg is None or outcome is msg) and last_word_at is None:
                    last_word_at = time.monotonic()
                if eof and (self.proc.poll() is not None or self._wait_exit(0.2)):
                    break
                now = time.monotonic()
                if last_word_at is not None and now - last_word_at > EXIT_GRACE_S:  # e.g. stuck at exit
                    log.warning("job %s: solver child alive %g s after its last word; killed", job, EXIT_GRACE_S)
                    self._kill()
                    break
                if self.stop_now.is_set():
                    return self._stop()
                if now >= deadline:
                    self._kill()
                    limit = self.settings.job_time_limit
                    self._finish(JobStatus.failed, None, f"time limit exceeded ({limit:g} s); solver stopped")
                    return JobStatus.failed.value
                if now >= next_beat and self._stuck_at_limit(now - heard_at):
                    self._kill()
                    self._finish(JobStatus.failed, None, f"{self._memory_reason()} (stuck allocating at the limit)")
                    return JobStatus.failed.value
                if now >= next_beat:
                    verdict = self._beat(progress)
                    next_beat = now + (self._beat_delay if self.beats.failing else self.settings.heartbeat_interval)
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

    def _stuck_at_limit(self, silent_s: float) -> bool:
        """Whether the child is silent for :data:`STALL_S` s with less than
        :data:`ALLOC_HEADROOM` of address space left under its limit. A numerical library whose
        allocation fails there may retry for ever instead of failing (OpenBLAS's buffer
        allocator, inside MUMPS's factorization, spins on ``mmap``): the child would only end
        at the time limit."""
        limit = self.settings.job_memory_limit
        if not limit or silent_s < STALL_S or self.proc is None:
            return False
        try:
            with open(f"/proc/{self.proc.pid}/status", encoding="ascii") as fh:
                size = next(int(line.split()[1]) * 1024 for line in fh if line.startswith("VmSize:"))
        except (OSError, StopIteration, ValueError, IndexError):  # not Linux, or already gone
            return False
        return limit - size < ALLOC_HEADROOM

    def _wait_exit(self, timeout: float) -> bool:
        assert self.proc is not None
        try:
            self.proc.wait(timeout=timeout)
            return True
        except subprocess.TimeoutExpired:
            return False

    def _stop(self) -> str:
        """Shutdown now: kill the child and hand the job back (or finish its pending cancel)."""
        self._kill()
        for _ in range(3):
            try:
                released = self.store.release(self.claim, "worker stopped; requeued")
            except Exception:  # the sweeper requeues it after the heartbeat timeout
                log.warning("job %s: could not release on shutdown; left to the sweeper", self.claim.job_id)
                time.sleep(0.5)
                continue
            return "released" if released == JobStatus.queued.value else (released or "lost")
        return "lost"

    def _beat(self, progress: dict[str, Any] | None) -> bool | None:
        """Heartbeat (with progress). True: cancel requested; None: no longer ours; False: carry on
        (also when the database is unreachable: the heartbeat timeout is generous)."""
        try:
            if progress is None:
                verdict = self.store.heartbeat(self.claim)
            else:
                verdict = self.store.heartbeat(
                    self.claim,
                    progress=progress.get("fraction"),
                    stage=progress.get("stage"),
                    iteration=progress.get("iteration"),
                    message=progress.get("message"),
                )
        except Exception as exc:
            self._beat_delay = self.beats.failed(exc)
            return False
        self.beats.succeeded()
        return verdict

    def _finish(
        self, status: str, result: dict[str, Any] | None, error: str | None, message: str | None = None
    ) -> bool:
        written = write_final(self.store, self.settings, self.claim, (status, result, error), message, self.stop_now)
        if written:  # only the attempt whose result was stored may write its downloads
            self.stored = result
        return written

    def write_downloads(self) -> None:
        """The downloads of the result this attempt stored (:func:`app.services.downloads.prerender`);
        called once the outcome is logged, so that nothing delays the log line."""
        if self.stored is not None:
            downloads.prerender(self.settings.data_dir, self.claim.job_id, self.stored)
            self.stored = None

    def _memory_reason(self) -> str:
        limit = self.settings.job_memory_limit
        head = f"memory limit exceeded (DLCC_JOB_MEMORY_LIMIT = {limit / 2**30:.3g} GiB)"
        if not self.started_solver:  # not even the numerical libraries could be loaded
            return f"{head}: the solver could not start under it; raise DLCC_JOB_MEMORY_LIMIT"
        return f"{head}: ask for fewer elements, a lower controller.rate_hz or a shorter duration"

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
                said = str(result.get("message") or "solver reported failure")
                error = public_error(said) or said
                if self.settings.job_memory_limit and is_memory_failure(said):
                    error = f"{self._memory_reason()} ({said[:300]})"
                elif error != said:  # the exception the pipeline caught: its words to the log only
                    log.error("job %s: solver failed: %s", self.claim.job_id, said)
                    result = {**result, "message": error}
            if not self._finish(status, result, error or None):
                return "lost"  # someone else owns the job now: its result is theirs to write
            return status
        if outcome is not None and outcome.get("type") == "error":
            if outcome.get("kind") == "memory":
                error = self._memory_reason()
            elif outcome.get("kind") == "spec":
                error = f"{outcome.get('field')}: {outcome.get('message')}"
            else:
                error = str(outcome.get("message"))
                log.error("job %s: solver raised\n%s", self.claim.job_id, outcome.get("traceback", ""))
            self._finish(JobStatus.failed, None, error)
            return JobStatus.failed.value
        error = f"solver process exited with code {returncode} and no result"
        self._stderr_reader.join(timeout=2.0)  # its last lines may still be in the pipe
        if self.settings.job_memory_limit and is_memory_failure("".join(self.stderr_tail)):
            error = f"{self._memory_reason()} (the solver process ended with code {returncode})"
        elif self.settings.job_memory_limit and returncode is not None and returncode < 0:
            error += f"; it may have hit the {self._memory_reason()}"
        self._finish(JobStatus.failed, None, error)
        return JobStatus.failed.value
