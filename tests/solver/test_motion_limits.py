"""Motion limits (acceleration, jerk, torque rate): the NLP's rows, the as-deployed measurement,
the seed case with limits verified as deployed, and bad input."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest

from app.solver.nlp.motion_rows import _values, binding_rows
from app.solver.nlp.stage import StageSettings
from app.solver.nlp.transcription import Transcription
from app.solver.pipeline import solve_job
from app.solver.problem.build import build_problem, job_errors, validate_job
from app.solver.robots.actuators import Actuator
from app.solver.verify.motion_figures import measured, motion_rows
from app.solver.verify.plants import independent_plant
from app.solver.verify.sampled import simulate_zoh
from tests.solver.test_sampled import H, J, one_link, table_1r

REPO = Path(__file__).resolve().parents[2]
SEED = json.loads((REPO / "examples" / "seed-harmonic.json").read_text())


def seed(limits: dict | None = None, elements: int | None = None) -> dict:
    doc = copy.deepcopy(SEED)
    if limits is not None:
        doc["motion_limits"] = limits
    if elements:
        doc["discretization"]["elements"] = elements
    return doc


def transcription(doc: dict) -> Transcription:
    return Transcription(build_problem(validate_job(doc)), "open-loop")


def bound(tr: Transcription):
    return tr.solve(StageSettings.maximize(1e5, initial={"w": tr.initial_guess(0.0)}), "bound")


def test_rows_are_the_derivatives_of_a_known_motion() -> None:
    """qdot(t) = a + b t + c t^2 (exact in the degree-3 collocation): acc = b + 2 c t, jerk = 2 c,
    no jump at the boundaries; the torque rate is d ID/dt along q(t), here by central differences
    of the inverse dynamics along the analytic motion."""
    tr = transcription(seed({"acceleration": 1.0, "jerk": 1.0, "torque_rate": 1.0}, elements=8))
    n = tr.n
    a, b, c, q0 = np.array([0.3, -0.2]), np.array([1.1, 0.4]), np.array([-0.7, 0.9]), np.array([0.2, 0.5])

    def q_of(t):
        t = np.asarray(t)[:, None]
        return q0 + a * t + b * t**2 / 2 + c * t**3 / 3

    def qd_of(t):
        t = np.asarray(t)[:, None]
        return a + b * t + c * t**2

    w = np.zeros(tr.nw)
    w[tr.ix[:, :n]] = q_of(tr.times)
    w[tr.ix[:, n:]] = qd_of(tr.times)
    w[tr.imp] = 0.8
    g = tr.motion_groups
    t = tr.motion_times["acc"]
    np.testing.assert_allclose((g["acc"].G @ w).reshape(-1, n), b + 2 * c * t[:, None], atol=1e-9)
    np.testing.assert_allclose((g["jerk"].G @ w).reshape(-1, n), np.tile(2 * c, (len(t), 1)), atol=1e-7)
    # no acceleration jump: the tick across a boundary sees the jerk of either side
    np.testing.assert_allclose((g["jerk_jump"].G @ w).reshape(-1, n), np.tile(2 * c, (2 * 7, 1)), atol=1e-6)
    rate = _values(g["torque_rate"], w).reshape(-1, n) * tr.stall
    ID = tr.p.arm.inverse_dynamics
    dt = 1e-5

    def id_at(s):
        qq, vv = q_of(s), qd_of(s)
        aa = b + 2 * c * np.asarray(s)[:, None]
        return np.array([np.asarray(ID(x, y, z, 0.8)).ravel() for x, y, z in zip(qq, vv, aa, strict=True)])

    expect = (id_at(t + dt) - id_at(t - dt)) / (2 * dt)
    np.testing.assert_allclose(rate, expect, rtol=1e-6, atol=1e-5)
    t_b = tr.motion_times["torque_rate_jump"]
    expect_b = (id_at(t_b + dt) - id_at(t_b - dt)) / (2 * dt)
    got_b = _values(g["torque_rate_jump"], w).reshape(-1, n) * tr.stall
    np.testing.assert_allclose(got_b, expect_b, rtol=1e-6, atol=1e-5)


def test_boundary_rows_add_the_acceleration_jump_over_one_tick() -> None:
    """qdot with a kink at the boundary t_b = 3 h: qddot jumps by k there. The tick across it sees
    ``k f + jerk`` (f = 1 kHz) and the feedforward step ``ID(qddot+) - ID(qddot-)`` times f."""
    tr = transcription(seed({"jerk": 1.0, "torque_rate": 1.0}, elements=8))
    n, h, f = tr.n, tr.grid.h, 1000.0
    a, c, k, q0, t_b = np.array([0.3, -0.2]), np.array([-0.7, 0.9]), np.array([0.4, -0.25]), np.array([0.2, 0.5]), 3 * h

    def qd_of(t):
        t = np.asarray(t)[:, None]
        return a + c * t**2 + k * np.maximum(0.0, t - t_b)

    def q_of(t):
        t = np.asarray(t)[:, None]
        return q0 + a * t + c * t**3 / 3 + k * np.maximum(0.0, t - t_b) ** 2 / 2

    w = np.zeros(tr.nw)
    w[tr.ix[:, :n]] = q_of(tr.times)
    w[tr.ix[:, n:]] = qd_of(tr.times)
    # the start node of element 3 sits at t_b: it belongs to the right side (already qd_of(t_b))
    w[tr.imp] = 0.5
    jj = (tr.motion_groups["jerk_jump"].G @ w).reshape(-1, n)
    t_j = tr.motion_times["jerk_jump"]
    at = np.isclose(t_j, t_b)
    np.testing.assert_allclose(jj[at], np.tile(k * f + 2 * c, (2, 1)), rtol=1e-9)
    np.testing.assert_allclose(jj[~at], np.tile(2 * c, (int(np.sum(~at)), 1)), atol=1e-6)
    ID = tr.p.arm.inverse_dynamics
    qb, vb = q_of([t_b])[0], qd_of([t_b])[0]
    acc_l, acc_r = 2 * c * t_b, 2 * c * t_b + k
    step = np.asarray(ID(qb, vb, acc_r, 0.5)).ravel() - np.asarray(ID(qb, vb, acc_l, 0.5)).ravel()
    rows = _values(tr.motion_groups["torque_rate_jump"], w).reshape(-1, n) * tr.stall
    at_r = np.isclose(tr.motion_times["torque_rate_jump"], t_b)
    dt = 1e-6

    def id_rate(acc, jerk):  # d ID/dt of the left or right polynomial at t_b, by central differences
        qq = [qb - vb * dt + acc * dt**2 / 2, qb + vb * dt + acc * dt**2 / 2]
        vv = [vb - acc * dt, vb + acc * dt]
        aa = [acc - jerk * dt, acc + jerk * dt]
        lo, hi = (np.asarray(ID(x, y, z, 0.5)).ravel() for x, y, z in zip(qq, vv, aa, strict=True))
        return (hi - lo) / (2 * dt)

    expect = np.stack([f * step + id_rate(acc_l, 2 * c), f * step + id_rate(acc_r, 2 * c)])
    np.testing.assert_allclose(rows[at_r], expect, rtol=1e-6)


def test_measured_figures_match_the_closed_form_of_a_held_torque_run() -> None:
    """One link, no gravity: qddot = u / J exactly while u is held, so the run's acceleration is
    checked against the slope of the simulated speed over the first step after each tick."""
    time = np.linspace(0.0, 0.2, 201)
    u = 0.3 * np.sin(17.0 * time) + 0.1
    table = table_1r(time, u, kp=20.0, kv=3.0)
    plant = independent_plant(one_link())
    sim = simulate_zoh(table, plant, 0.0, [Actuator(1e4, 1e4)], np.array([0.01, 0.0]), 0.2)
    s = measured(sim, plant, 0.0, 4)
    ticks = np.arange(0, len(sim.t) - 1, 4)
    slope = (sim.x[ticks + 1, 1] - sim.x[ticks, 1]) / (sim.t[ticks + 1] - sim.t[ticks])
    np.testing.assert_allclose(s["acceleration"][:, 0], slope, rtol=1e-9, atol=1e-9)
    held = sim.u[ticks + 1, 0]  # the torque over the first step after each tick
    np.testing.assert_allclose(s["acceleration"][:, 0], held / J, rtol=1e-12)
    np.testing.assert_allclose(s["torque_rate"][:, 0], np.diff(held) / H, rtol=1e-9)
    np.testing.assert_allclose(s["jerk"][:, 0], np.diff(slope) / H, rtol=1e-6, atol=1e-6)
    rows = motion_rows(sim, plant, 0.0, {"acceleration": [1.0], "jerk": None, "torque_rate": None}, 4)
    acc = next(r for r in rows if r["quantity"] == "acceleration")
    assert acc["worst"] == pytest.approx(np.max(np.abs(held)) / J, rel=1e-12)
    assert acc["ratio"] == pytest.approx(acc["worst"] / 1.0)
    assert next(r for r in rows if r["quantity"] == "jerk")["limit"] is None


def test_no_limits_build_the_same_nlp_and_solution() -> None:
    """Defaults add nothing: an empty block and no block give the same rows and the same bound."""
    plain, empty = transcription(seed()), transcription(seed({"acceleration": None}))
    assert plain.ng == empty.ng and plain.slices == empty.slices and not empty.motion_times
    a, b = bound(plain), bound(empty)
    assert a.success and b.success
    np.testing.assert_array_equal(a.w, b.w)


def test_acceleration_limit_bounds_the_nlp_and_binds() -> None:
    limited = transcription(seed({"acceleration": 10.0}))
    r = bound(limited)
    free = bound(transcription(seed()))
    qdd = np.abs(limited.motion_groups["acc"].G @ r.w)
    assert r.success and qdd.max() <= 10.0 * (1 + 1e-6)
    assert np.abs(limited.motion_groups["acc"].G @ free.w).max() > 20.0  # the free bound accelerates harder
    assert r.payload < free.payload * (1 - 1e-3)
    assert any(b.constraint == "acceleration limit" for b in binding_rows(limited.layout, limited.rows, limited.p, r))


def _rows(result: dict, quantity: str) -> list[dict]:
    return [r for r in result["verification"]["utilisation"] if r["quantity"] == quantity]


@pytest.fixture(scope="module")
def free_seed() -> dict:
    return solve_job(seed())


@pytest.mark.parametrize(
    ("key", "quantity", "limit"),
    [("acceleration", "acceleration", 10.0), ("torque_rate", "torque rate", 300.0), ("jerk", "jerk", 500.0)],
)
def test_seed_with_a_limit_verifies_as_deployed_and_names_it(
    free_seed: dict, key: str, quantity: str, limit: float
) -> None:
    """The seed harmonic case as deployed (1 kHz ZOH, independent plant): the run's worst value
    is inside the limit, the free design's is not, the capacity drops and ``binding`` says why."""
    limited = solve_job(seed({key: limit}))
    free = free_seed
    assert free["verification"]["passed"] and limited["verification"]["passed"]
    assert limited["verification"]["hold"] == "zoh" and limited["verification"]["rate_hz"] == 1000.0
    rows = _rows(limited, quantity)
    assert len(rows) == 2 and all(r["limit"] == limit and r["worst"] <= limit for r in rows)
    assert max(r["worst"] for r in _rows(free, quantity)) > limit  # the limit changed the motion
    motion = ("acceleration", "jerk", "torque rate")
    assert all(r["limit"] is None for r in free["verification"]["utilisation"] if r["quantity"] in motion)
    assert limited["dlcc_kg"] < free["dlcc_kg"] * (1 - 1e-3)
    name = f"{quantity} limit"
    assert any(b["constraint"] == name for b in limited["binding"])
    assert not any(b["constraint"] == name for b in free["binding"])


