"""End-to-end properties of the DLCC pipeline, checked against independent oracles.

Meshes are kept small (N = 20) where the property does not depend on resolution, so the suite
stays quick on a 2-core machine; the shipped examples run at their own mesh in the slow tests.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from app.solver.errors import Cancelled
from app.solver.gains.table import GainTable
from app.solver.pipeline import solve_job
from app.solver.progress import Progress

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def load(name: str, elements: int | None = 20, **overrides) -> dict:
    doc = json.loads((EXAMPLES / name).read_text())
    if elements is not None:
        doc["discretization"]["elements"] = elements
    doc.setdefault("verification", {})["robustness"] = False
    for k, v in overrides.items():
        doc[k] = v
    return doc


@pytest.fixture(scope="module")
def harmonic_result() -> dict:
    return solve_job(load("seed-harmonic.json"))


# ---------------------------------------------------------------------------- capacity
def test_default_controller_verifies_and_stays_below_the_open_loop_bound(harmonic_result: dict) -> None:
    r = harmonic_result
    assert r["status"] == "succeeded"
    assert r["controller"] == "hjb-tracking"
    assert r["verification"]["passed"] is True
    bound = r["bounds"]["open_loop_dlcc_kg"]
    assert 0 < r["dlcc_kg"] <= bound
    assert r["dlcc_kg"] / bound > 0.95  # the price of closing the loop is small
    assert r["verification"]["max_tracking_error"] <= r["spec"]["tolerance"]
    assert r["solve_seconds"] > 0 and r["verify_seconds"] > 0


@pytest.mark.full  # make test-all only: a bisection of full solves
def test_maximize_and_bisection_agree() -> None:
    nlp = solve_job(load("seed-harmonic.json", controller={"type": "open-loop"}))
    bis = solve_job(
        load(
            "seed-harmonic.json",
            controller={"type": "open-loop"},
            payload={"mode": "maximize", "method": "bisection"},
        )
    )
    a, b = nlp["bounds"]["open_loop_dlcc_kg"], bis["bounds"]["open_loop_dlcc_kg"]
    assert a > 0 and b > 0
    assert abs(a - b) / a < 0.005
    assert any("bisection" in s["stage"] for s in bis["stages"])


@pytest.mark.slow
@pytest.mark.parametrize("example", ["seed-polynomial.json", "seed-harmonic.json"])
def test_algorithm1_nlp_capacity_equals_open_loop_capacity(example: str) -> None:
    """README, "How the capacity is computed", item 4: with free c(t) in absolute-state
    coordinates the Galerkin NLP can realise any torque history along the path, so its DLCC is
    the open-loop DLCC."""
    r = solve_job(load(example, elements=None, controller={"type": "hjb-galerkin"}))
    assert r["status"] == "succeeded", r["message"]
    gal, ol = r["nlp_dlcc_kg"], r["bounds"]["open_loop_dlcc_kg"]
    assert abs(gal - ol) / ol < 0.005
    gains = r["gains"]
    assert gains["coordinates"] == "state" and gains["sign"] == 1.0
    # pure-position monomials cannot reach the torque: flagged, exported as zeros
    mask = np.array(gains["reaches_torque"])
    assert (~mask).sum() == 3
    assert np.all(np.asarray(gains["coefficients"])[:, ~mask] == 0.0)
    assert any("not identifiable" in n for n in r["notes"])
    # verification is reported with its figures, whatever it says
    assert r["verification"]["max_tracking_error"] is not None
    if not r["verification"]["passed"]:
        assert r["dlcc_kg"] is None


def test_fixed_payload_designs_for_that_mass(harmonic_result: dict) -> None:
    m = 0.5 * harmonic_result["dlcc_kg"]
    r = solve_job(load("seed-harmonic.json", payload={"mode": "fixed", "mass": m}))
    assert r["status"] == "succeeded"
    assert r["verification"]["passed"]
    assert r["gains"]["payload_kg"] == pytest.approx(m)
    assert r["dlcc_kg"] == pytest.approx(m)


def test_infeasible_payload_names_joint_and_time() -> None:
    r = solve_job(load("seed-polynomial.json", payload={"mode": "fixed", "mass": 5.8}))
    assert r["status"] == "infeasible"
    info = r["infeasibility"]
    assert info["binding"], info
    top = info["binding"][0]
    assert top["joint"] in (1, 2) and 0.0 <= top["time"] <= 1.0 and top["excess"] > 0
    assert "joint" in r["message"] and "N m" in r["message"]
    assert r["bounds"]["open_loop_dlcc_kg"] < 5.8


def test_cancel_from_progress_callback() -> None:
    seen = []

    def cb(p: Progress) -> None:
        seen.append(p)
        if p.iteration >= 3:
            raise Cancelled("user asked")

    r = solve_job(load("seed-harmonic.json"), cb)
    assert r["status"] == "cancelled"
    assert seen and all(0.0 <= p.fraction <= 1.0 for p in seen)


def test_progress_is_monotone(harmonic_result: dict) -> None:
    fr = []
    solve_job(load("seed-harmonic.json", elements=10), lambda p: fr.append(p.fraction))
    assert fr == sorted(fr) and fr[-1] == 1.0 and len(fr) > 5


# ---------------------------------------------------------------------------- gain table
def _resimulate(gains: dict, x0: np.ndarray, duration: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """An independent closed-loop simulation as deployed: the numpy law of GainTable evaluated
    once per controller tick and held (zero-order hold), planar dynamics assembled here from
    D, C, G (not the pipeline's plant), DOP853 between ticks, the state sampled 4 times a tick."""
    from app.solver.robots.models import arm_from_spec

    table = GainTable.from_document(json.loads(json.dumps(gains)))
    arm = arm_from_spec(table.robot)
    m = table.payload_kg
    n = table.dof

    def D(q: np.ndarray) -> np.ndarray:
        return np.asarray(arm.mass_matrix(q, m))

    def d_inv(q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return np.linalg.solve(D(q), v)

    def rhs(t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        q, qd = x[:n], x[n:]
        h = np.asarray(arm.coriolis(q, qd, m)).ravel() + np.asarray(arm.gravity_torque(q, m)).ravel()
        return np.concatenate([qd, np.linalg.solve(D(q), u - h)])

    h_tick = 1.0 / table.rate_hz
    ticks = int(round(duration * table.rate_hz))
    ts, xs, us = [0.0], [np.asarray(x0, dtype=float)], []
    for k in range(ticks):
        t_k = k * h_tick
        u_k = table.torque(t_k, xs[-1], d_inv)
        us.append(u_k)
        t_eval = t_k + h_tick * np.arange(1, 5) / 4
        sol = solve_ivp(
            rhs, (t_k, t_eval[-1]), xs[-1], method="DOP853", t_eval=t_eval, rtol=1e-10, atol=1e-12, args=(u_k,)
        )
        ts += list(sol.t)
        xs += list(sol.y.T)
        us += [u_k] * (len(sol.t) - 1)
    us.append(us[-1])
    return np.asarray(ts), np.asarray(xs), np.asarray(us)


def test_resimulating_the_exported_gain_table_reproduces_the_verification(harmonic_result: dict) -> None:
    r = harmonic_result
    spec = r["spec"]
    x0 = np.array([0.0, 1.0, 1.0, 0.0])  # harmonic path at t = 0: (sin 0, cos 0), (w cos 0, -w sin 0)
    t, x, u = _resimulate(r["gains"], x0, spec["trajectory"]["duration"])
    q_d = np.stack([np.sin(t), np.cos(t)], axis=1)
    err = np.max(np.abs(x[:, :2] - q_d))
    assert err == pytest.approx(r["verification"]["max_tracking_error"], rel=1e-4, abs=1e-7)
    ts, w = 50.0, 5.6
    viol = np.maximum(0, np.maximum(u - (ts - ts / w * x[:, 2:]), (-ts - ts / w * x[:, 2:]) - u)).max()
    assert viol == pytest.approx(r["verification"]["max_torque_violation"], abs=2e-3)
    assert viol <= r["verification"]["torque_limit"]


def test_gain_table_is_complete_and_csv_round_trips(harmonic_result: dict) -> None:
    g = harmonic_result["gains"]
    for key in (
        "coordinates",
        "sign",
        "R",
        "basis",
        "time",
        "coefficients",
        "u_ff",
        "x_ref",
        "interpolation",
        "payload_kg",
        "robot",
        "actuators",
    ):
        assert key in g
    T = len(g["time"])
    assert T == 1001 and np.allclose(np.diff(g["time"]), 1e-3)
    assert np.asarray(g["coefficients"]).shape == (T, 10)
    assert g["coordinates"] == "error" and g["sign"] == -1.0
    csv = GainTable.from_document(g).to_csv()
    rows = [ln for ln in csv.splitlines() if not ln.startswith("#")]
    assert len(rows) == T + 1
    first = np.array(rows[1].split(","), dtype=float)
    assert first[0] == 0.0 and np.allclose(first[1:11], np.asarray(g["coefficients"])[0], rtol=1e-9)


def test_riccati_value_function_is_positive_semidefinite(harmonic_result: dict) -> None:
    table = GainTable.from_document(harmonic_result["gains"])
    P = table._P  # the assembled value-function matrices (private: no public accessor)
    eig = np.linalg.eigvalsh(P)
    assert eig.min() > -1e-8 * np.abs(eig).max()


def test_open_loop_table_is_pure_feedforward() -> None:
    r = solve_job(load("seed-harmonic.json", controller={"type": "open-loop"}))
    g = r["gains"]
    assert np.all(np.asarray(g["coefficients"]) == 0)
    assert r["dlcc_kg"] is None or r["verification"]["passed"]


def test_point_to_point_meets_the_goal() -> None:
    r = solve_job(load("seed-point-to-point.json"))
    assert r["status"] == "succeeded"
    q_end = np.asarray(r["series"]["q"][-1])
    # forward kinematics of the final configuration returns the goal
    x = np.cos(q_end[0]) + np.cos(q_end[0] + q_end[1])
    y = np.sin(q_end[0]) + np.sin(q_end[0] + q_end[1])
    assert abs(x - 0.0) < 1e-2 and abs(y - 1.6) < 1e-2
    assert r["verification"]["max_tracking_error"] <= 0.1


def test_static_bound_against_closed_form() -> None:
    """A path that holds one configuration: the static bound is the closed-form gravity limit."""
    q1, q2 = 0.3, 0.4
    doc = load("seed-expression.json")
    doc["trajectory"] = {"type": "expression", "joints": [str(q1), str(q2)], "duration": 1.0}
    from app.schemas import JobDocument
    from app.solver.problem.build import build_problem
    from app.solver.problem.static_bound import static_dlcc

    p = build_problem(JobDocument.model_validate(doc))
    g = 9.81
    # Eq. 24-25 with m1 = m2 = 2, L = 1, Lc = 0.5: a4 = 1 + 2 + m_p, a5 = 1 + m_p
    G1 = lambda m: g * ((3 + m) * np.cos(q1) + (1 + m) * np.cos(q1 + q2))  # noqa: E731
    G2 = lambda m: g * (1 + m) * np.cos(q1 + q2)  # noqa: E731
    m1 = (50 - G1(0)) / (G1(1) - G1(0))
    m2 = (50 - G2(0)) / (G2(1) - G2(0))
    assert static_dlcc(p) == pytest.approx(min(m1, m2), rel=1e-12)


def test_spec_in_result_has_defaults_filled(harmonic_result: dict) -> None:
    spec = harmonic_result["spec"]
    assert spec["controller"]["type"] == "hjb-tracking"
    assert spec["verification"]["rtol"] <= 1e-8
    s = harmonic_result["series"]
    for key in ("time", "q", "qdot", "q_d", "qdot_d", "torque", "torque_min", "torque_max", "tool_xy"):
        assert len(s[key]) == len(s["time"])


def test_inputs_are_not_mutated() -> None:
    doc = load("seed-harmonic.json", elements=10)
    before = copy.deepcopy(doc)
    solve_job(doc)
    assert doc == before


@pytest.mark.slow
@pytest.mark.parametrize("example", sorted(p.name for p in EXAMPLES.glob("seed-*.json")))
def test_every_example_verified_capacity_never_exceeds_the_open_loop_bound(example: str) -> None:
    r = solve_job(load(example, elements=None))
    assert r["status"] == "succeeded", r["message"]
    bound = r["bounds"]["open_loop_dlcc_kg"]
    assert bound is not None and bound >= 0
    if r["dlcc_kg"] is not None:
        assert r["verification"]["passed"]
        assert r["dlcc_kg"] <= bound * (1 + 1e-9)
    else:
        assert not r["verification"]["passed"]


def test_radau_and_legendre_agree_on_the_bound() -> None:
    radau = solve_job(load("seed-harmonic.json", controller={"type": "open-loop"}))
    doc = load("seed-harmonic.json", controller={"type": "open-loop"})
    doc["discretization"]["scheme"] = "legendre"
    legendre = solve_job(doc)
    a, b = radau["bounds"]["open_loop_dlcc_kg"], legendre["bounds"]["open_loop_dlcc_kg"]
    assert abs(a - b) / a < 0.005
