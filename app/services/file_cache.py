"""Render-once files under the data directory, and a cap on how many renders run at once.

Results never change once written, so whatever is derived from one (a plot, a gain-table
download) can be rendered once and served from disk ever after: :func:`cached_file` renders on
first request, writes atomically (a reader never sees half a file) and holds an exclusive
``flock`` while rendering, so concurrent first requests, threads and processes alike, render it
once. Files are streamed from disk by the routes, so a large download costs no memory per
request.

:class:`HeavyReads` caps the renders in flight (each one parses a large part of a result):
a request that waits longer than ``wait_s`` for a slot is refused with :class:`Busy` (503,
``Retry-After``) instead of piling up memory and threads.
"""

from __future__ import annotations

import fcntl
import os
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from app.services.errors import ServiceError


class Busy(ServiceError):
    """Too many large renders in flight: retry shortly (503 with ``Retry-After``)."""

    status = 503


class HeavyReads:
    """At most ``limit`` renders at once in this process; others wait up to ``wait_s`` s."""

    def __init__(self, limit: int, wait_s: float = 30.0) -> None:
        self.limit = limit
        self.wait_s = wait_s
        self._slots = threading.BoundedSemaphore(limit)

    @contextmanager
    def slot(self) -> Iterator[None]:
        if not self._slots.acquire(timeout=self.wait_s):
            raise Busy(f"the server is busy rendering {self.limit} large downloads; retry in a few seconds")
        try:
            yield
        finally:
            self._slots.release()


def cached_file(path: Path, render: Callable[[], bytes], heavy: HeavyReads | None = None) -> Path:
    """``path``, rendered by ``render()`` on first use (in a ``heavy`` slot when given)."""
    if path.exists():
        return path
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path.with_name(path.name + ".lock"), os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o600)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        if path.exists():  # rendered while we waited
            return path
        if heavy is None:
            data = render()
        else:
            with heavy.slot():
                data = render()
        tmp = path.with_name(f"{path.name}.{os.getpid()}.{threading.get_ident()}.tmp")
        tmp.write_bytes(data)
        os.replace(tmp, path)
    finally:
        os.close(fd)
    return path
