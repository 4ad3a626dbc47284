"""Early stop of a fixed-payload solve whose NLP cannot carry its payload.

A minimum-effort stage at a fixed payload ``m`` (a design stage) whose NLP admits no motion at
``m`` does not fail fast: IPOPT creeps with a flat primal infeasibility until its restoration
phase gives up (the README's z1, design #1, second refinement round: 788 iterations to
``Infeasible_Problem_Detected``; the refined hold points had lowered the largest payload of the
margined NLP 7e-5 below the design payload). The primal infeasibility alone does not tell such a
solve from a slow feasible one (a feasible z1 re-solve stays as flat for 50 iterations).

So a watched solve (:func:`probed_solve`, on when ``StageSettings.probe_after`` is set) is stopped
after ``probe_after`` iterations if its constraint violation has not fallen to
``stage.PROBE_PROGRESS`` of its start (a cost heuristic: it only decides whether to ask), and the
same NLP (hold points, margins, limits) is asked for its largest payload in ``[0, m]`` from the
same start: a cheap question (z1: 32 iterations), since the payload objective pulls straight at
the missing feasibility. A converged largest payload below ``m (1 - PROBE_RTOL)``, or that NLP
found infeasible, means no motion at ``m`` is within reach: the solve ends unsolved
(:data:`UNREACHABLE_STATUS`) with that as its reason. Otherwise the stopped solve is run again
from its start, unwatched: IPOPT is deterministic, so its iterates and outcome are those of an
unwatched solve (the probe costs its iterations, which the result counts in ``iterations`` and
``probe_iterations``). A solve that made progress is never stopped, so it runs as before.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import Protocol

from app.solver.nlp.stage import PROBED_STATUS, NlpResult, StageSettings

UNREACHABLE_STATUS = "Payload_Out_Of_Reach"  # a probed solve whose NLP cannot carry its payload
# relative shortfall of the test's largest payload that counts as out of reach: the test converges
# to nlp.TOL, its payload within ~1e-9 of its bound when the bound is reachable (z1: 7e-5 short)
PROBE_RTOL = 1e-6
PROBE_TEST_ITERATIONS = 100  # cap of the test solve; a test that reaches it decides nothing
INFEASIBLE_STATUSES = ("Infeasible_Problem_Detected",)


class Solves(Protocol):
    """What a probed solve needs of a transcription: one IPOPT solve of a stage."""

    def solve_once(
        self, settings: StageSettings, stage: str, progress: Callable[[int], None] | None, warm_mode: bool = False
    ) -> NlpResult: ...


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
    watched = tr.solve_once(settings, stage, progress, warm_mode)
    if watched.status != PROBED_STATUS:
        return watched  # it made progress: solved on as an unwatched solve
    test = tr.solve_once(_test_settings(settings), stage, progress)
    spent = watched.iterations + test.iterations
    if _out_of_reach(test, hi):
        watched.status, watched.success = UNREACHABLE_STATUS, False
        watched.reason = (
            f"no motion at {hi:.6g} kg within reach: the same NLP carries at most {test.payload:.6g} kg"
            if test.status not in INFEASIBLE_STATUSES
            else f"no motion at {hi:.6g} kg within reach: the same NLP is infeasible at any payload up to it"
        ) + f" (stopped after {watched.iterations} + {test.iterations} IPOPT iterations)"
        watched.iterations, watched.seconds = spent, watched.seconds + test.seconds
        watched.probe_iterations = spent
        return watched
    again = tr.solve_once(unwatched, stage, progress, warm_mode)  # the unwatched solve, from the same start
    again.iterations += spent
    again.seconds += watched.seconds + test.seconds
    again.probe_iterations = spent
    return again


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


def _out_of_reach(test: NlpResult, m: float) -> bool:
    """Whether the test shows that no motion carries ``m`` (kg): it converged below it, or found
    the NLP infeasible with the payload free in ``[0, m]``."""
    if test.status in INFEASIBLE_STATUSES:
        return True
    return test.status == "Solve_Succeeded" and test.payload < m * (1.0 - PROBE_RTOL)
