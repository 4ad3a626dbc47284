"""Pieces of the result document (:mod:`app.solver.report`) on hand-made inputs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from app.solver.nlp.intervals import intervals
from app.solver.nlp.stage import NlpResult
from app.solver.problem.build import build_problem, validate_job
from app.solver.report import binding_intervals, failure_words, infeasibility
from app.solver.robots.actuators import Actuator

ROOT = Path(__file__).resolve().parents[2]


def _problem(name: str = "seed-harmonic.json", elements: int = 4):
    doc = json.loads((ROOT / "examples" / name).read_text())
    doc["discretization"]["elements"] = elements
    return build_problem(validate_job(doc))


def _result(X: np.ndarray, U: np.ndarray, success: bool = True) -> NlpResult:
    empty = np.zeros(0)
    return NlpResult("Solve_Succeeded", success, 1, 0.0, 0.0, empty, empty, empty, X, U, np.zeros_like(U))


def test_intervals_are_the_runs_of_active_points() -> None:
    t = np.array([0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    active = np.array([True, True, False, True, False, True, True])
    rows = intervals(t, active, "torque upper limit", 1)
    assert [(r.constraint, r.joint, r.from_, r.to) for r in rows] == [
        ("torque upper limit", 2, 0.0, 0.1),
        ("torque upper limit", 2, 0.3, 0.3),
        ("torque upper limit", 2, 0.5, 0.6),
    ]
    assert rows[0].model_dump(by_alias=True)["from"] == 0.0  # the wire name is "from"
    assert intervals(t, np.zeros(7, dtype=bool), "x", 0) == []


def test_problem_envelope_is_each_actuators_own() -> None:
    p = _problem()
    qdot = np.array([[0.0, 0.0], [1.5, -2.0]])
    lo, hi = p.envelope(qdot)
    for k, a in enumerate(p.actuators):
        assert isinstance(a, Actuator)
        r, ts, ws = a.gear_ratio, a.stall_torque, a.no_load_speed
        for i in range(2):
            # at the motor: +-tau_s - (tau_s / omega_s) * omega with omega = r * qdot; x r at the joint
            omega = r * qdot[i, k]
            assert lo[i, k] == pytest.approx(r * (-ts - ts / ws * omega))
            assert hi[i, k] == pytest.approx(r * (ts - ts / ws * omega))


def test_binding_marks_the_nodes_on_the_envelope() -> None:
    p = _problem("seed-point-to-point.json")
    n, nodes = p.dof, len(p.grid.node_times)
    X = np.zeros((nodes, 2 * n))
    U = np.zeros((nodes, n))
    U[2:4, 0] = p.stall[0]  # joint 1 on its upper limit at rest, nodes 2 and 3
    U[-1, 1] = -p.stall[1]  # joint 2 on its lower limit at the last node
    rows = binding_intervals(p, _result(X, U))
    t = p.grid.node_times
    assert [(r.constraint, r.joint, r.from_, r.to) for r in rows] == [
        ("torque upper limit", 1, t[2], t[3]),
        ("torque lower limit", 2, t[-1], t[-1]),
    ]


def test_infeasibility_names_the_largest_shortfall() -> None:
    p = _problem()
    n, nodes = p.dof, len(p.grid.node_times)
    X = np.zeros((nodes, 2 * n))
    U = np.zeros((nodes, n))
    U[5, 1] = p.stall[1] + 3.0  # joint 2 needs 3 N m more than it has, at rest
    U[7, 0] = -p.stall[0] - 1.0  # joint 1 1 N m below its lower limit
    diagnosis = infeasibility(p, _result(X, U), 2.5)
    kinds = [(b.joint, b.constraint) for b in diagnosis.binding]
    assert kinds == [(2, "torque upper limit"), (1, "torque lower limit")]
    assert diagnosis.binding[0].excess == pytest.approx(3.0)
    assert diagnosis.binding[0].time == pytest.approx(p.grid.node_times[5])
    assert "joint 2 needs" in diagnosis.reason and "short by 3 N m" in diagnosis.reason and "2.5 kg" in diagnosis.reason
    assert "unlimited torque" in infeasibility(p, _result(X, U, success=False), 2.5).reason


def test_failure_words_name_the_violated_figures() -> None:
    checks = {
        "max_tracking_error": 0.02,
        "max_tracking_error_time": 1.25,
        "max_torque_violation": 0.5,
        "max_torque_violation_joint": 2,
        "max_torque_violation_time": 0.75,
        "torque_limit": 0.01,
    }
    words = failure_words(checks, 0.01)
    assert words == (
        "tracking error reaches 0.02 rad at t = 1.250 s (tolerance 0.01); "
        "joint 2 torque leaves its envelope by 0.5 N m at t = 0.750 s"
    )
    assert failure_words({**checks, "max_tracking_error": 0.001, "max_torque_violation": 0.0}, 0.01) == "see figures"
    assert failure_words({"max_tracking_error": None, "message": "simulation stopped early"}, 0.01) == (
        "simulation stopped early"
    )
