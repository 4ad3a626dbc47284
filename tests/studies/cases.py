"""The study cases of the end-to-end tests: the seed harmonic example over 40 durations and the
seed point-to-point example over a 10 x 10 goal grid, both at a coarse mesh (10 and 8 elements),
a 200 Hz controller and without the report-only robustness runs, so that 140 real solves fit a
test run; and the comparison of a point with a separate in-process solve of its stored document."""

from __future__ import annotations

import copy
import json
import time
from typing import Any

import httpx

from tests.api.harness import AUTH, REPO

TERMINAL = {"succeeded", "infeasible", "failed", "cancelled"}
RTOL = 0.005  # the 0.5 %


def _coarse(name: str, elements: int) -> dict[str, Any]:
    doc = json.loads((REPO / "examples" / name).read_text())
    doc["discretization"] = {"elements": elements, "degree": 3, "scheme": "radau"}
    doc["controller"] = {"type": "hjb-tracking", "rate_hz": 200.0}
    doc["verification"] = {"robustness": False}
    return doc


def duration_study(num: int = 40, stop: float = 2.0) -> dict[str, Any]:
    """Seed harmonic, ``trajectory.duration`` from 0.4 s to ``stop`` s in ``num`` values."""
    axes = [{"path": "trajectory.duration", "start": 0.4, "stop": stop, "num": num}]
    return {"name": "seed harmonic vs duration", "base": _coarse("seed-harmonic.json", 10), "axes": axes}


def goal_grid_study(num: int = 10) -> dict[str, Any]:
    """Seed point-to-point, goal x from -0.6 to 1.2 m and y from 0.2 to 1.5 m (all within reach)."""
    axes = [
        {"path": "trajectory.goal.0", "start": -0.6, "stop": 1.2, "num": num},
        {"path": "trajectory.goal.1", "start": 0.2, "stop": 1.5, "num": num},
    ]
    return {"name": "seed point-to-point goal grid", "base": _coarse("seed-point-to-point.json", 8), "axes": axes}


def submit(c: httpx.Client, body: dict[str, Any]) -> dict[str, Any]:
    r = c.post("/studies", json=body, headers=AUTH)
    assert r.status_code == 201, r.text
    assert r.headers["location"].endswith(r.json()["id"])
    return r.json()


def wait_finished(c: httpx.Client, study_id: str, timeout: float) -> dict[str, Any]:
    deadline = time.monotonic() + timeout
    seen_done: list[int] = []
    while time.monotonic() < deadline:
        study = c.get(f"/studies/{study_id}").json()
        seen_done.append(study["done"])
        if study["status"] == "finished":
            assert seen_done == sorted(seen_done), "progress never goes back"
            return study
        time.sleep(1.0)
    raise TimeoutError(f"study {study_id}: {study['done']}/{study['total']} after {timeout} s")


def close(a: float | None, b: float | None) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return abs(a - b) <= RTOL * max(abs(b), 1e-6)


def assert_points_match_separate_solves(points: list[dict[str, Any]], documents: dict[str, dict[str, Any]]) -> None:
    """Each point's verified capacity and bound equal those of a separate solve of its stored
    job document (the solver run in this process, from a fresh cache) within 0.5 %."""
    from app.solver.nlp import cache
    from app.solver.pipeline import solve

    for p in points:
        cache.clear()
        fresh = solve(copy.deepcopy(documents[p["job_id"]]))
        bound = fresh.bounds.open_loop_dlcc_kg if fresh.bounds else None
        assert p["status"] == fresh.status.value, (p, fresh.message)
        assert close(p["dlcc_kg"], fresh.dlcc_kg), (p, fresh.dlcc_kg)
        assert close(p["open_loop_dlcc_kg"], bound), (p, bound)