@pytest.mark.parametrize(
    ("limits", "field", "reason"),
    [
        ({"acceleration": 0.0}, "motion_limits.acceleration", "must be > 0"),
        ({"jerk": [10.0, -1.0]}, "motion_limits.jerk", "must be > 0"),
        ({"jerk": "fast"}, "motion_limits.jerk", "not a finite number"),
        ({"torque_rate": [10.0, 20.0, 30.0]}, "motion_limits.torque_rate", "3 entries given; the robot has 2"),
        ({"acceleration": 0.05}, "motion_limits.acceleration", "cannot stay inside the band"),
    ],
)
def test_bad_limits_name_the_field(limits: dict, field: str, reason: str) -> None:
    errors = job_errors(seed(limits))
    assert errors and all(f == field for f, _ in errors) and reason in errors[0][1], errors


def test_point_to_point_needs_the_rest_to_rest_acceleration() -> None:
    doc = json.loads((REPO / "examples" / "seed-point-to-point.json").read_text())
    problem = build_problem(validate_job(doc))
    ref = problem.reference
    need = 4 * np.abs(ref.x_goal[:2] - ref.x0[:2]) / ref.duration**2  # bang-bang, rest to rest
    assert job_errors({**doc, "motion_limits": {"acceleration": float(need.max()) * 1.01}}) == []
    errors = job_errors({**doc, "motion_limits": {"acceleration": float(need.max()) * 0.99}})
    assert errors and errors[0][0] == "motion_limits.acceleration" and "rest to rest" in errors[0][1]


