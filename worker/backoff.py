"""Retry pacing for a failing dependency (database, queue): exponential back-off, and one log
line when the failure starts and one when it ends, instead of a traceback per retry."""

from __future__ import annotations

import logging


class Backoff:
    """Delays of ``first`` s doubling up to ``maximum`` s while ``what`` keeps failing."""

    def __init__(self, what: str, log: logging.Logger, first: float = 0.2, maximum: float = 5.0) -> None:
        self.what = what
        self.log = log
        self.first = first
        self.maximum = maximum
        self.failures = 0

    @property
    def failing(self) -> bool:
        return self.failures > 0

    def failed(self, exc: BaseException) -> float:
        """Record a failure; returns how long to wait (s) before the next try."""
        if self.failures == 0:
            self.log.warning("%s failed (%s: %s); retrying with back-off", self.what, type(exc).__name__, exc)
        self.failures += 1
        return min(self.maximum, self.first * 2 ** (self.failures - 1))

    def succeeded(self) -> None:
        """Record a success (logs the recovery once)."""
        if self.failures:
            self.log.warning("%s works again after %d failed tries", self.what, self.failures)
        self.failures = 0
