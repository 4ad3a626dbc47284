"""Job documents are checked off the event loop, in other processes: a pool of
``DLCC_VALIDATION_WORKERS`` processes (spawned, so they share nothing with the server's threads).
A check holds no lock the server needs: not the GIL (a CasADi or NumPy call that keeps it for
250 ms would stall every request if the check ran in a thread), not the event loop.

Two caps, so that every refusal says whose fault it is:

- the document's: a check may compute ``DLCC_VALIDATION_TIMEOUT`` s of CPU time (its process's,
  read every :data:`CPU_POLL_S` s). Over it, its process is ended (the pool is replaced; checks
  that shared it are answered :class:`CheckBusy`) and the document is refused, a field-named
  problem (``(document)``: "checking this document takes more than ... s of computing");
- the server's: a check may take ``DLCC_VALIDATION_TIMEOUT`` x ``DLCC_VALIDATION_LOAD_FACTOR`` s
  of wall time, the wait for a free process included. Over it (the machine was too loaded to give
  it its CPU time), :class:`CheckBusy` (503, ``Retry-After``); a check that never began (its
  process still starting, or busy) is withdrawn without ending anything. So is a new one while
  more than ``QUEUE_FACTOR`` x workers are waiting.

A study's points (:meth:`DocumentChecker.check_many`) are checked in the same processes, split
among them, each process's share under the same two caps (a study is one request). A check that
crashed is logged with its traceback; the caller sees a reason, never the exception's text.
"""

from __future__ import annotations

import asyncio
import logging
import multiprocessing
import os
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any

import psutil

from app.services import validation
from app.services.errors import DocumentRejected, ServiceError
from app.settings import Settings

log = logging.getLogger("dlcc.api.checking")

QUEUE_FACTOR = 4
STARTS_KEPT = 256
CPU_POLL_S = 0.2  # how often a running check's CPU time is read


class CheckBusy(ServiceError):
    """Too many documents waiting to be checked: retry later (503, ``Retry-After``)."""

    status = 503


_started: Any = None  # in a pool process: the queue its checks announce themselves on


def _announce(task: int) -> None:
    """Tell the server which process runs check ``task`` and its CPU time (s) at the start."""
    if _started is not None:
        _started.put((task, os.getpid(), time.process_time()))


def _one(document: Any, settings: Settings) -> validation.CheckedDocument:
    try:
        return validation.check(document, settings)
    except Exception:  # validation promises not to raise; if it does, the caller gets a reason
        log.exception("document check raised")
        return validation.CheckedDocument(None, [("(document)", validation.CRASH_REASON)])


def check_in_worker(document: Any, settings: Settings, task: int = 0) -> validation.CheckedDocument:
    """One check, run in a pool process: :func:`app.services.validation.check`."""
    _announce(task)
    return _one(document, settings)


def check_all_in_worker(documents: list[Any], settings: Settings, task: int = 0) -> list[list[tuple[str, str]]]:
    """The problems of each of ``documents`` (a study's points), run in a pool process."""
    _announce(task)
    return [_one(document, settings).problems for document in documents]


CHECK_NICE = 10  # checks yield the CPU to the server's own requests


def _warm(started: Any = None) -> None:
    """Pool initializer: keep the queue checks announce themselves on, lower the process's
    priority, import the checks' modules."""
    global _started
    _started = started
    os.nice(CHECK_NICE)
    import app.solver.problem.build
    import app.solver.robots.urdf  # noqa: F401


class TooHeavy(Exception):
    """A check computed for most of its time cap and did not finish: the document's fault."""


