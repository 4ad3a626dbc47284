"""Job documents are checked off the event loop: in a small thread pool
(``DLCC_VALIDATION_WORKERS`` threads) with a time cap (``DLCC_VALIDATION_TIMEOUT`` s, queueing
included), so a slow check (numerical IK of a long tool path) never stalls other requests.

- A check that has not started when the cap passes is withdrawn: :class:`CheckBusy` (503,
  ``Retry-After``). So is a new one while more than ``QUEUE_FACTOR`` x workers are waiting.
- A check that started but did not finish in time is answered as a field-named problem
  (``(document)``: "checking this document took longer than ... s"); its thread finishes on its
  own (the checks' own work caps bound it).
- A check that crashed is logged with its traceback; the caller sees a reason, never the
  exception's text.
"""

from __future__ import annotations

import asyncio
import logging
import threading
from concurrent.futures import Future, ThreadPoolExecutor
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


class DocumentChecker:
    """:func:`app.services.validation.check` in a bounded thread pool, with a time cap."""

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self.timeout = settings.validation_timeout
        self.limit = settings.validation_workers * QUEUE_FACTOR
        self.pool = ThreadPoolExecutor(settings.validation_workers, thread_name_prefix="dlcc-check")
        self._pending = 0
        self._lock = threading.Lock()

    def _run(self, document: Any) -> validation.CheckedDocument:
        raw = document.model_dump(mode="python") if isinstance(document, JobDocument) else document
        big = numbers.out_of_range(raw)
        if big:
            return validation.CheckedDocument(None, big)
        try:
            checked = validation.check(document, self.settings)
        except Exception:  # validation promises not to raise; if it does, the caller gets a reason
            log.exception("document check raised")
            return validation.CheckedDocument(None, [("(document)", CRASH_REASON)])
        return validation.CheckedDocument(checked.job, public_problems(checked.problems))

    async def check(self, document: Any) -> validation.CheckedDocument:
        """Check ``document``; raises :class:`CheckBusy` when the pool is saturated."""
        with self._lock:
            if self._pending >= self.limit:
                raise CheckBusy(f"{self._pending} documents are being checked; retry in a few seconds")
            self._pending += 1
        started = threading.Event()

        def run() -> validation.CheckedDocument:
            started.set()
            return self._run(document)

        future: Future[validation.CheckedDocument] = self.pool.submit(run)
        future.add_done_callback(self._done)
        try:
            return await asyncio.wait_for(asyncio.wrap_future(future), self.timeout)
        except TimeoutError:
            if not started.is_set() and future.cancel():
                raise CheckBusy("the service is busy checking other documents; retry in a few seconds") from None
            log.warning("a document check took longer than %g s; answered as refused", self.timeout)
            return validation.CheckedDocument(
                None,
                [("(document)", f"checking this document took longer than {self.timeout:g} s; make it smaller")],
            )

    def _done(self, _future: Future[validation.CheckedDocument]) -> None:
        with self._lock:
            self._pending -= 1

    def close(self) -> None:
        self.pool.shutdown(wait=False, cancel_futures=True)
