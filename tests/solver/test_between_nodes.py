"""What the NLP promises between collocation nodes, and infeasible margins pulled back."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from app.solver.nlp.transcription import StageSettings, Transcription
from app.solver.problem.build import build_problem, validate_job

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize(("name", "elements"), [("seed-harmonic", 10), ("seed-polynomial", 6), ("seed-waypoints", 6)])
def test_state_polynomial_stays_in_the_tolerance_band_between_nodes(name: str, elements: int) -> None:
    # Coarse meshes: with the band enforced only at the nodes the maximising solution's
    # polynomial bulged 3-6 % of the tolerance outside it; the between-node checks keep it within
    # ~1 % everywhere (sampled densely against the reference itself, not our grid).
    doc = json.loads((ROOT / "examples" / f"{name}.json").read_text())
    doc["discretization"]["elements"] = elements
    p = build_problem(validate_job(doc))
    tr = Transcription(p, "open-loop")
    r = tr.solve(StageSettings((0.0, 1e3), initial={"w": tr.initial_guess(0.0)}))
    assert r.success
    t = np.linspace(0.0, p.reference.duration, 5001)
    q_poly = p.grid.interpolate(r.X, t)[:, : p.dof]
    worst = float(np.max(np.abs(q_poly - p.reference.sample(t)[0])))
    assert worst <= 1.015 * p.tolerance


@pytest.mark.full  # make test-all only: a chain of infeasible solves
def test_infeasible_margins_are_halved_back_towards_the_last_solvable_ones() -> None:
    # The AX-12A datasheet arm barely follows its path unloaded: a 0.8 % torque margin leaves no
    # feasible motion, 0.6 % does. Attempt 2 (of 3) doubles 0.4 % to 0.8 %; the attempt must then
    # halve the growth (0.6 %) rather than give up. Designed for the zero-order hold (the default)
    # the first attempt now verifies, so the halving is exercised with the continuous-time law
    # (the diagnostic), whose first attempt fails; the verified capacity of the same example is
    # checked as deployed.
    from app.solver.pipeline import solve_job

    doc = json.loads((ROOT / "examples" / "seed-experimental-datasheet.json").read_text())
    doc["verification"] = {"robustness": False}
    margins = {"torque_margin": 0.004, "tolerance_margin": 0.01}
    doc["controller"] = {"type": "hjb-tracking", **margins, "max_attempts": 3, "hold": "continuous"}
    r = solve_job(doc)
    stages = [(s["stage"], s["status"]) for s in r["stages"]]
    assert ("margin #2", "Infeasible_Problem_Detected") in stages
    assert ("margin #2 (growth halved)", "Solve_Succeeded") in stages
    second = r["attempts"][1]
    assert second["torque_margins"] == pytest.approx([0.006, 0.006])
    assert second["tolerance_margins"] == pytest.approx([0.015, 0.015])
    doc["controller"] = {"type": "hjb-tracking", **margins, "max_attempts": 3}
    r = solve_job(doc)
    assert r["verification"]["passed"] is True
    assert 0 < r["dlcc_kg"] < r["bounds"]["open_loop_dlcc_kg"]


def test_between_node_points_split_every_gap_evenly() -> None:
    from app.solver.problem.collocation import Collocation

    col = Collocation(3, "radau")
    tau = col.tau
    assert np.allclose(col.between_nodes(1), 0.5 * (tau[:-1] + tau[1:]))
    three = col.between_nodes(3).reshape(3, 3)
    assert np.allclose(three[:, 1], 0.5 * (tau[:-1] + tau[1:]))
    assert np.all((three > tau[:-1, None]) & (three < tau[1:, None]))
