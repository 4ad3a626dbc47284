"""The payload as a rigid body (centre of mass and inertia per kg, tool frame): the NLP's models,
the independent plants and the shapes against oracles written here (a closed form treating the
body as part of link 2, pinocchio with the body appended to the tool frame), a solved job, and
the refusals of bad bodies."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest

from app.schemas import BoxShape, CylinderShape, JobDocument, SphereShape
from app.solver.problem.build import build_problem, job_errors
from app.solver.robots.arms import Link, PayloadBody, PlanarArm
from app.solver.robots.models import arm_from_spec
from app.solver.robots.urdf import urdf_arm
from app.solver.verify.plants import ClosedForm2R, PinocchioPlant, independent_plant
from tests.api.harness import small_job
from tests.solver.pin_oracle import flat, pin_q, rel

pin = pytest.importorskip("pinocchio")

ROOT = Path(__file__).resolve().parents[2]
URDF = ROOT / "examples" / "urdf"
TOL = 1e-10

# a 2-link planar arm and its payload body: com (m) from the tool point in the last link's frame
# (x along it, y normal to it in the plane), izz per kg (m^2)
L1, C1, M1, I1 = 1.0, 0.5, 2.0, 0.166
L2, C2, M2, I2 = 0.8, 0.3, 1.5, 0.1
G0 = 9.81
CX, CY, IZZ = 0.1, 0.05, 0.02
MP = 3.7


def _planar_doc(links: list[tuple[float, float, float, float]], body: dict | None) -> dict:
    doc = {
        "type": "planar",
        "links": [{"length": a, "com": b, "mass": c, "inertia": d} for a, b, c, d in links],
        "gravity": G0,
    }
    if body is not None:
        doc["payload_body"] = body
    return doc


TWO = [(L1, C1, M1, I1), (L2, C2, M2, I2)]
THREE = [(0.6, 0.3, 1.2, 0.05), (0.5, 0.2, 1.0, 0.04), (0.4, 0.15, 0.7, 0.02)]


def closed_form(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, mp: float) -> tuple[np.ndarray, ...]:
    """D, C, G and tau of the 2-link arm with the body as part of link 2: mass m2 + mp, first
    moment (sx, sy) in link 2's frame, inertia about joint 2 by the parallel-axis theorem."""
    sx, sy = M2 * C2 + mp * (L2 + CX), mp * CY
    i2o = I2 + M2 * C2**2 + mp * (IZZ + (L2 + CX) ** 2 + CY**2)
    i1o = I1 + M1 * C1**2 + (M2 + mp) * L1**2
    c2, s2 = np.cos(q[1]), np.sin(q[1])
    beta = L1 * (sx * c2 - sy * s2)  # link 1 / link 2 coupling
    h = L1 * (sx * s2 + sy * c2)  # -d beta / d q2
    D = np.array([[i1o + i2o + 2 * beta, i2o + beta], [i2o + beta, i2o]])
    C = np.array([-h * (2 * qd[0] * qd[1] + qd[1] ** 2), h * qd[0] ** 2])
    phi = q[0] + q[1]
    g2 = G0 * (sx * np.cos(phi) - sy * np.sin(phi))
    G = np.array([G0 * (M1 * C1 + (M2 + mp) * L1) * np.cos(q[0]) + g2, g2])
    return D, C, G, D @ qdd + C + G


def _samples(n: int, count: int = 12, seed: int = 3) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    return [tuple(rng.uniform(-3, 3, n) for _ in range(3)) for _ in range(count)]  # type: ignore[misc]


