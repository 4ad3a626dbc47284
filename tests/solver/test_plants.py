"""The verification plants (app.solver.verify.plants) against the NLP's model and against physics.

The plants share no code with app.solver.robots.arms / app.solver.robots.urdf (closed form, pinocchio); the
two must describe the same arm, so they agree to rounding on random states. Perturbations are
checked against their definition (masses scaled, friction as -b qdot, payload at the tool).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from app.schemas import JobDocument
from app.solver.problem.build import build_problem
from app.solver.robots.models import arm_from_spec
from app.solver.verify.plants import ClosedForm2R, PinocchioPlant, independent_plant

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
REL = 1e-10

THREE_LINK = {
    "type": "planar",
    "links": [
        {"length": 0.9, "com": 0.35, "mass": 3.2, "inertia": 0.21},
        {"length": 0.7, "com": 0.41, "mass": 1.7, "inertia": 0.083},
        {"length": 0.45, "com": 0.2, "mass": 0.9, "inertia": 0.017},
    ],
    "gravity": 9.81,
}


def robot_doc(example: str) -> dict:
    problem = build_problem(JobDocument.model_validate(json.loads((EXAMPLES / example).read_text())))
    return problem.robot_document()


@pytest.fixture(scope="module", params=["seed-harmonic.json", "three-link", "puma560.json"])
def case(request):
    doc = THREE_LINK if request.param == "three-link" else robot_doc(request.param)
    return request.param, doc, independent_plant(doc), arm_from_spec(doc)


def states(n: int, count: int = 40, seed: int = 3):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        yield rng.uniform(-3, 3, n), rng.uniform(-4, 4, n), rng.uniform(-60, 60, n), rng.uniform(0, 12)


def rel_err(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / max(np.max(np.abs(b)), 1e-300))


def test_plant_kind(case):
    name, _, plant, _ = case
    assert isinstance(plant, ClosedForm2R if name == "seed-harmonic.json" else PinocchioPlant)


def test_plant_agrees_with_nlp_model(case):
    _, _, plant, arm = case
    for q, qd, tau, mp in states(plant.dof):
        ours = np.asarray(arm.forward_dynamics(q, qd, tau, mp), dtype=float).ravel()
        assert rel_err(plant.forward_dynamics(q, qd, tau, mp), ours) < REL
        assert rel_err(plant.mass_matrix(q, mp), np.asarray(arm.mass_matrix(q, mp), dtype=float)) < REL


def test_payload_changes_dynamics(case):
    """Guard against a plant that ignores the payload (or puts it in the wrong place)."""
    _, _, plant, arm = case
    q, qd, tau = np.linspace(0.3, -0.9, plant.dof), np.linspace(-1, 1.5, plant.dof), np.linspace(5, -5, plant.dof)
    a0, a8 = plant.forward_dynamics(q, qd, tau, 0.0), plant.forward_dynamics(q, qd, tau, 8.0)
    assert np.max(np.abs(a8 - a0)) > 0.1
    ours = np.asarray(arm.forward_dynamics(q, qd, tau, 8.0), dtype=float).ravel()
    assert rel_err(a8, ours) < REL


def test_viscous_friction_is_minus_b_qdot(case):
    _, doc, plant, _ = case
    b = 0.3
    rough = independent_plant(doc, viscous_friction=b)
    for q, qd, tau, mp in states(plant.dof, 10, 5):
        assert rel_err(rough.forward_dynamics(q, qd, tau, mp), plant.forward_dynamics(q, qd, tau - b * qd, mp)) < REL


def test_link_mass_factor_scales_links_not_payload_or_armature(case):
    """D(q, m_p; f) = f D_links(q) + D_payload(q, m_p) + armature: check by linearity in f."""
    _, doc, plant, _ = case
    heavy = independent_plant(doc, link_mass_factor=1.05)
    arm = np.diag(doc.get("armature") or [0.0] * plant.dof)
    for q, _, _, mp in states(plant.dof, 10, 9):
        links = plant.mass_matrix(q, 0.0) - arm
        payload = plant.mass_matrix(q, mp) - plant.mass_matrix(q, 0.0)
        np.testing.assert_allclose(heavy.mass_matrix(q, mp), 1.05 * links + payload + arm, rtol=1e-12, atol=1e-12)


def test_2r_com_shift_moves_the_centre_of_mass():
    doc = robot_doc("seed-harmonic.json")
    shifted = independent_plant(doc, com_shift=0.01)
    lk = doc["links"]
    assert shifted.lc1 == pytest.approx(lk[0]["com"] + 0.01) and shifted.lc2 == pytest.approx(lk[1]["com"] + 0.01)
    moved = arm_from_spec({**doc, "links": [{**x, "com": x["com"] + 0.01} for x in lk]})
    for q, qd, tau, mp in states(2, 10, 2):
        ours = np.asarray(moved.forward_dynamics(q, qd, tau, mp), dtype=float).ravel()
        assert rel_err(shifted.forward_dynamics(q, qd, tau, mp), ours) < REL


def test_ur5_urdf_plant_agrees_too():
    doc = robot_doc("ur5.json")
    plant, arm = independent_plant(doc), arm_from_spec(doc)
    for q, qd, tau, mp in states(6, 15, 4):
        ours = np.asarray(arm.forward_dynamics(q, qd, tau, mp), dtype=float).ravel()
        assert rel_err(plant.forward_dynamics(q, qd, tau, mp), ours) < REL


def test_2r_hold_integrator_equals_pinocchio_held_torque_runs():
    """The closed-form arm integrates its own zero-order holds (floats, no numpy per step): the
    same RK4 steps on pinocchio's model of the same arm (built programmatically, integrated by the
    generic ``sampled.rk4_hold``) end in the same states to 1e-10, with friction and a payload."""
    from app.solver.verify.plants import _planar_pinocchio
    from app.solver.verify.sampled import rk4_hold

    doc = robot_doc("seed-harmonic.json")
    b = np.array([0.3, 0.1])
    closed = independent_plant(doc, viscous_friction=b.tolist())
    assert isinstance(closed, ClosedForm2R) and hasattr(closed, "rk4_hold")
    links = [(lk["length"], lk["com"], lk["mass"], lk["inertia"]) for lk in doc["links"]]
    oracle = _planar_pinocchio(links, float(doc.get("gravity", 9.81)), b)
    assert not hasattr(oracle, "rk4_hold")
    rng = np.random.default_rng(5)
    for _ in range(20):
        x = np.concatenate([rng.uniform(-3, 3, 2), rng.uniform(-4, 4, 2)])
        u, m = rng.uniform(-60, 60, 2), rng.uniform(0, 5)
        mine = rk4_hold(closed, m, x, u, 1e-3 / 4, 4)
        theirs = rk4_hold(oracle, m, x, u, 1e-3 / 4, 4)
        assert mine.shape == (4, 4)
        assert rel_err(mine, theirs) < REL
        assert rel_err(mine[-1], x) > 1e-6  # the hold moved the arm


def test_batched_dynamics_equal_row_by_row(case):
    """``mass_matrices`` / ``forward_dynamics_many`` (one vectorised pass on the closed-form arm)
    give each row's ``mass_matrix`` / ``forward_dynamics``, bit for bit on the same formulas."""
    from app.solver.verify.plants import forward_dynamics_many, mass_matrices

    _, _, plant, _ = case
    n = plant.dof
    rows = list(states(n, count=12))
    q, qd, tau = (np.array([r[i] for r in rows]) for i in range(3))
    mp = 1.3
    D = mass_matrices(plant, q, mp)
    acc = forward_dynamics_many(plant, q, qd, tau, mp)
    assert D.shape == (12, n, n) and acc.shape == (12, n)
    for k in range(12):
        np.testing.assert_allclose(D[k], plant.mass_matrix(q[k], mp), rtol=1e-14, atol=1e-14)
        np.testing.assert_allclose(acc[k], plant.forward_dynamics(q[k], qd[k], tau[k], mp), rtol=1e-12, atol=1e-12)


