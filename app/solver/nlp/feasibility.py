"""Early stop of a fixed-payload solve whose NLP cannot carry its payload.

A minimum-effort stage at a fixed payload ``m`` (a design stage) whose NLP admits no motion at
``m`` does not fail fast: IPOPT creeps with a flat primal infeasibility until its restoration
phase gives up (the README's z1, design #1, second refinement round: 788 iterations to
``Infeasible_Problem_Detected``; the refined hold points had lowered the largest payload of the
margined NLP 7e-5 below the design payload). The primal infeasibility alone does not tell such a
solve from a slow feasible one (a feasible z1 re-solve stays as flat for 50 iterations).

So a watched solve (:func:`probed_solve`, on when ``StageSettings.probe_after`` is set) still
running after ``probe_after`` iterations asks the same NLP (hold points, margins, limits) for its
largest payload in ``[0, m]`` from the same start: a cheap question (z1: 32 iterations), since the
payload objective pulls straight at the missing feasibility. The question is solved in a forked
child process (:class:`PayloadTest`) while the watched solve goes on: a converged largest payload
below ``m (1 - PROBE_RTOL)``, or that NLP found infeasible, means no motion at ``m`` is within
reach, and the solve is stopped at its next iteration and ends unsolved
(:data:`UNREACHABLE_STATUS`) with that as its reason. Any other answer lets it run on: nothing was
changed in it, so its iterates and outcome are those of an unwatched solve. With one process per
job (``DLCC_SOLVER_PROCESSES=1``, a machine shared by several workers) the solve waits for the
answer instead, so it does not share its core: the test then costs its iterations of wall time.

Every watched solve still running after ``probe_after`` iterations asks: its progress does not
tell (the seed at a fixed 1.93 kg inside a 2 % torque margin brings its constraint violation down
to 0.04 of its start by iteration 40 and is still found infeasible by IPOPT after 103; a feasible z1
re-solve stays flat for 50). The test's iterations are counted in the stage's ``iterations`` and
``probe_iterations``; an unanswered test (the solve ended first) counts none.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Protocol

from app.solver.nlp.stage import PROBED_STATUS, NlpResult, ProbeTest, StageSettings
from app.solver.parallel import BackgroundCall, solver_processes

UNREACHABLE_STATUS = "Payload_Out_Of_Reach"  # a probed solve whose NLP cannot carry its payload
# relative shortfall of the test's largest payload that counts as out of reach: the test converges
# to nlp.TOL, its payload within ~1e-9 of its bound when the bound is reachable (z1: 7e-5 short)
PROBE_RTOL = 1e-6
PROBE_TEST_ITERATIONS = 100  # cap of the test solve; a test that reaches it decides nothing
INFEASIBLE_STATUSES = ("Infeasible_Problem_Detected",)


class Solves(Protocol):
    """What a probed solve needs of a transcription: one IPOPT solve of a stage."""

    def solve_once(
        self,
        settings: StageSettings,
        stage: str,
        progress: Callable[[int], None] | None,
        warm_mode: bool = False,
        probe_test: ProbeTest | None = None,
    ) -> NlpResult: ...


@dataclass(frozen=True)
class TestAnswer:
    """What the test solve sends back: IPOPT's status, the payload (kg) it ended at, its iterations."""

    status: str
    payload: float
    iterations: int


class PayloadTest:
    """The probe's test (:func:`_test_settings`) of a watched solve, in a forked child process
    (:class:`~app.solver.parallel.BackgroundCall`); ``wait``: the solve waits for its answer."""

    def __init__(self, tr: Solves, settings: StageSettings, stage: str, wait: bool) -> None:
        self.payload = settings.payload_bounds[1]
        test = _test_settings(settings)

        def ask() -> TestAnswer:
            r = tr.solve_once(test, stage, None)
            return TestAnswer(r.status, r.payload, r.iterations)

        self.call = BackgroundCall(ask)
        self.wait = wait

    def start(self) -> None:
        self.call.start()
        if self.wait:
            self.call.poll(None)

    def verdict(self) -> bool | None:
        """True when the answer shows the payload out of reach; None while there is none."""
        if not self.call.poll():
            return None
        return self.answer is not None and _out_of_reach(self.answer, self.payload)

    @property
    def answer(self) -> TestAnswer | None:
        return self.call.value

    def close(self) -> None:
        """End a test still running: the solve outran it, and it decides nothing."""
        self.call.close()


def probed_solve(
    tr: Solves,
    settings: StageSettings,
    stage: str,
    progress: Callable[[int], None] | None,
    warm_mode: bool,
    first: bool = False,
) -> NlpResult:
    """``tr.solve_once(settings, ...)``, stopped early when its NLP cannot carry its fixed payload
    (see the module docstring). Unwatched when ``settings.probe_after`` is None, the payload is
    not fixed, the solve's own cap is no larger than ``probe_after``, or it is the ``first`` solve
    of a stage whose settings say its first NLP carries the payload (``probe_first`` False)."""
    lo, hi = settings.payload_bounds
    probe, budget = settings.probe_after, settings.max_iterations
    unwatched = replace(settings, probe_after=None)
    if probe is None or lo != hi or (budget is not None and budget <= probe) or (first and not settings.probe_first):
        return tr.solve_once(unwatched, stage, progress, warm_mode)
    test = PayloadTest(tr, settings, stage, wait=solver_processes() <= 1)
    try:
        result = tr.solve_once(settings, stage, progress, warm_mode, probe_test=test)
    finally:
        test.close()
    answer = test.answer
    if answer is None:
        return result
    own = result.iterations
    result.iterations += answer.iterations
    result.probe_iterations = answer.iterations
    if result.status == PROBED_STATUS:  # stopped by the test's answer: out of reach
        result.status, result.success = UNREACHABLE_STATUS, False
        result.reason = (
            f"no motion at {hi:.6g} kg within reach: the same NLP carries at most {answer.payload:.6g} kg"
            if answer.status not in INFEASIBLE_STATUSES
            else f"no motion at {hi:.6g} kg within reach: the same NLP is infeasible at any payload up to it"
        ) + f" (stopped after {own} IPOPT iterations, the test took {answer.iterations})"
    return result


def _test_settings(settings: StageSettings) -> StageSettings:
    """The stage's NLP with its payload maximised over ``[0, m]`` from the stage's start: same
    margins, hold points and limits, IPOPT's ordinary start, capped, not refined nor probed; it
    stops at the first iterate that carries ``m (1 - PROBE_RTOL)`` with every row satisfied to
    ``stage.PROBE_FEASIBLE``, which is all the answer needs (panda: 50 iterations to converge)."""
    m = settings.payload_bounds[1]
    return replace(
        settings,
        payload_bounds=(0.0, m),
        w_payload=1.0,
        w_effort=0.0,
        refine=False,
        ipopt_warm=False,
        tol=None,
        max_iterations=PROBE_TEST_ITERATIONS,
        probe_after=None,
        stop_at_payload=m * (1.0 - PROBE_RTOL),
    )


def _out_of_reach(test: TestAnswer, m: float) -> bool:
    """Whether the test shows that no motion carries ``m`` (kg): it converged below it, or found
    the NLP infeasible with the payload free in ``[0, m]``."""
    if test.status in INFEASIBLE_STATUSES:
        return True
    return test.status == "Solve_Succeeded" and test.payload < m * (1.0 - PROBE_RTOL)