# ----------------------------------------------------------------------------- (a) planar closed form
def test_planar_model_with_a_body_matches_the_closed_form() -> None:
    arm = arm_from_spec(_planar_doc(TWO, {"com": [CX, CY], "inertia": IZZ}))
    assert isinstance(arm, PlanarArm) and arm.payload == PayloadBody.planar(CX, CY, IZZ)
    for q, qd, qdd in _samples(2):
        D, C, G, tau = closed_form(q, qd, qdd, MP)
        assert np.abs(np.asarray(arm.mass_matrix(q, MP)) - D).max() <= TOL * max(1.0, np.abs(D).max())
        assert np.abs(flat(arm.coriolis(q, qd, MP)) - C).max() <= TOL * max(1.0, np.abs(C).max())
        assert np.abs(flat(arm.gravity_torque(q, MP)) - G).max() <= TOL * max(1.0, np.abs(G).max())
        assert np.abs(flat(arm.inverse_dynamics(q, qd, qdd, MP)) - tau).max() <= TOL * max(1.0, np.abs(tau).max())
        assert rel(flat(arm.forward_dynamics(q, qd, tau, MP)), qdd) <= 1e-9


def test_a_default_body_is_the_point_payload_exactly() -> None:
    point = PlanarArm(tuple(Link(*lk) for lk in TWO), G0)
    zero = arm_from_spec(_planar_doc(TWO, {"com": [0.0, 0.0], "inertia": 0.0}))
    for q, qd, qdd in _samples(2, 4):
        assert np.array_equal(flat(point.inverse_dynamics(q, qd, qdd, MP)), flat(zero.inverse_dynamics(q, qd, qdd, MP)))
        assert np.array_equal(flat(point.mass_matrix(q, MP)), flat(zero.mass_matrix(q, MP)))


# ----------------------------------------------------------------------------- (b) planar vs pinocchio
def _planar_pin(links: list[tuple[float, float, float, float]], mp: float, body: tuple[float, float, float]):
    """A planar arm in pinocchio (RZ joints, x along each link, gravity -y) with the body appended
    to the last joint at the tool frame (the last link's far end)."""
    model = pin.Model()
    parent, offset = 0, 0.0
    for k, (length, com, mass, inertia) in enumerate(links):
        jid = model.addJoint(parent, pin.JointModelRZ(), pin.SE3(np.eye(3), np.array([offset, 0.0, 0.0])), f"j{k}")
        model.appendBodyToJoint(jid, pin.Inertia(mass, np.array([com, 0.0, 0.0]), np.diag([1e-6, 1e-6, inertia])),
                                pin.SE3.Identity())  # fmt: skip
        parent, offset = jid, length
    tool = pin.SE3(np.eye(3), np.array([links[-1][0], 0.0, 0.0]))
    cx, cy, izz = body
    model.appendBodyToJoint(parent, pin.Inertia(mp, np.array([cx, cy, 0.0]), mp * np.diag([0.0, 0.0, izz])), tool)
    model.gravity.linear = np.array([0.0, -G0, 0.0])
    return model