def test_linearised_plant_matches_pinocchio_aba_derivatives():
    """The verification's linearisation (central differences of the closed-form 2R arm, all
    samples in one pass) against pinocchio's analytic ABA derivatives of the same arm built as a
    planar chain (another library, no finite differences)."""
    import pinocchio as pin

    from app.solver.verify.plants import _planar_pinocchio
    from app.solver.verify.sampled import linearised_plant

    doc = robot_doc("seed-harmonic.json")
    closed = independent_plant(doc)
    links = [(float(k["length"]), float(k["com"]), float(k["mass"]), float(k["inertia"])) for k in doc["links"]]
    chain = _planar_pinocchio(links, float(doc.get("gravity", 9.81)), np.zeros(2))
    mp = 0.8
    chain._set_payload(mp)
    rng = np.random.default_rng(11)
    x = np.column_stack([rng.uniform(-3, 3, (30, 2)), rng.uniform(-4, 4, (30, 2))])
    u = rng.uniform(-20, 20, (30, 2))
    A, B = linearised_plant(closed, mp, x, u)
    for k in range(30):
        cfg, vel = chain._config(x[k, :2], x[k, 2:])
        pin.computeABADerivatives(chain.model, chain.data, cfg, vel, u[k])
        np.testing.assert_allclose(A[k, 2:, :2], chain.data.ddq_dq, rtol=1e-6, atol=1e-5)
        np.testing.assert_allclose(A[k, 2:, 2:], chain.data.ddq_dv, rtol=1e-6, atol=1e-5)
        np.testing.assert_allclose(B[k, 2:], np.asarray(chain.data.Minv), rtol=1e-9, atol=1e-12)
        np.testing.assert_array_equal(A[k, :2], np.hstack([np.zeros((2, 2)), np.eye(2)]))


