"""Joint friction in the nominal model (issue 26, item 3): the actuators' ``viscous`` b (N m s/rad)
and ``coulomb`` fc (N m, smoothed as ``fc tanh(qdot / coulomb_width)``) in the NLP's model, the
independent verification plant and the exported feedforward.

Oracles: the hand-written torque balance of a pendulum, pinocchio's RNEA plus the friction terms
for 2-link arms, and the physics of the capacity (the motor spends torque on friction)."""

from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError

from app.schemas import JobDocument, format_validation_errors
from app.schemas.robot import DEFAULT_COULOMB_WIDTH
from app.solver.pipeline import solve_job
from app.solver.problem.build import build_problem
from app.solver.robots.models import arm_from_spec
from app.solver.verify.plants import ClosedForm2R, PinocchioPlant, independent_plant
from tests.api.harness import small_job
from tests.solver.pin_oracle import flat, pin_q

pin = pytest.importorskip("pinocchio")

URDF = Path(__file__).resolve().parents[2] / "examples" / "urdf"

# one link: length 0.5 m, centre of mass 0.3 m from the joint, 1.5 kg, 0.02 kg m^2 about it
PENDULUM = {"type": "planar", "links": [{"length": 0.5, "com": 0.3, "mass": 1.5, "inertia": 0.02}], "gravity": 9.81}
B, FC, W = 0.7, 0.4, 0.05  # N m s/rad, N m, rad/s
PENDULUM_ACTUATORS = [
    {"stall_torque": 20.0, "no_load_speed": 5.0, "viscous": B, "coulomb": FC, "coulomb_width": W}
]

# states (rad, rad/s, rad/s^2): both directions of motion, inside and far outside the smoothing width
STATES = [(0.3, 0.02, 1.7), (-1.1, -0.004, -0.5), (2.0, 3.0, 0.0), (0.7, -2.5, 4.0), (0.0, 0.0, 1.0)]


def pendulum_torque(q: float, qd: float, qdd: float) -> float:
    """tau = (I + m c^2) qdd + m g c cos(q) + b qd + fc tanh(qd / w) (N m), written out by hand."""
    m, c, inertia, g = 1.5, 0.3, 0.02, 9.81
    return (inertia + m * c**2) * qdd + m * g * c * math.cos(q) + B * qd + FC * math.tanh(qd / W)


def test_pendulum_torque_balance_closed_form() -> None:
    """The NLP's symbolic model (inverse and forward dynamics) and the verification plant's
    forward dynamics agree with the hand-written balance to 1e-10."""
    arm = arm_from_spec(PENDULUM, PENDULUM_ACTUATORS)
    plant = independent_plant(PENDULUM, actuators=PENDULUM_ACTUATORS)
    for q, qd, qdd in STATES:
        tau = pendulum_torque(q, qd, qdd)
        assert abs(float(arm.inverse_dynamics([q], [qd], [qdd], 0.0)) - tau) < 1e-10
        assert abs(float(arm.forward_dynamics([q], [qd], [tau], 0.0)) - qdd) < 1e-10
        assert abs(float(plant.forward_dynamics(np.array([q]), np.array([qd]), np.array([tau]), 0.0)[0]) - qdd) < 1e-10
        f = B * qd + FC * math.tanh(qd / W)
        assert abs(float(arm.friction_torque([qd])) - f) < 1e-12
        assert f * qd >= 0  # friction opposes the motion: the motor pays for it in both directions