def _pin_terms(model, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> tuple[np.ndarray, ...]:
    data = model.createData()
    pq = pin_q(model, q)
    M = pin.crba(model, data, pq)
    M = np.triu(M) + np.triu(M, 1).T
    G = pin.computeGeneralizedGravity(model, data, pq)
    C = pin.rnea(model, data, pq, qd, np.zeros(len(q))) - G
    return M, C, G, pin.rnea(model, data, pq, qd, qdd)


@pytest.mark.parametrize("links", [TWO, THREE], ids=["2-link", "3-link"])
def test_planar_model_with_a_body_matches_pinocchio(links: list[tuple[float, float, float, float]]) -> None:
    arm = arm_from_spec(_planar_doc(links, {"com": [CX, CY], "inertia": IZZ}))
    model = _planar_pin(links, MP, (CX, CY, IZZ))
    for q, qd, qdd in _samples(len(links)):
        M, C, G, tau = _pin_terms(model, q, qd, qdd)
        assert rel(arm.mass_matrix(q, MP), M) <= TOL
        assert rel(flat(arm.coriolis(q, qd, MP)), C) <= TOL
        assert rel(flat(arm.gravity_torque(q, MP)), G) <= TOL
        assert rel(flat(arm.inverse_dynamics(q, qd, qdd, MP)), tau) <= TOL


# ----------------------------------------------------------------------------- (c) urdf vs pinocchio
# a full per-kg inertia (products of inertia included; positive definite, triangle inequality)
SPATIAL_COM = np.array([0.03, -0.04, 0.1])
SPATIAL_I = np.array([[0.004, 0.0005, -0.0003], [0.0005, 0.003, 0.0002], [-0.0003, 0.0002, 0.002]])
SIX_I = [0.004, 0.003, 0.002, 0.0005, -0.0003, 0.0002]  # ixx, iyy, izz, ixy, ixz, iyz
SIX = tuple(f"joint{i}" for i in range(1, 7))
SHIPPED = [
    ("ur5", SIX, "tool0", (0.0, 0.0, -9.81)),
    ("puma560", SIX, "tool0", (0.0, 0.0, -9.81)),
    ("seed2r", ("shoulder", "elbow"), "tool", (0.0, -9.81, 0.0)),
]


def _urdf_pin(text: str, tool: str, gravity: tuple[float, float, float], offset: np.ndarray, mp: float):
    """pinocchio from the URDF with the body appended to the tool frame: centre of mass at
    ``offset + SPATIAL_COM`` and inertia ``mp SPATIAL_I`` about it, tool-frame axes."""
    model = pin.buildModelFromXML(text)
    model.gravity.linear[:] = gravity
    frame = model.frames[model.getFrameId(tool)]
    model.appendBodyToJoint(frame.parentJoint, pin.Inertia(mp, offset + SPATIAL_COM, mp * SPATIAL_I), frame.placement)
    return model


@pytest.mark.parametrize("backend", ["rnea", "adam"])
@pytest.mark.parametrize(("name", "joints", "tool", "gravity"), SHIPPED, ids=[s[0] for s in SHIPPED])
def test_urdf_model_with_a_body_matches_pinocchio(
    name: str, joints: tuple[str, ...], tool: str, gravity: tuple[float, float, float], backend: str
) -> None:
    text = (URDF / f"{name}.urdf").read_text()
    offset = np.array([0.01, -0.02, 0.03])
    body = PayloadBody(tuple(SPATIAL_COM), tuple(SIX_I))  # type: ignore[arg-type]
    arm = urdf_arm(text, joints, tool, gravity, tuple(offset), (), 1.0, backend, payload=body)
    model = _urdf_pin(text, tool, gravity, offset, MP)
    for q, qd, qdd in _samples(len(joints), 8):
        M, C, G, tau = _pin_terms(model, q, qd, qdd)
        assert rel(arm.mass_matrix(q, MP), M) <= TOL
        assert rel(flat(arm.coriolis(q, qd, MP)), C) <= TOL
        assert rel(flat(arm.gravity_torque(q, MP)), G) <= TOL
        assert rel(flat(arm.inverse_dynamics(q, qd, qdd, MP)), tau) <= TOL
    # the tool point stays the tool link's origin plus the offset (the body does not move it)
    data = model.createData()
    q = _samples(len(joints), 1)[0][0]
    pin.forwardKinematics(model, data, pin_q(model, q))
    pin.updateFramePlacements(model, data)
    assert rel(flat(arm.tool_position(q)), data.oMf[model.getFrameId(tool)].act(offset)) <= TOL


# ----------------------------------------------------------------------------- (d) independent plants
def test_closed_form_plant_with_a_body_matches_the_closed_form() -> None:
    plant = independent_plant(_planar_doc(TWO, {"com": [CX, CY], "inertia": IZZ}))
    assert isinstance(plant, ClosedForm2R)
    for q, qd, qdd in _samples(2):
        D, _, _, tau = closed_form(q, qd, qdd, MP)
        assert rel(plant.mass_matrix(q, MP), D) <= TOL
        assert rel(plant.mass_matrices(q[None, :], MP)[0], D) <= TOL
        assert rel(plant.forward_dynamics(q, qd, tau, MP), qdd) <= 1e-9
        assert rel(plant.forward_dynamics_many(q[None, :], qd[None, :], tau[None, :], MP)[0], qdd) <= 1e-9
        assert rel(plant.mass_solve(q, MP, tau), np.linalg.solve(D, tau)) <= 1e-9
    # the float RK4 path integrates the same equations as forward_dynamics
    x, tau = np.array([0.3, -0.4, 0.5, 0.2]), np.array([3.0, -1.0])
    h = 1e-3
    f = lambda s: np.concatenate([s[2:], plant.forward_dynamics(s[:2], s[2:], tau, MP)])  # noqa: E731
    k1 = f(x)
    k2 = f(x + h / 2 * k1)
    k3 = f(x + h / 2 * k2)
    k4 = f(x + h * k3)
    assert rel(plant.rk4_hold(MP, x, tau, h, 1)[0], x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)) <= 1e-12