def test_mass_solve_equals_a_linear_solve_of_the_mass_matrix(case):
    """``solve_mass`` (the controller's ``D(q)^-1 v`` at every tick: the 2R arm's closed-form
    2x2 inverse on floats, other plants ``np.linalg.solve``) against ``np.linalg.solve`` on
    pinocchio's / the plant's mass matrix, to rounding."""
    from app.solver.verify.plants import solve_mass

    _, _, plant, _ = case
    n = plant.dof
    for q, _, tau, mp in states(n, count=20, seed=8):
        want = np.linalg.solve(plant.mass_matrix(q, mp), tau)
        got = solve_mass(plant, q, mp, tau)
        assert got.shape == (n,)
        assert rel_err(got, want) < 1e-12


@pytest.mark.parametrize("example", ["three-link", "puma560.json", "ur5-gripper-box.json"])
def test_analytic_linearisation_equals_central_differences_of_the_plant(example):
    """The verification's linearisation of a pinocchio plant (pinocchio's analytic ABA derivatives,
    the friction's slope added through ``D^-1``) against central differences of the same plant's
    ``forward_dynamics`` and the inverse of its ``mass_matrix``, taken here: the UR5 gripper box
    has Coulomb friction and a payload body, and every case gets viscous friction and armature."""
    from app.solver.verify.sampled import linearised_plant

    if example == "three-link":
        plant = independent_plant(THREE_LINK, viscous_friction=[0.4, 0.2, 0.1])
    else:
        problem = build_problem(JobDocument.model_validate(json.loads((EXAMPLES / example).read_text())))
        plant = independent_plant(problem.robot_document(), viscous_friction=0.3,
                                  actuators=problem.actuator_documents())  # fmt: skip
    assert isinstance(plant, PinocchioPlant)
    n = plant.dof
    plant.model.armature[plant._v_index] = np.linspace(0.05, 0.3, n)
    rng = np.random.default_rng(5)
    T, mp = 12, 2.7
    x = np.column_stack([rng.uniform(-2.5, 2.5, (T, n)), rng.uniform(-1.5, 1.5, (T, n))])
    x[0, n:] = 0.01  # inside the Coulomb smoothing width, where its slope is steep
    u = rng.uniform(-30, 30, (T, n))
    A, B = linearised_plant(plant, mp, x, u)
    assert A.shape == (T, 2 * n, 2 * n) and B.shape == (T, 2 * n, n)
    for k in range(T):
        want = np.zeros((n, 2 * n))
        for j in range(2 * n):
            h = 1e-6 * max(1.0, abs(x[k, j]))
            up, dn = x[k].copy(), x[k].copy()
            up[j] += h
            dn[j] -= h
            fu = plant.forward_dynamics(up[:n], up[n:], u[k], mp)
            fd = plant.forward_dynamics(dn[:n], dn[n:], u[k], mp)
            want[:, j] = (fu - fd) / (2 * h)
        assert rel_err(A[k, n:], want) < 1e-6
        assert rel_err(B[k, n:], np.linalg.inv(plant.mass_matrix(x[k, :n], mp))) < 1e-10
        np.testing.assert_array_equal(A[k, :n], np.hstack([np.zeros((n, n)), np.eye(n)]))
        np.testing.assert_array_equal(B[k, :n], 0.0)