def test_friction_defaults_leave_the_model_unchanged() -> None:
    """Absent or zero friction fields: the same model expressions, bit for bit."""
    base = arm_from_spec(PENDULUM, [{"stall_torque": 20.0, "no_load_speed": 5.0}])
    zero = arm_from_spec(PENDULUM, [{"stall_torque": 20.0, "no_load_speed": 5.0, "viscous": 0.0, "coulomb": 0.0}])
    none = arm_from_spec(PENDULUM)
    for q, qd, qdd in STATES:
        ref = float(none.inverse_dynamics([q], [qd], [qdd], 0.3))
        assert float(base.inverse_dynamics([q], [qd], [qdd], 0.3)) == ref
        assert float(zero.inverse_dynamics([q], [qd], [qdd], 0.3)) == ref
        fd = float(none.forward_dynamics([q], [qd], [1.0], 0.3))
        assert float(zero.forward_dynamics([q], [qd], [1.0], 0.3)) == fd
    assert str(zero.inverse_dynamics) == str(none.inverse_dynamics)


def _pin_planar(links: list[dict], gravity: float, payload: float) -> pin.Model:
    """A planar arm built in pinocchio here (RZ joints along x, gravity along -y, the payload a
    point at the far end of the last link), independent of :mod:`app.solver.verify.plants`."""
    model = pin.Model()
    parent, offset = 0, 0.0
    for k, lk in enumerate(links):
        jid = model.addJoint(parent, pin.JointModelRZ(), pin.SE3(np.eye(3), np.array([offset, 0.0, 0.0])), f"j{k}")
        body = pin.Inertia(lk["mass"], np.array([lk["com"], 0.0, 0.0]), np.diag([1e-6, 1e-6, lk["inertia"]]))
        model.appendBodyToJoint(jid, body, pin.SE3.Identity())
        parent, offset = jid, lk["length"]
    point = pin.Inertia(payload, np.array([links[-1]["length"], 0.0, 0.0]), np.zeros((3, 3)))
    model.appendBodyToJoint(parent, point, pin.SE3.Identity())
    model.gravity.linear = np.array([0.0, -gravity, 0.0])
    return model


TWO_ACTUATORS = [
    {"stall_torque": 50.0, "no_load_speed": 5.6, "viscous": 0.9, "coulomb": 1.3, "coulomb_width": 0.02},
    {"stall_torque": 30.0, "no_load_speed": 4.0, "viscous": 0.25, "coulomb": 0.6},  # default width
]
B2 = np.array([0.9, 0.25])
FC2 = np.array([1.3, 0.6])
W2 = np.array([0.02, DEFAULT_COULOMB_WIDTH])


def _friction(qd: np.ndarray) -> np.ndarray:
    return B2 * qd + FC2 * np.tanh(qd / W2)


def test_two_link_planar_against_pinocchio_plus_friction() -> None:
    robot = small_job()["robot"]
    mp = 0.8
    arm = arm_from_spec(robot, TWO_ACTUATORS)
    plant = independent_plant(robot, actuators=TWO_ACTUATORS)
    assert isinstance(plant, ClosedForm2R)
    model = _pin_planar(robot["links"], robot["gravity"], mp)
    data = model.createData()
    rng = np.random.default_rng(3)
    for k in range(20):
        q, qdd = rng.uniform(-3, 3, 2), rng.uniform(-3, 3, 2)
        qd = rng.uniform(-3, 3, 2) if k % 2 else rng.uniform(-0.03, 0.03, 2)  # inside the smoothing width too
        tau = pin.rnea(model, data, q, qd, qdd) + _friction(qd)
        assert np.max(np.abs(flat(arm.inverse_dynamics(q, qd, qdd, mp)) - tau)) < 1e-10
        assert np.max(np.abs(flat(arm.forward_dynamics(q, qd, tau, mp)) - qdd)) < 1e-10
        assert np.max(np.abs(plant.forward_dynamics(q, qd, tau, mp) - qdd)) < 1e-10
        many = plant.forward_dynamics_many(q[None], qd[None], tau[None], mp)[0]
        assert np.max(np.abs(many - qdd)) < 1e-10