def test_planar_pinocchio_plant_with_a_body_matches_pinocchio() -> None:
    plant = independent_plant(_planar_doc(THREE, {"com": [CX, CY], "inertia": IZZ}))
    assert isinstance(plant, PinocchioPlant)
    model = _planar_pin(THREE, MP, (CX, CY, IZZ))
    for q, qd, qdd in _samples(3):
        M, _, _, tau = _pin_terms(model, q, qd, qdd)
        assert rel(plant.mass_matrix(q, MP), M) <= TOL
        assert rel(plant.forward_dynamics(q, qd, tau, MP), qdd) <= 1e-9


@pytest.mark.parametrize(("name", "joints", "tool", "gravity"), SHIPPED[:2], ids=[s[0] for s in SHIPPED[:2]])
def test_urdf_pinocchio_plant_with_a_body_matches_pinocchio(
    name: str, joints: tuple[str, ...], tool: str, gravity: tuple[float, float, float]
) -> None:
    text = (URDF / f"{name}.urdf").read_text()
    offset = np.array([0.01, -0.02, 0.03])
    doc = {"type": "urdf", "urdf": text, "joints": list(joints), "tool": tool, "gravity": list(gravity),
           "payload_offset": list(offset), "payload_body": {"com": list(SPATIAL_COM), "inertia": SIX_I}}  # fmt: skip
    plant = independent_plant(doc)
    model = _urdf_pin(text, tool, gravity, offset, MP)
    for q, qd, qdd in _samples(len(joints), 6):
        M, _, _, tau = _pin_terms(model, q, qd, qdd)
        assert rel(plant.mass_matrix(q, MP), M) <= TOL
        assert rel(plant.forward_dynamics(q, qd, tau, MP), qdd) <= 1e-8
    # and the NLP's model built from the same robot document agrees with the plant
    arm = arm_from_spec(doc)
    q, qd, qdd = _samples(len(joints), 1)[0]
    assert rel(flat(arm.forward_dynamics(q, qd, flat(arm.inverse_dynamics(q, qd, qdd, MP)), MP)),
               plant.forward_dynamics(q, qd, flat(arm.inverse_dynamics(q, qd, qdd, MP)), MP)) <= 1e-8  # fmt: skip


# ----------------------------------------------------------------------------- (e) shapes
def _quadrature(inside, half: np.ndarray, k: int = 80) -> np.ndarray:
    """Per-kg inertia about the centre of a uniform solid (midpoint rule on a k^3 grid over the
    box ``[-half, half]``, ``inside(x, y, z)`` the indicator): an oracle independent of the
    formulas."""
    axes = [(np.arange(k) + 0.5) / k * 2 * h - h for h in half]
    x, y, z = np.meshgrid(*axes, indexing="ij")
    m = inside(x, y, z)
    w = m / m.sum()
    return np.array([np.sum(w * (y * y + z * z)), np.sum(w * (x * x + z * z)), np.sum(w * (x * x + y * y))])


