"""The named stage constructors mean what they say on a solved NLP (maximise, then check the
maximum by feasibility just above and below it, and by a minimum-effort solve at it)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from app.solver.nlp.stage import StageSettings
from app.solver.nlp.transcription import Transcription
from app.solver.problem.build import build_problem, validate_job

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def open_loop() -> Transcription:
    doc = json.loads((ROOT / "examples" / "seed-harmonic.json").read_text())
    doc["discretization"]["elements"] = 8
    return Transcription(build_problem(validate_job(doc)), "open-loop")


def test_constructors_set_bounds_and_weights() -> None:
    m = StageSettings.maximize(3.0, 0.1, 0.2)
    assert (m.payload_bounds, m.w_payload, m.w_effort) == ((0.0, 3.0), 1.0, 0.0)
    assert (m.torque_margin, m.tolerance_margin) == (0.1, 0.2)
    e = StageSettings.min_effort(1.5, initial={"w": None})
    assert (e.payload_bounds, e.w_payload, e.w_effort, e.initial) == ((1.5, 1.5), 0.0, 1.0, {"w": None})
    f = StageSettings.feasibility(2.0)
    assert (f.payload_bounds, f.w_payload, f.w_effort, f.warm, f.initial) == ((2.0, 2.0), 0.0, 1.0, None, {})


def test_the_maximum_is_feasible_and_just_above_it_is_not(open_loop: Transcription) -> None:
    best = open_loop.solve(StageSettings.maximize(1e3, initial={"w": open_loop.initial_guess(0.0)}))
    assert best.success and best.payload > 0
    design = open_loop.solve(StageSettings.min_effort(best.payload, warm=best))
    assert design.success and design.payload == pytest.approx(best.payload, abs=1e-12)
    below = open_loop.solve(StageSettings.feasibility(0.99 * best.payload, warm=best))
    above = open_loop.solve(StageSettings.feasibility(1.01 * best.payload, warm=best))
    assert below.success and not above.success
    # a torque margin takes capacity away
    margined = open_loop.solve(StageSettings.maximize(1e3, torque_margin=0.05, warm=best))
    assert margined.success and margined.payload < best.payload