@pytest.mark.parametrize("backend", ["rnea", "adam"])
def test_two_link_urdf_against_pinocchio_plus_friction(backend: str) -> None:
    text = (URDF / "seed2r.urdf").read_text()
    robot = {"type": "urdf", "urdf": text, "joints": ["shoulder", "elbow"], "tool": "tool",
             "gravity": [0.0, -9.81, 0.0], "dynamics": backend}  # fmt: skip
    mp = 1.1
    arm = arm_from_spec(robot, TWO_ACTUATORS)
    plant = independent_plant(robot, actuators=TWO_ACTUATORS)
    assert isinstance(plant, PinocchioPlant)
    model = pin.buildModelFromXML(text)
    model.gravity.linear[:] = (0.0, -9.81, 0.0)
    frame = model.frames[model.getFrameId("tool")]
    model.appendBodyToJoint(frame.parentJoint, pin.Inertia(mp, np.zeros(3), np.zeros((3, 3))), frame.placement)
    data = model.createData()
    rng = np.random.default_rng(5)
    for k in range(20):
        q, qdd = rng.uniform(-3, 3, 2), rng.uniform(-3, 3, 2)
        qd = rng.uniform(-3, 3, 2) if k % 2 else rng.uniform(-0.03, 0.03, 2)
        tau = pin.rnea(model, data, pin_q(model, q), qd, qdd) + _friction(qd)
        assert np.max(np.abs(flat(arm.inverse_dynamics(q, qd, qdd, mp)) - tau)) < 1e-10
        assert np.max(np.abs(flat(arm.forward_dynamics(q, qd, tau, mp)) - qdd)) < 1e-10
        assert np.max(np.abs(plant.forward_dynamics(q, qd, tau, mp) - qdd)) < 1e-10


def test_closed_form_rk4_hold_matches_the_generic_step_with_coulomb() -> None:
    """The closed-form plant's float RK4 (the per-tick path) carries the same friction as its
    numpy forward dynamics: the generic RK4 on ``forward_dynamics`` ends in the same states."""
    from app.solver.verify.sampled import rk4_hold

    plant = independent_plant(small_job()["robot"], actuators=TWO_ACTUATORS)
    x = np.array([0.2, -0.4, 0.01, -0.02])
    u = np.array([25.0, -4.0])
    own = plant.rk4_hold(0.5, x, u, 2.5e-4, 40)
    generic = rk4_hold(type("P", (), {"dof": 2, "forward_dynamics": plant.forward_dynamics})(), 0.5, x, u, 2.5e-4, 40)
    assert np.max(np.abs(own - generic)) < 1e-10


def test_unmodelled_friction_is_on_top_of_the_nominal() -> None:
    """The robustness case's ``viscous_friction`` adds to the actuators' ``viscous``."""
    robot = small_job()["robot"]
    plant = independent_plant(robot, actuators=TWO_ACTUATORS, viscous_friction=0.3)
    assert np.allclose(plant.friction, B2 + 0.3)
    assert np.allclose(plant.coulomb, FC2) and np.allclose(plant.coulomb_width, W2)
    bare = independent_plant(robot, viscous_friction=0.3)
    assert np.allclose(bare.friction, 0.3) and not np.any(bare.coulomb)


def test_problem_and_gain_table_carry_the_friction() -> None:
    doc = small_job()
    doc["actuators"] = copy.deepcopy(TWO_ACTUATORS)
    problem = build_problem(JobDocument.model_validate(doc))
    acts = problem.actuator_documents()
    assert [a["viscous"] for a in acts] == [0.9, 0.25]
    assert [a["coulomb_width"] for a in acts] == [0.02, DEFAULT_COULOMB_WIDTH]
    # without friction the gain table's actuators are what they were
    plain = build_problem(JobDocument.model_validate(small_job())).actuator_documents()
    assert plain == [{"stall_torque": 50.0, "no_load_speed": 5.6, "gear_ratio": 1.0}] * 2


# ---------------------------------------------------------------------------- capacity
def _open_loop(actuator_fields: dict | None) -> dict:
    doc = small_job("friction open-loop")
    doc["controller"] = {"type": "open-loop"}
    doc["verification"] = {"robustness": False}
    if actuator_fields is not None:
        for a in doc["actuators"]:
            a.update(actuator_fields)
    r = solve_job(doc)
    assert r["status"] == "succeeded", r["message"]
    return r


