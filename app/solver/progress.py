"""Progress reporting from the pipeline (CLI progress bar, job progress in the service).

A callback receives :class:`Progress` snapshots. It may raise :class:`~app.solver.errors.Cancelled`
to stop the pipeline: the exception is raised from inside the IPOPT iteration callback and
propagates out of :func:`app.solver.pipeline.solve` (and :func:`~app.solver.pipeline.solve_job`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass


@dataclass(frozen=True)
class Progress:
    stage: str  # e.g. "bound", "design", "riccati", "verify"
    fraction: float  # 0..1 over the whole pipeline (monotone non-decreasing)
    iteration: int = 0  # IPOPT iteration within the current NLP stage
    message: str = ""


ProgressCallback = Callable[[Progress], None]


def no_progress(_: Progress) -> None:
    return None
