"""Issue 27, item 3: a margin or design stage has an iteration cap; a stage that reaches it ends
unsolved with the cap as its reason (in the stage record and the attempt) after exactly that
many IPOPT iterations, the refinement re-solves included, and the next design attempt starts."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from app.solver.design import tracking
from app.solver.nlp.stage import CAPPED_STATUS, StageSettings
from app.solver.nlp.transcription import Transcription
from app.solver.pipeline import solve
from app.solver.problem.build import build_problem, validate_job

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def _seed() -> dict:
    return json.loads((EXAMPLES / "seed-harmonic.json").read_text())


def test_a_capped_solve_stops_at_its_cap_and_an_uncapped_one_converges() -> None:
    problem = build_problem(validate_job(_seed()))
    tr = Transcription(problem, "open-loop")
    free = tr.solve(StageSettings.maximize(10.0, initial={"w": tr.initial_guess(0.0)}))
    settings = StageSettings.maximize(10.0, initial={"w": tr.initial_guess(0.0)})
    settings.max_iterations = 7
    capped = tr.solve(settings)
    assert free.success and free.iterations > 7
    assert not capped.success and capped.status == CAPPED_STATUS and capped.iterations == 7
    assert "cap of 7" in capped.reason


def test_a_design_stage_at_its_cap_ends_the_attempt_with_the_reason_and_the_next_starts(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    uncapped = solve(_seed())
    its = {s.stage: s.iterations for s in uncapped.stages}
    cap = (its["margin #1"] + its["design #1"]) // 2  # the margin stage fits, the design does not
    assert its["margin #1"] < cap < its["design #1"]
    monkeypatch.setattr(tracking, "STAGE_MAX_ITERATIONS", cap)
    r = solve(_seed())
    design = next(s for s in r.stages if s.stage == "design #1")
    assert design.status == CAPPED_STATUS and design.iterations == cap
    assert f"cap of {cap}" in design.reason
    first = r.attempts[0]
    assert first.status == CAPPED_STATUS and f"cap of {cap}" in first.model_extra["reason"]
    assert len(r.attempts) >= 2 and any(s.stage.startswith("margin #2") for s in r.stages)  # the next attempt ran
    assert all(s.iterations <= cap for s in r.stages if s.stage.startswith(("margin", "design")))


def test_a_bound_stopped_by_the_time_limit_fails_saying_so() -> None:
    """A bound stage that IPOPT stopped at the job's ``time_limit`` is no answer about the robot:
    the job fails naming the limit (it used to read "infeasible ... even with unlimited torque")."""
    import json

    from app.solver.pipeline import solve_job
    from tests.api.harness import REPO

    doc = json.loads((REPO / "examples" / "seed-harmonic.json").read_text())
    doc["time_limit"] = 0.02
    result = solve_job(doc)
    assert [s["status"] for s in result["stages"]] == ["Maximum_WallTime_Exceeded"]
    assert result["status"] == "failed" and result["dlcc_kg"] is None and result["infeasibility"] is None
    assert result["message"].startswith("the bound stage stopped at the time limit (time_limit = 0.02 s per solve)")