def test_zero_friction_keeps_the_capacity_and_viscous_friction_lowers_it() -> None:
    """The open-loop capacity (``nlp_dlcc_kg``, the open-loop bound) of the seed arm's harmonic
    path: identical with the friction fields absent or explicitly zero, and lower with a viscous
    friction, since the motor spends part of its envelope on ``b qdot`` along the moving path."""
    absent = _open_loop(None)
    zero = _open_loop({"viscous": 0.0, "coulomb": 0.0, "coulomb_width": 0.05})
    assert zero["nlp_dlcc_kg"] == absent["nlp_dlcc_kg"] > 0
    assert zero["dlcc_kg"] == absent["dlcc_kg"]
    assert zero["bounds"] == absent["bounds"]
    assert zero["gains"]["u_ff"] == absent["gains"]["u_ff"]
    viscous = _open_loop({"viscous": 2.0})
    assert viscous["bounds"]["open_loop_dlcc_kg"] == viscous["nlp_dlcc_kg"]
    assert 0 < viscous["nlp_dlcc_kg"] < absent["nlp_dlcc_kg"] - 1e-3
    # a motionless hold has no friction: the static capacity is unchanged
    assert viscous["bounds"]["static_dlcc_kg"] == absent["bounds"]["static_dlcc_kg"]


def test_a_job_with_friction_verifies_as_deployed() -> None:
    """The seed arm's harmonic path (10 elements) with b = 0.5 N m s/rad and fc = 0.5 N m on both
    joints: designed on the model with friction, verified as deployed on the plant with friction."""
    plain = small_job("frictionless")
    plain["verification"] = {"robustness": False}
    doc = copy.deepcopy(plain)
    doc["name"] = "with friction"
    for a in doc["actuators"]:
        a.update(viscous=0.5, coulomb=0.5)
    base, r = solve_job(plain), solve_job(doc)
    assert base["status"] == r["status"] == "succeeded", r["message"]
    assert r["verification"]["passed"] is True
    assert r["verification"]["max_tracking_error"] <= doc["tolerance"]
    assert 0 < r["dlcc_kg"] < base["dlcc_kg"]
    assert r["bounds"]["open_loop_dlcc_kg"] < base["bounds"]["open_loop_dlcc_kg"]
    acts = r["gains"]["actuators"]
    assert all(a["viscous"] == 0.5 and a["coulomb"] == 0.5 for a in acts)
    # the as-deployed run needs the friction the table carries: its feedforward pays for it, so
    # a frictionless plant would be pushed ahead of the path by about the friction torque
    from app.solver.problem.build import build_problem as problem_of
    from app.solver.verify.verification import verify_table

    reference = problem_of(JobDocument.model_validate(doc)).reference
    gains = copy.deepcopy(r["gains"])
    for a in gains["actuators"]:
        a.update(viscous=0.0, coulomb=0.0)
    without, _ = verify_table(gains, reference, doc["tolerance"], spectral_radius=False)
    with_, _ = verify_table(r["gains"], reference, doc["tolerance"], spectral_radius=False)
    assert with_["max_tracking_error"] == pytest.approx(r["verification"]["max_tracking_error"], rel=1e-9)
    assert without["max_tracking_error"] > with_["max_tracking_error"]


# ---------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    ("field", "value"),
    [("viscous", -0.1), ("coulomb", -1.0), ("coulomb_width", 0.0), ("coulomb_width", -0.01), ("viscous", math.inf)],
)
def test_bad_friction_is_refused_naming_the_field(field: str, value: float) -> None:
    doc = small_job()
    doc["actuators"][1][field] = value
    with pytest.raises(ValidationError) as exc:
        JobDocument.model_validate(doc)
    errors = format_validation_errors(exc.value.errors())
    assert [f for f, _ in errors] == [f"actuators.1.{field}"]
