"""``/health`` answered from memory: a small thread of its own checks the database (``SELECT 1``)
and the queue (its depth) every :data:`INTERVAL_S` s, and the route only reads the last answer.

So ``/health`` never waits for the request thread pool, a database connection or a lock, however
busy the service is (the attack benchmark: ``bench/service_attack.py``), and a load balancer's
probe costs one dictionary copy. The answer stays true:

- a request that finds the database unavailable records it at once (:meth:`HealthMonitor.failed`),
  so ``/health`` says so without waiting for the next check;
- an observation replaces the current one only if it started later (a check that began before an
  outage cannot overwrite the outage);
- a dependency whose check has not answered for :data:`STALE_S` s is reported unavailable
  (``"error: no answer for N s"``): a hung check never leaves ``/health`` saying ``ok``.
"""

from __future__ import annotations

import logging
import threading
import time
from typing import Any

from app.db.repo import JobStore
from app.services.queue import JobQueue

log = logging.getLogger("dlcc.api.health")

INTERVAL_S = 0.5
STALE_S = 5.0


class _Observation:
    __slots__ = ("at", "error", "value")

    def __init__(self, at: float, error: str | None, value: Any = None) -> None:
        self.at, self.error, self.value = at, error, value


class HealthMonitor:
    """The dependencies' last known state, refreshed by a daemon thread (see module)."""

    def __init__(
        self, store: JobStore, queue: JobQueue, interval_s: float = INTERVAL_S, stale_s: float = STALE_S
    ) -> None:
        self.store, self.queue, self.interval_s, self.stale_s = store, queue, interval_s, stale_s
        self._lock = threading.Lock()
        now = time.monotonic()
        self._seen = {name: _Observation(now, "error: not checked yet") for name in ("database", "queue")}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="dlcc-health", daemon=True)

    def start(self) -> None:
        self.check()  # the first answer is a real one
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2 * self.interval_s + 1)

    def _loop(self) -> None:
        while not self._stop.wait(self.interval_s):
            self.check()

    def check(self) -> None:
        """Ping the database and read the queue depth now (in the calling thread)."""
        started = time.monotonic()
        try:
            self.store.ping()
            self._record("database", _Observation(started, None))
        except Exception as exc:
            self._record("database", _Observation(started, f"error: {type(exc).__name__}"))
        started = time.monotonic()
        try:
            self._record("queue", _Observation(started, None, self.queue.depth()))
        except Exception as exc:
            self._record("queue", _Observation(started, f"error: {type(exc).__name__}"))

    def failed(self, dependency: str, exc: BaseException) -> None:
        """A request just found ``dependency`` (``database`` or ``queue``) unavailable."""
        self._record(dependency, _Observation(time.monotonic(), f"error: {type(exc).__name__}"))

    def _record(self, dependency: str, seen: _Observation) -> None:
        with self._lock:
            if seen.at >= self._seen[dependency].at:
                self._seen[dependency] = seen

    def answer(self) -> tuple[dict[str, Any], int]:
        """``(body, status)``: 200 ``{"status": "ok", "database": "ok", "queue": "ok",
        "queue_depth": n}``, or 503 with ``status: unavailable`` and the failing part's error."""
        now = time.monotonic()
        with self._lock:
            seen = dict(self._seen)
        body: dict[str, Any] = {"status": "ok"}
        for name, obs in seen.items():
            error = obs.error
            if error is None and now - obs.at > self.stale_s + self.interval_s:
                error = f"error: no answer for {now - obs.at:.0f} s"
            body[name] = error or "ok"
            if error:
                body["status"] = "unavailable"
        if seen["queue"].error is None and seen["queue"].value is not None:
            body["queue_depth"] = int(seen["queue"].value)
        return body, 200 if body["status"] == "ok" else 503