class DocumentChecker:
    """:func:`check_in_worker` in a bounded process pool, with a time cap (see module)."""

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self.timeout = settings.validation_timeout  # CPU s a check may compute
        self.wall = settings.validation_timeout * settings.validation_load_factor  # s it may take, queueing included
        self.limit = settings.validation_workers * QUEUE_FACTOR
        self._pending = 0
        self._lock = threading.Lock()
        self._pool: ProcessPoolExecutor | None = None
        self._free: asyncio.Semaphore | None = None  # processes free for a check (event loop side)
        self._context = multiprocessing.get_context("spawn")
        self._started: Any = None  # (task, pid, CPU s at start) from the pool's processes
        self._starts: dict[int, tuple[int, float]] = {}
        self._tasks = 0

    def _executor(self) -> ProcessPoolExecutor:
        with self._lock:
            if self._pool is None:
                if self._started is None:
                    self._started = self._context.Queue()
                self._pool = ProcessPoolExecutor(
                    self.settings.validation_workers,
                    mp_context=self._context,
                    initializer=_warm,
                    initargs=(self._started,),
                )
            return self._pool

    def warm(self) -> None:
        """Start the pool's processes now (their imports take seconds), without waiting."""
        pool = self._executor()
        for _ in range(self.settings.validation_workers):
            pool.submit(int)

    async def check(self, document: Any) -> validation.CheckedDocument:
        """Check ``document``; raises :class:`CheckBusy` when the pool is saturated or the check
        was starved of CPU."""
        deadline = time.monotonic() + self.wall
        try:
            return await self._slot(deadline, check_in_worker, document)
        except TooHeavy:
            reason = f"checking this document takes more than {self.timeout:g} s of computing; make it smaller"
            return validation.CheckedDocument(None, [("(document)", reason)])

    async def check_many(self, documents: list[Any]) -> list[list[tuple[str, str]]]:
        """The problems of each of ``documents`` (a study's points), split among the pool's
        processes, all within one cap of ``DLCC_VALIDATION_TIMEOUT`` s. Raises :class:`CheckBusy`
        as :meth:`check`; points too heavy to check in the cap are one problem of ``points``."""
        if not documents:
            return []
        deadline = time.monotonic() + self.wall
        parts = min(self.settings.validation_workers, len(documents))
        size = -(-len(documents) // parts)
        chunks = [documents[i : i + size] for i in range(0, len(documents), size)]
        outcomes = await asyncio.gather(
            *(self._slot(deadline, check_all_in_worker, chunk) for chunk in chunks), return_exceptions=True
        )
        if any(isinstance(o, TooHeavy) for o in outcomes):
            reason = (
                f"checking the study's {len(documents)} points takes more than {self.timeout:g} s of computing; "
                "use fewer points or a lighter base document"
            )
            raise DocumentRejected([("axes", reason)])
        for outcome in outcomes:
            if isinstance(outcome, BaseException):
                raise outcome
        return [problems for chunk in outcomes for problems in chunk]  # type: ignore[union-attr]

    async def _slot(self, deadline: float, fn: Callable[..., Any], payload: Any) -> Any:
        """``fn(payload, settings, task)`` in a free pool process, by ``deadline`` (monotonic s)."""
        with self._lock:
            if self._pending >= self.limit:
                raise CheckBusy(f"{self._pending} documents are being checked; retry in a few seconds")
            self._pending += 1
        try:
            if self._free is None:
                self._free = asyncio.Semaphore(self.settings.validation_workers)
            try:
                await asyncio.wait_for(self._free.acquire(), max(deadline - time.monotonic(), 0.0))
            except TimeoutError:
                raise CheckBusy("the service is busy checking other documents; retry in a few seconds") from None
            try:
                return await self._run(fn, payload, deadline)
            finally:
                self._free.release()
        finally:
            with self._lock:
                self._pending -= 1

    async def _run(self, fn: Callable[..., Any], payload: Any, deadline: float) -> Any:
        pool = self._executor()
        with self._lock:
            self._tasks += 1
            task = self._tasks
        started = time.monotonic()
        try:
            future: Future[Any] = pool.submit(fn, payload, self.settings, task)
            done = asyncio.wrap_future(future)
            while (left := deadline - time.monotonic()) > 0:
                try:
                    return await asyncio.wait_for(asyncio.shield(done), min(CPU_POLL_S, left))
                except TimeoutError:
                    if self._computed(task) >= self.timeout:  # the document's own work: over its budget
                        self._replace(pool)
                        log.warning("a document check computed %g s: its process is ended", self.timeout)
                        raise TooHeavy from None
            computed, began = self._computed(task), self._began(task)
            waited = time.monotonic() - started
            if not began:  # still queued behind a starting or busy process: nothing to end
                future.cancel()
                raise CheckBusy("the document checker is starting or busy; retry in a few seconds")
            self._replace(pool)
            log.warning("a document check ran %.1f s (%.1f s of CPU): its process is ended", waited, computed)
            raise CheckBusy(
                f"the server is loaded: a check got {computed:.1f} s of computing in {waited:.0f} s; "
                "retry in a few seconds"
            )
        except BrokenProcessPool:
            self._replace(pool)
            raise CheckBusy("the document checker restarted; retry in a few seconds") from None
        finally:
            self._drain()
            with self._lock:
                self._starts.pop(task, None)

    def _began(self, task: int) -> bool:
        with self._lock:
            return task in self._starts

    def _drain(self) -> None:
        """Read the processes' announcements (every check sends one) into ``_starts``."""
        with self._lock:
            while self._started is not None:
                try:
                    number, pid, cpu = self._started.get_nowait()
                except Exception:  # queue.Empty; the queue is only read here
                    break
                self._starts[number] = (pid, cpu)
            if len(self._starts) > STARTS_KEPT:  # announcements that came after their check's end
                for number in sorted(self._starts)[:-STARTS_KEPT]:
                    del self._starts[number]

    def _computed(self, task: int) -> float:
        """CPU time (s) the process running ``task`` has spent on it so far; 0 if it never started."""
        self._drain()
        with self._lock:
            start = self._starts.get(task)
        if start is None:
            return 0.0
        try:
            times = psutil.Process(start[0]).cpu_times()
        except psutil.Error:
            return 0.0
        return max(times.user + times.system - start[1], 0.0)

    def _replace(self, pool: ProcessPoolExecutor) -> None:
        """End ``pool``'s processes (a check over its time cap) and start afresh on next use."""
        with self._lock:
            if self._pool is pool:
                self._pool = None
        for process in list((pool._processes or {}).values()):  # the executor offers no kill
            process.kill()
        pool.shutdown(wait=False, cancel_futures=True)

    def close(self) -> None:
        with self._lock:
            pool, self._pool = self._pool, None
        if pool is not None:
            for process in list((pool._processes or {}).values()):
                process.kill()
            pool.shutdown(wait=True, cancel_futures=True)
