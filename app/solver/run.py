"""State of one pipeline run: the job, progress, the stages solved, and where the time went.

:class:`Run` executes the two expensive kinds of step of a run and accounts for them: NLP solves
(:meth:`Run.nlp`, recorded as result-document stages) and independent verifications of an
exported gain table (:meth:`Run.verify`, :meth:`Run.robustness`, timed separately). The
result document's ``solve_seconds`` is the wall time of everything else (:meth:`Run.elapsed`),
``verify_seconds`` the time spent verifying.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np

from app.schemas import JobDocument
from app.schemas.result import Stage
from app.solver.gains.table import GainTable
from app.solver.nlp.stage import NlpResult, StageSettings
from app.solver.nlp.transcription import Transcription
from app.solver.problem.build import Problem
from app.solver.problem.load_limits import load_limits_of
from app.solver.progress import Progress, ProgressCallback
from app.solver.verify.verification import Simulation, robustness, verify_table

# IPOPT iterations after which a stage's progress is 1 - 1/e of its share
IPOPT_PROGRESS_ITERATIONS = 40.0


class SolvedStage(Protocol):
    """What a stage record needs of a solve (an :class:`NlpResult`, or a summary sent back by a
    forked solve)."""

    status: str
    iterations: int
    seconds: float
    payload: float


def _rounded(seconds: float | None) -> float | None:
    return None if seconds is None else round(seconds, 4)


class Reporter:
    """Monotone progress over the pipeline (fraction 0..1); forwards to the user's callback,
    which may raise :class:`~app.solver.errors.Cancelled`."""

    def __init__(self, callback: ProgressCallback | None) -> None:
        self.callback = callback
        self.fraction = 0.0

    def __call__(self, stage: str, fraction: float, iteration: int = 0, message: str = "") -> None:
        self.fraction = max(self.fraction, min(1.0, fraction))
        if self.callback is not None:
            self.callback(Progress(stage, self.fraction, iteration, message))

    def ipopt(self, stage: str, lo: float, hi: float) -> Callable[[int], None]:
        """IPOPT iteration handler mapping the iterations of one stage onto [lo, hi]."""

        def handler(iteration: int) -> None:
            frac = lo + (hi - lo) * (1.0 - math.exp(-iteration / IPOPT_PROGRESS_ITERATIONS))
            self(stage, frac, iteration, f"{stage}: IPOPT iteration {iteration}")

        return handler


class Run:
    """One pipeline run. ``started`` is the ``time.perf_counter()`` reading at its start."""

    def __init__(self, spec: JobDocument, progress: ProgressCallback | None, started: float) -> None:
        self.spec = spec
        self.report = Reporter(progress)
        self.started = started
        self.stages: list[Stage] = []
        self.verify_seconds = 0.0
        self.notes: list[str] = []
        self.last_simulation: Simulation | None = None

    def elapsed(self) -> float:
        """Wall time of the run so far without the verification simulations (s)."""
        return time.perf_counter() - self.started - self.verify_seconds

    def nlp(self, tr: Transcription, settings: StageSettings, stage: str, lo: float, hi: float) -> NlpResult:
        """Solve one NLP stage, its progress mapped onto [lo, hi], and record it."""
        self.report(stage, lo, 0, f"{stage}: solving")
        r = tr.solve(settings, stage, self.report.ipopt(stage, lo, hi))
        self.record(tr.family, stage, r)
        return r

    def record(self, family: str, stage: str, r: SolvedStage) -> None:
        """Add one solved stage to the result's ``stages`` (also for stages solved elsewhere)."""
        self.stages.append(
            Stage(
                stage=stage,
                family=family,
                status=r.status,
                iterations=r.iterations,
                seconds=round(r.seconds, 4),
                payload_kg=r.payload,
                reason=getattr(r, "reason", None),
                function_seconds=_rounded(getattr(r, "function_seconds", None)),
                kkt_seconds=_rounded(getattr(r, "kkt_seconds", None)),
            )
        )

    def verify(self, problem: Problem, table: GainTable, stage: str, fraction: float) -> dict[str, Any]:
        """Simulate the exported gain table on the nominal plant; its verification figures
        (``checks``) with the tolerance (rad), the allowed envelope violation (N m), the
        integrator's rtol and the method. Keeps the simulation for the result's series."""
        v = self.spec.verification
        self.report(stage, fraction - 0.02, 0, "simulating the exported gain table")
        t = time.perf_counter()
        checks, sim = verify_table(
            table.to_document(),
            problem.reference,
            problem.tolerance,
            rtol=v.rtol,
            torque_tolerance=v.torque_tolerance,
            sample_rate=max(1000.0, table.rate_hz),
            load_limits=load_limits_of(problem.spec, problem.dof),
            motion_limits=problem.motion_limits.document(),
        )
        self.verify_seconds += time.perf_counter() - t
        self.last_simulation = sim
        checks["tolerance"] = problem.tolerance
        checks["torque_limit"] = v.torque_tolerance * float(np.max(problem.stall))
        checks["rtol"] = v.rtol
        checks["method"] = "controller from the exported gain table; " + str(checks.get("simulation", ""))
        return checks

    def timed_verification(self, work: Callable[[], Any]) -> Any:
        """Run ``work`` (more verification simulations) and count its time as verification."""
        t = time.perf_counter()
        try:
            return work()
        finally:
            self.verify_seconds += time.perf_counter() - t

    def robustness(self, problem: Problem, gains: dict[str, Any]) -> list[dict[str, Any]]:
        """Figures of the perturbed plants (empty when the job turned robustness off)."""
        v = self.spec.verification
        if not v.robustness:
            return []
        t = time.perf_counter()
        self.report("robustness", 0.92, 0, "perturbed plants")
        cases = robustness(gains, problem.reference, problem.tolerance, v.rtol, v.torque_tolerance)
        self.verify_seconds += time.perf_counter() - t
        return cases
