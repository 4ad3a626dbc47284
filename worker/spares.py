"""Solver children started ahead of their jobs: one spare per job slot, imported and waiting.

A solver child spends ~1 s on its interpreter, the numerical libraries and the pipeline's modules
before it can read its job (measured: the 40-point seed harmonic duration study took 6.2 s per
point through one worker against 4.75 s per point solved in one process). A spare is started, and
does that work, while the previous job runs; a job that takes one starts solving at once. Every
job still gets a process of its own (its address-space limit, killed on cancel or at the time
limit, nothing carried over from another job): a spare only blocks on its stdin until its job's
document arrives (:mod:`worker.child` imports first, then reads). A spare that died while it
waited is discarded and the job starts a child of its own, as without spares.

Spares are forked by one long-lived thread: Linux's ``PR_SET_PDEATHSIG`` (:mod:`app.procutil`)
fires when the *thread* that forked a child ends, so a spare forked by a job's thread would be
killed when that job's thread finishes. An idle spare holds ~150 MB of resident memory.
"""

from __future__ import annotations

import collections
import logging
import os
import subprocess
import sys
import threading
from dataclasses import dataclass
from functools import partial

from app.procutil import child_preexec
from app.settings import Settings

log = logging.getLogger("dlcc.worker")


@dataclass
class SolverChild:
    """A started ``python -m worker.child``: the process and the read end of its message pipe."""

    proc: subprocess.Popen[bytes]
    messages_fd: int


def start_child(settings: Settings) -> SolverChild:
    """Start a solver child under ``settings.job_memory_limit``; it reads its job from stdin."""
    read_fd, write_fd = os.pipe()
    try:
        proc = subprocess.Popen(
            [sys.executable, "-m", "worker.child", str(write_fd), str(settings.job_memory_limit)],
            stdin=subprocess.PIPE,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            pass_fds=(write_fd,),
            preexec_fn=partial(child_preexec, os.getpid()),  # needed for PDEATHSIG
            close_fds=True,
        )
    except BaseException:
        os.close(read_fd)
        raise
    finally:
        os.close(write_fd)
    return SolverChild(proc, read_fd)


def discard(child: SolverChild) -> None:
    """Kill an unused child and release its pipes."""
    if child.proc.poll() is None:
        child.proc.kill()
    try:
        child.proc.wait(timeout=5)
    except subprocess.TimeoutExpired:
        log.error("spare solver child %s did not die", child.proc.pid)
    for stream in (child.proc.stdin, child.proc.stderr):
        if stream is not None:
            stream.close()
    os.close(child.messages_fd)


class Spares:
    """Up to ``count`` spare solver children, kept ready by one thread (:meth:`start`)."""

    def __init__(self, settings: Settings, count: int) -> None:
        self.settings = settings
        self._ready: collections.deque[SolverChild] = collections.deque()
        self._lock = threading.Lock()
        self._wanted = threading.Semaphore(0)  # spares to start
        self._closed = threading.Event()
        self._count = count
        self._thread = threading.Thread(target=self._run, daemon=True, name="spare-children")

    def start(self) -> None:
        for _ in range(self._count):
            self._wanted.release()
        self._thread.start()

    def take(self) -> SolverChild | None:
        """A live spare (a replacement is started in the background), or None."""
        with self._lock:
            while self._ready:
                child = self._ready.popleft()
                self._wanted.release()
                if child.proc.poll() is None:
                    return child
                log.warning("spare solver child %s had exited (%s); discarded", child.proc.pid, child.proc.returncode)
                discard(child)
        return None

    def close(self) -> None:
        """Stop starting spares and kill the waiting ones."""
        self._closed.set()
        self._wanted.release()  # wake the thread
        if self._thread.is_alive():
            self._thread.join(timeout=10)
        with self._lock:
            while self._ready:
                discard(self._ready.popleft())

    def _run(self) -> None:
        while True:
            self._wanted.acquire()
            if self._closed.is_set():
                return
            try:
                child = start_child(self.settings)
            except Exception:
                log.exception("could not start a spare solver child")
                self._closed.wait(1.0)
                self._wanted.release()
                continue
            with self._lock:
                if self._closed.is_set():
                    discard(child)
                    return
                self._ready.append(child)
