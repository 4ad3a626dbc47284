"""Errors the solver raises on purpose. Anything else escaping the solver is a bug."""

from __future__ import annotations


class SpecError(ValueError):
    """A job document that is well-formed JSON but cannot be solved as written.

    ``field`` is the dotted path of the offending field (``trajectory.joints.1``), ``reason``
    one sentence a user can act on.
    """

    def __init__(self, field: str, reason: str) -> None:
        super().__init__(f"{field}: {reason}")
        self.field = field
        self.reason = reason


class Cancelled(Exception):
    """Raised from a progress callback to stop the pipeline; the job ends as ``cancelled``."""


TIME_LIMIT_STATUSES = ("Maximum_WallTime_Exceeded", "Maximum_CpuTime_Exceeded")


class StageTimeLimit(RuntimeError):
    """An NLP stage stopped at IPOPT's time limit (the job's ``time_limit``, s per solve) before
    it converged: the job failed for want of time, which says nothing about the robot."""