def test_shape_inertias_are_the_textbook_formulas() -> None:
    a, b, c = 0.2, 0.15, 0.1
    box = BoxShape(type="box", size=(a, b, c)).inertia_per_kg()
    assert box == pytest.approx(((b * b + c * c) / 12, (a * a + c * c) / 12, (a * a + b * b) / 12, 0, 0, 0), rel=1e-15)
    r, length = 0.05, 0.3
    cyl = CylinderShape(type="cylinder", radius=r, length=length).inertia_per_kg()
    side = (3 * r * r + length * length) / 12
    assert cyl == pytest.approx((side, side, r * r / 2, 0, 0, 0), rel=1e-15)
    sph = SphereShape(type="sphere", radius=r).inertia_per_kg()
    assert sph == pytest.approx((0.4 * r * r,) * 3 + (0, 0, 0), rel=1e-15)
    # against a quadrature of the solid
    ones = lambda x, y, z: np.ones_like(x)  # noqa: E731
    assert _quadrature(ones, np.array([a, b, c]) / 2) == pytest.approx(box[:3], rel=1e-3)
    in_cyl = lambda x, y, z: (x * x + y * y <= r * r).astype(float)  # noqa: E731
    assert _quadrature(in_cyl, np.array([r, r, length / 2])) == pytest.approx(cyl[:3], rel=1e-2)
    in_sph = lambda x, y, z: (x * x + y * y + z * z <= r * r).astype(float)  # noqa: E731
    assert _quadrature(in_sph, np.array([r, r, r])) == pytest.approx(sph[:3], rel=1e-2)


def test_a_shape_in_the_job_document_reaches_the_model_per_kg() -> None:
    doc = small_job("body")
    doc["payload"] = {"mode": "maximize", "com": [0.1, 0.05], "shape": {"type": "box", "size": [0.2, 0.1, 0.1]}}
    problem = build_problem(JobDocument.model_validate(doc))
    assert problem.robot_document()["payload_body"] == {"com": [0.1, 0.05], "inertia": (0.2**2 + 0.1**2) / 12}
    assert problem.arm.payload == PayloadBody.planar(0.1, 0.05, (0.2**2 + 0.1**2) / 12)
    urdf = {"type": "urdf", "urdf": (URDF / "ur5.urdf").read_text(), "joints": list(SIX), "tool": "tool0"}
    job = {**small_job("ur5"), "robot": urdf, "actuators": None, "trajectory": {"type": "harmonic", "duration": 1.0,
           "joints": [{"amplitude": 0.1, "frequency": 1.0}] * 6}}  # fmt: skip
    job.pop("actuators")
    job["payload"] = {"mode": "fixed", "mass": 1.0, "com": [0.0, 0.0, 0.1],
                      "shape": {"type": "cylinder", "radius": 0.05, "length": 0.2}}  # fmt: skip
    p = build_problem(JobDocument.model_validate(job))
    side = (3 * 0.05**2 + 0.2**2) / 12
    assert p.robot_document()["payload_body"] == {"com": [0.0, 0.0, 0.1], "inertia": [side, side, 0.05**2 / 2, 0, 0, 0]}


# ----------------------------------------------------------------------------- (f) a solved job
def test_a_body_payload_job_solves_and_verifies_and_a_default_body_changes_nothing() -> None:
    from app.solver.nlp import cache
    from app.solver.pipeline import solve_job

    doc = small_job("body")
    doc["discretization"] = {"elements": 10}
    doc["verification"] = {"robustness": False}
    cache.clear()  # each solve below builds its own transcription
    point = solve_job(copy.deepcopy(doc))
    cache.clear()
    zero = copy.deepcopy(doc)
    zero["payload"] = {"mode": "maximize", "com": [0.0, 0.0], "inertia": 0.0}
    same = solve_job(zero)
    assert point["status"] == same["status"] == "succeeded"
    assert same["dlcc_kg"] == point["dlcc_kg"]
    assert same["bounds"]["open_loop_dlcc_kg"] == point["bounds"]["open_loop_dlcc_kg"]
    assert "payload_body" not in same["gains"]["robot"]

    body = copy.deepcopy(doc)
    body["payload"] = {"mode": "maximize", "com": [0.1, 0.05], "shape": {"type": "box", "size": [0.2, 0.1, 0.1]}}
    cache.clear()
    result = solve_job(body)
    assert result["status"] == "succeeded"
    assert result["verification"]["passed"] is True
    bound = result["bounds"]["open_loop_dlcc_kg"]
    assert bound != point["bounds"]["open_loop_dlcc_kg"]  # the body changes the dynamics
    assert result["dlcc_kg"] >= 0.95 * bound
    # the gain table carries the body, so the verification plant and the law's D(q) use it
    assert result["gains"]["robot"]["payload_body"] == {"com": [0.1, 0.05], "inertia": (0.2**2 + 0.1**2) / 12}
    # and so does the device slot (a planar arm with a body carries the model blob too)
    from app.export.slot import decode_slot, encode_slot

    slot = decode_slot(encode_slot(result["gains"]))
    assert slot.robot_document()["payload_body"] == result["gains"]["robot"]["payload_body"]
    assert decode_slot(encode_slot(point["gains"])).model is None  # a point payload: rows only, as before


