"""Issue 27, item 3: a design stage that cannot be feasible is detected early. A design solve still
running after ``DESIGN_PROBE_ITERATIONS`` has its NLP asked for its largest payload (in a forked
child, beside it, or waited for with one process per job); when that is below the design payload
the solve is stopped and the stage ends (``UNREACHABLE_STATUS``, with the reason) well before 100
iterations of its own, and the next attempt starts. A feasible design that is tested is solved
exactly as without the test.

The case: the seed arm at a fixed 1.93 kg with a 2 % torque margin. The open-loop bound carries
1.937 kg, so the job passes the bound, but inside the margins (and the held-torque and motion
margins of a design) no motion carries it: unprobed, IPOPT takes over 100 iterations to find
design #1 infeasible. The oracle of the largest payload is the margin stage of the maximise job
with the same margins, a different solve of the same margined NLP."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from app.solver.design import tracking
from app.solver.nlp import feasibility
from app.solver.nlp.feasibility import UNREACHABLE_STATUS
from app.solver.pipeline import solve

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
MASS = 1.93  # kg: under the open-loop bound (1.937 kg), over what a 2 % torque margin leaves


def _seed(payload: dict, attempts: int = 2) -> dict:
    doc = json.loads((EXAMPLES / "seed-harmonic.json").read_text())
    doc["payload"] = payload
    doc["controller"] = {"type": "hjb-tracking", "torque_margin": 0.02, "max_attempts": attempts}
    return doc


def _stage(result, name: str):
    return next(s for s in result.stages if s.stage == name)


@pytest.mark.parametrize("processes", ["1", "2"])
def test_an_out_of_reach_design_stops_early_with_its_reason_and_the_next_attempt_starts(
    monkeypatch: pytest.MonkeyPatch, processes: str
) -> None:
    """With one process the solve waits for the test's answer, with two it runs on beside it."""
    monkeypatch.setenv("DLCC_SOLVER_PROCESSES", processes)
    r = solve(_seed({"mode": "fixed", "mass": MASS}))
    first = _stage(r, "design #1")
    assert first.status == UNREACHABLE_STATUS
    assert first.reason.startswith(f"no motion at {MASS:g} kg within reach")
    own, test = map(int, re.search(r"stopped after (\d+) IPOPT iterations, the test took (\d+)", first.reason).groups())
    assert own < 100 and first.iterations == own + test  # the solve stopped well before IPOPT's own verdict
    assert r.attempts[0].status == UNREACHABLE_STATUS and "within reach" in r.attempts[0].model_extra["reason"]
    second = _stage(r, "design #2")  # the next attempt ran (doubled margins: IPOPT finds it infeasible itself)
    assert not second.status.startswith("Solve") and len(r.attempts) == 2
    assert r.status.value == "infeasible" and r.dlcc_kg is None
    # the largest payload the reason names is the margined NLP's: the maximise job's margin stage
    carried = float(re.search(r"carries at most ([0-9.]+) kg", first.reason).group(1))
    margin = _stage(solve(_seed({"mode": "maximize"}, attempts=1)), "margin #1")
    assert carried == pytest.approx(margin.payload_kg, rel=1e-5) and carried < MASS


def test_the_stopped_design_does_fail_without_the_probe(monkeypatch: pytest.MonkeyPatch) -> None:
    """Soundness on this case: the design the probe stopped is infeasible when left to IPOPT,
    which takes more than 100 iterations to say so."""
    monkeypatch.setattr(tracking, "DESIGN_PROBE_ITERATIONS", None)
    design = _stage(solve(_seed({"mode": "fixed", "mass": MASS}, attempts=1)), "design #1")
    assert design.status == "Infeasible_Problem_Detected" and design.iterations > 100


@pytest.mark.parametrize("processes", ["1", "2"])
def test_a_feasible_design_that_is_probed_is_solved_as_without_the_probe(
    monkeypatch: pytest.MonkeyPatch, processes: str
) -> None:
    """A test that finds the payload within reach lets the solve run on: the same design
    (payload, iterations of its own) and the same verified capacity. With one process per job the
    solve waits for the answer, whose iterations the stage counts; with two the test runs beside
    it and the solve may end first (the test then counts none)."""
    plain = solve(_seed({"mode": "maximize"}, attempts=1))
    monkeypatch.setenv("DLCC_SOLVER_PROCESSES", processes)
    monkeypatch.setattr(tracking, "DESIGN_PROBE_ITERATIONS", 5)  # every watched design solve is tested
    started = []
    start = feasibility.PayloadTest.start
    monkeypatch.setattr(feasibility.PayloadTest, "start", lambda self: (started.append(self), start(self))[1])
    probed = solve(_seed({"mode": "maximize"}, attempts=1))
    a, b = _stage(plain, "design #1"), _stage(probed, "design #1")
    assert started and b.status == a.status == "Solve_Succeeded"
    if processes == "1":
        answered = sum(t.answer.iterations for t in started)
        assert answered > 0 and b.iterations == a.iterations + answered
    else:
        assert b.iterations >= a.iterations
    assert b.payload_kg == a.payload_kg and probed.dlcc_kg == plain.dlcc_kg
    assert probed.verification.max_tracking_error == pytest.approx(plain.verification.max_tracking_error, rel=1e-9)
