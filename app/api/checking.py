"""Job documents are checked off the event loop, in other processes: a pool of
``DLCC_VALIDATION_WORKERS`` processes (spawned, so they share nothing with the server's threads)
with a time cap of ``DLCC_VALIDATION_TIMEOUT`` s. A check holds no lock the server needs: not
the GIL (a CasADi or NumPy call that keeps it for 250 ms would stall every request if the check
ran in a thread), not the event loop.

- A check is handed to the pool only when a process is free (so the cap times the check, not
  its wait); one that waited ``DLCC_VALIDATION_TIMEOUT`` s for a free process is withdrawn:
  :class:`CheckBusy` (503, ``Retry-After``). So is a new one while more than ``QUEUE_FACTOR`` x
  workers are waiting.
- A check that started but did not finish in time is answered as a field-named problem
  (``(document)``: "checking this document took longer than ... s"), and its process is ended
  (the pool is replaced; checks that shared it are answered :class:`CheckBusy`).
- A check that crashed is logged with its traceback; the caller sees a reason, never the
  exception's text.
- Numbers of no physical size are refused first, with their field named
  (:func:`app.services.numbers.out_of_range`).
"""

from __future__ import annotations

import asyncio
import logging
import multiprocessing
import os
import threading
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from app.schemas import JobDocument
from app.services import numbers, validation
from app.services.errors import ServiceError
from app.settings import Settings

log = logging.getLogger("dlcc.api.checking")

QUEUE_FACTOR = 4
CRASHED = "could not be checked ("
CRASH_REASON = "the document could not be checked (an internal error, logged on the server)"


class CheckBusy(ServiceError):
    """Too many documents waiting to be checked: retry later (503, ``Retry-After``)."""

    status = 503


def public_problems(problems: list[tuple[str, str]]) -> list[tuple[str, str]]:
    """The problems as a client may see them: a crashed check's exception text is replaced."""
    out = []
    for field, reason in problems:
        if field == "(document)" and CRASHED in reason:
            log.error("document check crashed: %s", reason)
            reason = CRASH_REASON
        out.append((field, reason))
    return out


def check_in_worker(document: Any, settings: Settings) -> validation.CheckedDocument:
    """One check, run in a pool process: numbers first, then :func:`app.services.validation.check`."""
    raw = document.model_dump(mode="python") if isinstance(document, JobDocument) else document
    big = numbers.out_of_range(raw)
    if big:
        return validation.CheckedDocument(None, big)
    try:
        checked = validation.check(document, settings)
    except Exception:  # validation promises not to raise; if it does, the caller gets a reason
        log.exception("document check raised")
        return validation.CheckedDocument(None, [("(document)", CRASH_REASON)])
    return validation.CheckedDocument(checked.job, public_problems(checked.problems))


CHECK_NICE = 10  # checks yield the CPU to the server's own requests


def _warm() -> None:
    """Pool initializer: lower the process's priority, import the checks' modules."""
    os.nice(CHECK_NICE)
    import app.solver.problem  # noqa: F401
    import app.solver.urdf  # noqa: F401


class DocumentChecker:
    """:func:`check_in_worker` in a bounded process pool, with a time cap (see module)."""

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self.timeout = settings.validation_timeout
        self.limit = settings.validation_workers * QUEUE_FACTOR
        self._pending = 0
        self._lock = threading.Lock()
        self._pool: ProcessPoolExecutor | None = None
        self._free: asyncio.Semaphore | None = None  # processes free for a check (event loop side)

    def _executor(self) -> ProcessPoolExecutor:
        with self._lock:
            if self._pool is None:
                self._pool = ProcessPoolExecutor(
                    self.settings.validation_workers,
                    mp_context=multiprocessing.get_context("spawn"),
                    initializer=_warm,
                )
            return self._pool

    def warm(self) -> None:
        """Start the pool's processes now (their imports take seconds), without waiting."""
        pool = self._executor()
        for _ in range(self.settings.validation_workers):
            pool.submit(int)

    async def check(self, document: Any) -> validation.CheckedDocument:
        """Check ``document``; raises :class:`CheckBusy` when the pool is saturated."""
        with self._lock:
            if self._pending >= self.limit:
                raise CheckBusy(f"{self._pending} documents are being checked; retry in a few seconds")
            self._pending += 1
        try:
            if self._free is None:
                self._free = asyncio.Semaphore(self.settings.validation_workers)
            try:
                await asyncio.wait_for(self._free.acquire(), self.timeout)
            except TimeoutError:
                raise CheckBusy("the service is busy checking other documents; retry in a few seconds") from None
            try:
                return await self._run(document)
            finally:
                self._free.release()
        finally:
            with self._lock:
                self._pending -= 1

    async def _run(self, document: Any) -> validation.CheckedDocument:
        pool = self._executor()
        try:
            future: Future[validation.CheckedDocument] = pool.submit(check_in_worker, document, self.settings)
            return await asyncio.wait_for(asyncio.shield(asyncio.wrap_future(future)), self.timeout)
        except TimeoutError:
            log.warning("a document check took longer than %g s: its process is ended", self.timeout)
            self._replace(pool)
            return validation.CheckedDocument(
                None,
                [("(document)", f"checking this document took longer than {self.timeout:g} s; make it smaller")],
            )
        except BrokenProcessPool:
            self._replace(pool)
            raise CheckBusy("the document checker restarted; retry in a few seconds") from None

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
