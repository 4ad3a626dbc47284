"""Model error and the robust capacity (README, "Model error and the robust capacity").

The robust controllers of the seed harmonic and polynomial cases are re-simulated on every corner of the set by
the independent numpy loop of :mod:`tests.solver.test_deployed_oracle` (its own ZOH, RK4 and the
paper's closed-form dynamics, reading only the exported table), and the robust bound is checked
against separate open-loop jobs of the corner arms written as job documents.
"""

from __future__ import annotations

import copy
import itertools
import json
from pathlib import Path

import numpy as np
import pytest

from app.solver.pipeline import solve_job
from app.solver.robots.models import PRESETS
from tests.solver.test_deployed_oracle import Law, paper_2r, run_deployed

pytestmark = pytest.mark.full  # make test-all only: every uncertainty corner re-solved and re-simulated

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
SET = {"payload": 0.05, "link_mass": 0.05, "initial_angle": 0.01}


def seed_harmonic(elements: int = 20, **extra: object) -> dict:
    doc = json.loads((EXAMPLES / "seed-harmonic.json").read_text())
    doc["discretization"]["elements"] = elements
    doc["verification"] = {"robustness": False}
    doc.update(extra)
    return doc


@pytest.fixture(scope="module")
def robust_result() -> dict:
    return solve_job(seed_harmonic(uncertainty=SET))


def scaled_robot(robot: dict, factor: float) -> dict:
    out = copy.deepcopy(robot)
    for lk in out["links"]:
        lk["mass"] *= factor
        lk["inertia"] *= factor
    return out


@pytest.mark.slow
def test_robust_capacity_reaches_0_9_of_the_robust_bound(robust_result: dict) -> None:
    r = robust_result
    assert r["status"] == "succeeded" and r["robust_dlcc_kg"] is not None
    assert r["robust_dlcc_kg"] == r["dlcc_kg"] == r["gains"]["payload_kg"]
    assert r["robust_dlcc_kg"] >= 0.90 * r["robust_bound_kg"]
    assert r["robust_bound_kg"] <= r["bounds"]["open_loop_dlcc_kg"] / 1.05  # no controller beats the nominal bound
    assert r["nominal_dlcc_kg"] > r["robust_dlcc_kg"]  # the price of the set, side by side
    assert len(r["robust"]["scenarios"]) == 8 and all(s["passed"] for s in r["robust"]["scenarios"])


def assert_every_corner_in_band_and_envelope(result: dict, q_ref, x0: np.ndarray, duration: float) -> None:
    """Re-simulate the shipped table on every corner of ``SET`` with the independent numpy loop
    (closed-form plant, its own ZOH and RK4); ``q_ref(t)`` (T, 2) is the job's reference path."""
    g = result["gains"]
    m, tol = g["payload_kg"], result["spec"]["tolerance"]
    D_ctrl, _ = paper_2r(g["robot"], m)  # the controller knows the nominal model
    law = Law(g, D_ctrl)
    by_name = {s["case"]: s for s in result["robust"]["scenarios"]}
    for pf, lf, dq in itertools.product((0.95, 1.05), (0.95, 1.05), (-0.01, 0.01)):
        _, qdd = paper_2r(scaled_robot(g["robot"], lf), m * pf)
        t, x, viol, ts = run_deployed(g, law, qdd, x0 + np.array([dq, dq, 0.0, 0.0]), duration)
        err = float(np.max(np.abs(x[:, :2] - q_ref(t))))
        assert err <= tol and viol <= 1e-6 * ts.max(), (pf, lf, dq, err, viol)
        sign = {True: "-", False: "+"}
        name = f"payload {sign[pf < 1]}0.05, links {sign[lf < 1]}0.05, q0 {sign[dq < 0]}0.01 rad"
        assert err == pytest.approx(by_name[name]["max_tracking_error"], rel=1e-5)


@pytest.mark.slow
def test_every_corner_re_simulated_independently_stays_in_band_and_envelope(robust_result: dict) -> None:
    harmonic = lambda t: np.stack([np.sin(t), np.cos(t)], axis=1)  # noqa: E731
    assert_every_corner_in_band_and_envelope(robust_result, harmonic, np.array([0.0, 1.0, 1.0, 0.0]), 1.0)


@pytest.mark.slow
def test_seed_polynomial_example_robust_capacity_reaches_0_9_and_every_corner_verifies_independently() -> None:
    """The example as shipped (N = 40): the path whose heavy corners ride joint 1's envelope along
    the whole motion (README, "Design for the set")."""
    doc = json.loads((EXAMPLES / "seed-polynomial.json").read_text())
    doc.update(uncertainty=SET, verification={"robustness": False})
    r = solve_job(doc)
    assert r["robust_dlcc_kg"] is not None and r["robust_dlcc_kg"] >= 0.90 * r["robust_bound_kg"]
    assert all(s["passed"] for s in r["robust"]["scenarios"]) and len(r["robust"]["scenarios"]) == 8
    polynomial = lambda t: np.stack([t**2, 1.0 - t**2], axis=1)  # noqa: E731  # the example's coefficients
    assert_every_corner_in_band_and_envelope(r, polynomial, np.array([0.0, 1.0, 0.0, 0.0]), 1.0)


@pytest.mark.slow
def test_seed_point_to_point_example_robust_capacity_reaches_0_9_of_its_robust_bound() -> None:
    doc = json.loads((EXAMPLES / "seed-point-to-point.json").read_text())
    doc.update(uncertainty=SET, verification={"robustness": False})
    r = solve_job(doc)
    assert r["robust_dlcc_kg"] is not None and r["robust_dlcc_kg"] >= 0.90 * r["robust_bound_kg"]
    assert len(r["robust"]["scenarios"]) == 8
    assert all(s["passed"] for s in r["robust"]["scenarios"])  # band and envelope, as deployed


@pytest.mark.slow
def test_robust_bound_is_the_smallest_corner_job_bound_over_one_plus_p() -> None:
    u = {"payload": 0.05, "link_mass": 0.05}
    r = solve_job(seed_harmonic(uncertainty=u, controller={"type": "open-loop"}))
    seed = PRESETS["seed-2r"]
    corner_bounds = []
    for factor in (0.95, 1.05):  # each corner arm as its own job document: an independent NLP
        doc = seed_harmonic(controller={"type": "open-loop"})
        doc["robot"] = scaled_robot(seed["robot"], factor)
        doc["actuators"] = seed["actuators"]
        corner_bounds.append(solve_job(doc)["bounds"]["open_loop_dlcc_kg"])
    assert corner_bounds[1] < r["bounds"]["open_loop_dlcc_kg"] < corner_bounds[0]
    assert r["robust_bound_kg"] == pytest.approx(min(corner_bounds) / 1.05, rel=1e-5)
    assert {c["case"] for c in r["robust"]["corner_bounds"]} == {"links -0.05", "links +0.05"}
    assert "only the hjb-tracking family" in " ".join(r["notes"])