# ----------------------------------------------------------------------------- (g) bad input
def _with_payload(payload: dict, robot: dict | None = None) -> list[tuple[str, str]]:
    doc = small_job("bad")
    doc["payload"] = payload
    if robot is not None:  # a urdf arm: actuators from its limits, a 6-joint motion
        doc["robot"] = robot
        doc.pop("actuators")
        doc["trajectory"] = {"type": "harmonic", "duration": 1.0, "joints": [{"amplitude": 0.1, "frequency": 1.0}] * 6}
    return job_errors(doc)


UR5 = {"type": "urdf", "urdf": (URDF / "ur5.urdf").read_text(), "joints": list(SIX), "tool": "tool0"}


@pytest.mark.parametrize(
    ("payload", "field", "words"),
    [
        ({"com": [2.5, 0.0]}, "payload.com", "at most 2 m"),
        ({"com": [0.1, 0.0, 0.0]}, "payload.com", "[x, y]"),
        ({"inertia": -0.1}, "payload.inertia", "must be >= 0"),
        ({"inertia": "big"}, "payload.inertia", "expected a number"),
        ({"inertia": [0.01, 0.01, 0.01, 0, 0, 0]}, "payload.inertia", "one number"),
        ({"shape": {"type": "box", "size": [0.1, 0.0, 0.1]}}, "payload.shape.size.1", "greater than 0"),
        ({"shape": {"type": "cylinder", "radius": -0.1, "length": 0.1}}, "payload.shape.radius", "greater than 0"),
        ({"shape": {"type": "sphere", "radius": 0.0}}, "payload.shape.radius", "greater than 0"),
        ({"inertia": 0.01, "shape": {"type": "sphere", "radius": 0.1}}, "payload", "payload.inertia or payload.shape"),
    ],
)
def test_bad_planar_bodies_are_refused_naming_the_field(payload: dict, field: str, words: str) -> None:
    errors = _with_payload({"mode": "maximize", **payload})
    assert errors and errors[0][0] == field, errors
    assert words in errors[0][1], errors


@pytest.mark.parametrize(
    ("payload", "field", "words"),
    [
        ({"inertia": [0.01, 0.01, -0.01, 0, 0, 0]}, "payload.inertia", "not positive definite"),
        ({"inertia": [0.01, 0.01, 0.01, 0.02, 0, 0]}, "payload.inertia", "not positive definite"),
        ({"inertia": [0.001, 0.001, 0.01, 0, 0, 0]}, "payload.inertia", "triangle inequality"),
        ({"inertia": [0.01, 0.01]}, "payload.inertia", "expected 6"),
        ({"inertia": 0.01}, "payload.inertia", "six values"),
        ({"com": [0.0, 0.0]}, "payload.com", "[x, y, z]"),
        ({"com": [1.5, 1.5, 0.0]}, "payload.com", "at most 2 m"),
    ],
)
def test_bad_spatial_bodies_are_refused_naming_the_field(payload: dict, field: str, words: str) -> None:
    errors = _with_payload({"mode": "fixed", "mass": 1.0, **payload}, UR5)
    assert errors and errors[0][0] == field, errors
    assert words in errors[0][1], errors


def test_a_body_given_on_the_robot_is_refused() -> None:
    doc = small_job("bad")
    doc["robot"]["payload_body"] = {"com": [0.1, 0.0], "inertia": 0.0}
    errors = job_errors(doc)
    assert errors and errors[0][0] == "robot.payload_body", errors