def test_cli_refuses_a_non_positive_limit_with_exit_2(tmp_path: Path) -> None:
    from tests.test_cli import _dlcc

    path = tmp_path / "job.json"
    path.write_text(json.dumps(seed({"acceleration": -1.0})))
    r = _dlcc("solve", str(path))
    assert r.returncode == 2
    reason = "every limit must be > 0 (got -1); omit the field for no limit"
    assert r.stderr.strip() == f"error: motion_limits.acceleration: {reason}"


def test_galerkin_torque_rate_is_the_time_derivative_of_its_law() -> None:
    """Algorithm 1 ships its law tau(q, qdot, c): the row is d tau/dt along the state and
    coefficient polynomials, here against central differences of the law in time."""
    tr = Transcription(build_problem(validate_job(seed({"torque_rate": 1.0}, elements=6))), "hjb-galerkin")
    n = tr.n
    rng = np.random.default_rng(3)
    w = tr.initial_guess(0.7)
    w[tr.iv] += 0.1 * rng.standard_normal(tr.iv.shape)
    t_n = tr.times[:, None]  # q' = qdot exactly (the rows use qdot as dq/dt, as at a solution)
    w[tr.ix[:, :n]] = 0.2 + 0.3 * t_n + 0.55 * t_n**2 - 0.2 * t_n**3
    w[tr.ix[:, n:]] = 0.3 + 1.1 * t_n - 0.6 * t_n**2
    rows = _values(tr.motion_groups["torque_rate"], w).reshape(-1, n) * tr.stall
    t = tr.motion_times["torque_rate"]
    inside = (t / tr.grid.h) % 1.0
    pick = (inside > 0.05) & (inside < 0.95)
    dt = 1e-6

    F_tau = tr._point_functions().F_tau  # (q, qdot, v, m_p) -> the law's torque (N m)

    def tau_at(s: np.ndarray) -> np.ndarray:
        X, V = tr.grid.interpolate(w[tr.ix], s), tr.grid.interpolate(w[tr.iv], s)
        return np.stack([np.asarray(F_tau(x[:n], x[n:], v, 0.7)).ravel() for x, v in zip(X, V, strict=True)])

    expect = (tau_at(t[pick] + dt) - tau_at(t[pick] - dt)) / (2 * dt)
    np.testing.assert_allclose(rows[pick], expect, rtol=1e-5, atol=1e-4)
