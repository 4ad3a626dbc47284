"""URDF robots: dynamics against pinocchio, the seed arm as URDF, malformed documents, spatial IK."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest

from app.schemas import JobDocument
from app.solver.errors import SpecError
from app.solver.robots.models import arm_from_spec, resolve_robot
from app.solver.robots.spatial_ik import solve_ik
from app.solver.robots.urdf import urdf_arm
from tests.solver.pin_oracle import flat, pin_q, rel

pin = pytest.importorskip("pinocchio")

ROOT = Path(__file__).resolve().parents[2]
URDF = ROOT / "examples" / "urdf"
SIX = tuple(f"joint{i}" for i in range(1, 7))
SHIPPED = [
    ("puma560", SIX, "tool0", (0.0, 0.0, -9.81)),
    ("ur5", SIX, "tool0", (0.0, 0.0, -9.81)),
    ("seed2r", ("shoulder", "elbow"), "tool", (0.0, -9.81, 0.0)),
]


@pytest.mark.parametrize("backend", ["rnea", "adam"])
@pytest.mark.parametrize(("name", "joints", "tool", "gravity"), SHIPPED)
def test_dynamics_match_pinocchio(
    name: str, joints: tuple[str, ...], tool: str, gravity: tuple[float, float, float], backend: str
) -> None:
    text = (URDF / f"{name}.urdf").read_text()
    offset = np.array([0.01, -0.02, 0.03])
    armature = tuple(0.05 * (k + 1) for k in range(len(joints)))
    arm = urdf_arm(text, joints, tool, gravity, tuple(offset), armature, 1.0, backend)
    model = pin.buildModelFromXML(text)
    model.gravity.linear[:] = gravity
    model.armature[:] = armature
    frame = model.frames[model.getFrameId(tool)]
    mp = 1.7  # payload: a point mass at the offset in the tool frame
    model.appendBodyToJoint(frame.parentJoint, pin.Inertia(mp, offset, np.zeros((3, 3))), frame.placement)
    data = model.createData()
    rng = np.random.default_rng(7)
    n = len(joints)
    for _ in range(20):
        q, qd, qdd = (rng.uniform(-3, 3, n) for _ in range(3))
        pq = pin_q(model, q)
        M = pin.crba(model, data, pq)
        M = np.triu(M) + np.triu(M, 1).T
        G = pin.computeGeneralizedGravity(model, data, pq)
        C = pin.rnea(model, data, pq, qd, np.zeros(n)) - G
        tau = pin.rnea(model, data, pq, qd, qdd)
        assert rel(arm.mass_matrix(q, mp), M) < 1e-8
        assert rel(flat(arm.coriolis(q, qd, mp)), C) < 1e-8
        assert rel(flat(arm.gravity_torque(q, mp)), G) < 1e-8
        assert rel(flat(arm.inverse_dynamics(q, qd, qdd, mp)), tau) < 1e-8
        assert rel(flat(arm.forward_dynamics(q, qd, tau, mp)), qdd) < 1e-8
        pin.forwardKinematics(model, data, pq)
        pin.updateFramePlacements(model, data)
        p = data.oMf[model.getFrameId(tool)].act(offset)
        assert rel(flat(arm.tool_position(q)), p) < 1e-8


def test_seed_2r_urdf_matches_planar_model() -> None:
    planar = arm_from_spec(resolve_robot(JobDocument.model_validate(_seed_doc()).robot, None)[0])
    urdf = arm_from_spec(_seed_urdf_doc()["robot"])
    rng = np.random.default_rng(3)
    for _ in range(20):
        q, qd = rng.uniform(-3, 3, 2), rng.uniform(-3, 3, 2)
        m = float(rng.uniform(0, 5))
        assert rel(urdf.mass_matrix(q, m), np.asarray(planar.mass_matrix(q, m))) < 1e-10
        assert rel(urdf.coriolis(q, qd, m), np.asarray(planar.coriolis(q, qd, m))) < 1e-10
        assert rel(urdf.gravity_torque(q, m), np.asarray(planar.gravity_torque(q, m))) < 1e-10
        assert rel(flat(urdf.tool_position(q))[:2], flat(planar.tool_position(q))) < 1e-12


def _seed_doc() -> dict:
    return json.loads((ROOT / "examples" / "seed-harmonic.json").read_text())


def _seed_urdf_doc() -> dict:
    doc = copy.deepcopy(_seed_doc())
    doc["robot"] = {
        "type": "urdf",
        "urdf": (URDF / "seed2r.urdf").read_text(),
        "joints": ["shoulder", "elbow"],
        "tool": "tool",
        "gravity": [0.0, -9.81, 0.0],
    }
    doc["actuators"] = [{"stall_torque": 50.0, "no_load_speed": 5.6}] * 2
    return doc


@pytest.mark.slow
def test_seed_2r_urdf_same_dlcc() -> None:
    from app.solver.pipeline import solve_job

    a = solve_job(_seed_doc())
    b = solve_job(_seed_urdf_doc())
    assert a["status"] == b["status"] == "succeeded"
    assert b["verification"]["passed"]
    assert b["dlcc_kg"] == pytest.approx(a["dlcc_kg"], rel=5e-3)
    assert b["series"]["tool_xyz"] is not None and len(b["series"]["tool_xy"][0]) == 2


# ----------------------------------------------------------------------------- malformed
GOOD = (URDF / "seed2r.urdf").read_text()


def _robot(text: str = GOOD, joints: tuple[str, ...] = ("shoulder", "elbow"), tool: str = "tool") -> dict:
    return {"type": "urdf", "urdf": text, "joints": list(joints), "tool": tool, "gravity": [0, -9.81, 0]}


@pytest.mark.parametrize(
    ("robot", "field", "words"),
    [
        (_robot("<robot name='x'><link name='a'>"), "robot.urdf", "not well-formed"),
        (_robot("<model/>"), "robot.urdf", "<robot>"),
        (_robot(joints=("shoulder", "wrist")), "robot.joints.1", "no joint named 'wrist'"),
        (_robot(joints=("elbow", "shoulder")), "robot.joints", "chain order"),
        (_robot(joints=("shoulder",)), "robot.joints", "elbow"),
        (_robot(tool="gripper"), "robot.tool", "no link named 'gripper'"),
        (_robot(GOOD.replace('type="continuous"', 'type="floating"', 1)), "robot.urdf", "floating"),
        (_robot(GOOD.replace('type="continuous"', 'type="screw"', 1)), "robot.urdf", "unknown type"),
        (_robot(GOOD.replace('type="continuous"', 'type="prismatic"', 1)), "robot.urdf", "<limit>"),
        (
            _robot(
                GOOD.replace(
                    "</robot>",
                    '<joint name="loop" type="fixed"><parent link="fore"/><child link="upper"/></joint></robot>',
                )
            ),
            "robot.urdf",
            "closed kinematic chains",
        ),
        (
            _robot(
                GOOD.replace(
                    "</robot>",
                    '<link name="finger"><inertial><mass value="0.1"/><inertia ixx="1" '
                    'ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link><joint name="grip" '
                    'type="continuous"><parent link="upper"/><child link="finger"/></joint></robot>',
                )
            ),
            "robot.urdf",
            "branched",
        ),
        (_robot(GOOD.replace('<mass value="2"/>', "", 1)), "robot.urdf", "mass"),
        (_robot(GOOD.replace('<mass value="2"/>', '<mass value="abc"/>', 1)), "robot.urdf", "not a number"),
        (_robot(GOOD.replace('izz="0.166"', 'izz="-5"', 1)), "robot.urdf", "positive semi-definite"),
        (_robot('<!DOCTYPE r [<!ENTITY a "b">]>' + GOOD.split("?>", 1)[1]), "robot.urdf", "DOCTYPE"),
    ],
)
def test_malformed_urdf_names_the_field(robot: dict, field: str, words: str) -> None:
    with pytest.raises(SpecError) as exc:
        arm_from_spec(robot)
    assert exc.value.field == field
    assert words in exc.value.reason


def test_missing_inertial_on_moving_link() -> None:
    import re

    text = re.sub(r'(<link name="fore">)\s*<inertial>.*?</inertial>', r"\1", GOOD, flags=re.S)
    with pytest.raises(SpecError, match="link 'fore' moves with a joint but has no <inertial>"):
        arm_from_spec(_robot(text))


def test_actuators_default_from_urdf_and_rotor_inertia_reflected() -> None:
    doc = json.loads((ROOT / "examples" / "puma560.json").read_text())
    spec = JobDocument.model_validate(doc)
    robot, acts, _ = resolve_robot(spec.robot, spec.actuators)
    g, j = acts[0].gear_ratio, acts[0].rotor_inertia
    assert robot.armature[0] == pytest.approx(g * g * j)
    robot2, acts2, note = resolve_robot(spec.robot, None)
    assert acts2[1].stall_torque == pytest.approx(186.4) and acts2[1].gear_ratio == 1.0
    assert robot2.armature is None and "URDF" in note
    arm = arm_from_spec(robot.model_dump(mode="json"))  # round-trips through JSON
    assert arm.limits[1].position == pytest.approx((-np.pi / 4, 5 * np.pi / 4))
    no_limits = GOOD  # continuous joints without <limit>: actuators are required
    with pytest.raises(SpecError, match="give one actuator entry per joint"):
        resolve_robot(JobDocument.model_validate({**_seed_urdf_doc(), "actuators": None}).robot, None)
    assert no_limits


# ----------------------------------------------------------------------------- spatial IK
def test_spatial_ik_position_orientation_and_branches() -> None:
    arm = urdf_arm((URDF / "puma560.urdf").read_text(), SIX, "tool0", (0.0, 0.0, -9.81))
    q_true = np.array([0.3, 0.7, -2.9, 0.4, 0.8, -0.2])
    H = np.asarray(arm.tool_pose(q_true))
    from scipy.spatial.transform import Rotation

    rpy = Rotation.from_matrix(H[:3, :3]).as_euler("xyz")
    q = solve_ik(arm, H[:3, 3], rpy, seed=q_true + 0.05)
    assert np.allclose(q, q_true, atol=1e-6)
    H2 = np.asarray(arm.tool_pose(q))
    assert np.allclose(H2, H, atol=1e-7)
    # another branch (the other elbow) from another seed reaches the same position
    q_other = solve_ik(arm, H[:3, 3], None, seed=np.array([0.3, 2.0, -0.5, 0.0, 0.5, 0.0]))
    assert np.allclose(flat(arm.tool_position(q_other)), H[:3, 3], atol=1e-7)
    with pytest.raises(SpecError, match="no joint angles"):
        solve_ik(arm, [3.0, 0.0, 0.0], None, field="trajectory.goal")


# ----------------------------------------------------------------------------- model checks (issue 13, item 7)
def _errors(text: str, dynamics: str = "rnea") -> list[tuple[str, str]]:
    from app.solver.problem.build import job_errors

    doc = _seed_urdf_doc()
    doc["robot"]["urdf"] = text
    doc["robot"]["dynamics"] = dynamics
    return job_errors(doc)


UPPER_COM = '<origin xyz="0.5 0 0" rpy="0 0 0"/>'


@pytest.mark.parametrize("xyz", ["0.5 0 nan", "0.5 0", "0.5 0 1e999"])
def test_an_inertial_origin_that_is_not_three_finite_numbers_is_refused(xyz: str) -> None:
    text = GOOD.replace(UPPER_COM, f'<origin xyz="{xyz}" rpy="0 0 0"/>', 1)
    assert _errors(text) == [("robot.urdf", "link 'upper' <inertial>: origin xyz must be three finite numbers")]


@pytest.mark.parametrize("dynamics", ["rnea", "adam"])
def test_an_axis_without_xyz_is_the_urdf_default_on_both_backends(dynamics: str) -> None:
    bare = GOOD.replace('<axis xyz="0 0 1"/>', "<axis/>")
    explicit = GOOD.replace('<axis xyz="0 0 1"/>', '<axis xyz="1 0 0"/>')
    assert _errors(bare, dynamics) == []
    a = urdf_arm(bare, ("shoulder", "elbow"), "tool", (0.0, -9.81, 0.0), backend=dynamics)
    b = urdf_arm(explicit, ("shoulder", "elbow"), "tool", (0.0, -9.81, 0.0), backend="rnea")
    q = np.array([0.3, -0.7])
    assert rel(a.mass_matrix(q, 1.0), np.asarray(b.mass_matrix(q, 1.0))) < 1e-12
    assert rel(a.gravity_torque(q, 1.0), np.asarray(b.gravity_torque(q, 1.0))) < 1e-12


def test_a_moving_link_without_mass_or_inertia_is_refused_naming_its_joint() -> None:
    import re

    text = re.sub(
        r'(<link name="fore">\s*<inertial>.*?)<mass value="2"/>\s*<inertia [^>]*/>',
        r'\1<mass value="0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>',
        GOOD,
        flags=re.S,
    )
    ((field, reason),) = _errors(text)
    assert field == "robot.urdf" and "D(q) is singular" in reason and "joint 2" in reason


def test_dynamics_that_overflow_are_refused() -> None:
    ((field, reason),) = _errors(GOOD.replace('<mass value="2"/>', '<mass value="1e308"/>'))
    assert field == "robot.urdf" and "not finite" in reason


def test_adam_backend_failures_are_refused_at_validation_in_words() -> None:
    """adam reads a string as a URDF only if ``<robot`` is in its first 2048 characters: a long
    prolog, which our parser reads, is refused naming the field, in words (issue 28, item 15:
    no exception class or Python message)."""
    text = '<?xml version="1.0"?><!--' + "x" * 100_000 + "-->" + GOOD.split("?>", 1)[1]
    assert _errors(text, "rnea") == []  # our parser reads it
    ((field, reason),) = _errors(text, "adam")
    assert field == "robot.urdf" and reason.startswith("the dynamics model could not be built")
    assert "'adam' dynamics library could not read this URDF" in reason and "robot.dynamics 'rnea'" in reason
    assert not any(word in reason for word in ("Error", "Exception", "Got:", "<class"))


@pytest.mark.parametrize(
    ("text", "words"),
    [
        (
            GOOD.replace('<link name="tool"/>', '<link name="tool">' + "<a>" * 100_000 + "</a>" * 100_000 + "</link>"),
            "elements are nested 17 deep (<a>); a URDF needs at most 16",
        ),
        (
            GOOD.replace('<link name="tool"/>', '<link name="tool">' + "<a/>" * 20_000 + "</link>"),
            "the URDF has more than 10000 elements",
        ),
    ],
    ids=["deep-nesting", "many-elements"],
)
@pytest.mark.parametrize("dynamics", ["rnea", "adam"])
def test_deep_or_huge_urdf_is_refused_by_our_parser_on_both_backends(text: str, words: str, dynamics: str) -> None:
    """Issue 28, item 7: 100 000 nested elements were accepted and failed the job at verification
    (urdfdom's depth limit); now refused at submission, in words, before any library reads it."""
    ((field, reason),) = _errors(text, dynamics)
    assert field == "robot.urdf" and reason.startswith(words), reason
    assert "Error" not in reason


def _elbow_turned(text: str) -> str:
    """The seed arm with the shoulder's <axis/> left to URDF's default (x, along the upper arm),
    no link inertia about x, and the forearm mounted turned 90 degrees about the elbow's z: D_11
    = (m r^2 + iyy) cos^2 q2 = (2 * 0.5^2 + 0.166) cos^2 q2, singular only where q2 = pi/2."""
    turned = text.replace('<axis xyz="0 0 1"/>', "<axis/>", 1).replace('ixx="0.01"', 'ixx="0"')
    elbow = '<origin xyz="1 0 0" rpy="0 0 0"/>\n    <axis'
    assert turned.count(elbow) == 1
    return turned.replace(elbow, '<origin xyz="1 0 0" rpy="0 0 1.5707963267948966"/>\n    <axis')


def _harmonic_doc(text: str, elbow_amplitude: float) -> dict:
    doc = _seed_urdf_doc()
    doc["robot"]["urdf"] = text
    doc["trajectory"] = {
        "type": "harmonic",
        "joints": [{"amplitude": 1.0, "frequency": 1.0}, {"amplitude": elbow_amplitude, "frequency": 1.0}],
        "duration": 1.0,
    }
    return doc


def test_a_mass_matrix_singular_along_the_path_not_at_its_start_is_refused_naming_the_joint() -> None:
    """q2 = 2 sin(t) reaches pi/2 at t = asin(pi/4) = 0.9033 s, between the samples: D(q) is
    regular at q = 0 and at the start, singular there. The refusal names the shoulder and the
    time; an elbow amplitude of 1 rad never reaches pi/2 and is accepted (D_11 >= 0.666 cos^2 1)."""
    import math

    from app.solver.problem.build import job_errors

    text = _elbow_turned(GOOD)
    ((field, reason),) = job_errors(_harmonic_doc(text, 2.0))
    assert field == "robot.urdf", reason
    assert "along joint 1 ('shoulder', robot.joints.0)" in reason and "URDF's default is 1 0 0" in reason
    t_reported = float(reason.split("at t = ")[1].split(" s")[0])
    assert abs(t_reported - math.asin(math.pi / 4)) < 2e-3, reason
    assert job_errors(_harmonic_doc(text, 1.0)) == []
    arm = urdf_arm(text, ("shoulder", "elbow"), "tool", (0.0, -9.81, 0.0))
    for q2 in (0.0, 0.7, 1.0):  # the closed form the docstring states
        d11 = float(np.asarray(arm.mass_matrix(np.array([0.3, q2]), 0.0))[0, 0])
        assert abs(d11 - (2 * 0.25 + 0.166) * math.cos(q2) ** 2) < 1e-9, (q2, d11)
