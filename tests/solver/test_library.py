"""Robots by name (example-robot-data): every listed arm loads and its dynamics equal pinocchio's;
inertials no rigid body can have are refused naming the link; the PUMA 560 regrouping is exact."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from app.schemas import JobDocument, LibraryRobotSpec
from app.solver.errors import SpecError
from app.solver.robots import library
from app.solver.robots.models import arm_from_spec, library_robot, resolve_robot
from tests.solver.pin_oracle import flat, pin_q, rel

pin = pytest.importorskip("pinocchio")

try:
    ROBOTS = library.robots_dir()
except SpecError:  # pragma: no cover - the extra is part of dev
    pytest.skip("example-robot-data (dlcc[robots]) is not installed", allow_module_level=True)

ROOT = Path(__file__).resolve().parents[2]
# Arms whose tool link carries nothing: the reduced model must equal the original file's with
# the joints off the chain locked at 0.
NOTHING_BEYOND_TOOL = ("ur3", "ur5", "ur10", "kinova", "xarm7", "so101")


def _pin_terms(model: pin.Model, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    data = model.createData()
    pq = pin_q(model, q)
    M = pin.crba(model, data, pq)
    return np.triu(M) + np.triu(M, 1).T, pin.rnea(model, data, pq, qd, qdd)


def _original_locked(name: str, joints: tuple[str, ...]) -> pin.Model:
    """pinocchio's model of the unreduced file with every joint off the chain locked at 0."""
    model = pin.buildModelFromUrdf(str(ROBOTS / library.ARMS[name].file))
    lock = [model.getJointId(n) for n in model.names[1:] if n not in joints]
    return pin.buildReducedModel(model, lock, pin.neutral(model)) if lock else model


@pytest.mark.parametrize("name", list(library.ARMS))
def test_library_arm_dynamics_equal_pinocchio(name: str) -> None:
    urdf, _ = library_robot(LibraryRobotSpec(type="library", name=name))
    arm = arm_from_spec(urdf)
    assert tuple(urdf.joints) == library.ARMS[name].joints and arm.dof == len(urdf.joints)
    models = [pin.buildModelFromXML(urdf.urdf)]
    if name in NOTHING_BEYOND_TOOL:
        models.append(_original_locked(name, tuple(urdf.joints)))
    rng = np.random.default_rng(11)
    worst = 0.0
    for model in models:
        assert [n for n in model.names[1:]] == list(urdf.joints)
        model.gravity.linear[:] = urdf.gravity
        for _ in range(10):
            q, qd, qdd = (rng.uniform(-2, 2, arm.dof) for _ in range(3))
            M, tau = _pin_terms(model, q, qd, qdd)
            worst = max(
                worst, rel(arm.mass_matrix(q, 0.0), M), rel(flat(arm.inverse_dynamics(q, qd, qdd, 0.0)), tau)
            )
    assert worst < 1e-10


def test_tool_link_choice_prunes_what_lies_beyond() -> None:
    hand, _ = library_robot(LibraryRobotSpec(type="library", name="panda"))
    flange, _ = library_robot(LibraryRobotSpec(type="library", name="panda", tool_link="panda_link8"))
    links = {el.get("name") for el in ET.fromstring(hand.urdf).findall("link")}
    assert "panda_hand" in links and "panda_leftfinger" not in links
    assert "panda_hand" not in {el.get("name") for el in ET.fromstring(flange.urdf).findall("link")}
    # oracle: pinocchio's model of the whole file with the fingers' inertias zeroed, fingers locked
    full = pin.buildModelFromUrdf(str(ROBOTS / library.ARMS["panda"].file))
    fingers = [full.getJointId(n) for n in ("panda_finger_joint1", "panda_finger_joint2")]
    for j in fingers:
        full.inertias[j] = pin.Inertia.Zero()
    oracle = pin.buildReducedModel(full, fingers, pin.neutral(full))
    rng = np.random.default_rng(5)
    for _ in range(5):
        q, qd, qdd = (rng.uniform(-2, 2, 7) for _ in range(3))
        M, tau = _pin_terms(oracle, q, qd, qdd)
        assert rel(arm_from_spec(hand).mass_matrix(q, 0.0), M) < 1e-10
        assert rel(flat(arm_from_spec(hand).inverse_dynamics(q, qd, qdd, 0.0)), tau) < 1e-10
    q = np.array([0.0, 0.5, 0.0, -1.5, 0.0, 1.5, 0.0])
    g_hand = flat(arm_from_spec(hand).gravity_torque(q, 0.0))
    g_flange = flat(arm_from_spec(flange).gravity_torque(q, 0.0))
    assert abs(g_hand[1] - g_flange[1]) > 1.0  # the 0.73 kg hand, about 0.5 m out from joint 2
    with pytest.raises(SpecError) as exc:
        library_robot(LibraryRobotSpec(type="library", name="panda", tool_link="nope"))
    assert exc.value.field == "robot.tool_link"
    with pytest.raises(SpecError) as exc:
        library_robot(LibraryRobotSpec(type="library", name="puma"))
    assert exc.value.field == "robot.name" and "ur5" in exc.value.reason


def test_package_uris_resolve_inside_the_wheel() -> None:
    for name in ("ur5", "panda", "so101"):
        text = (ROBOTS / library.ARMS[name].file).read_text()
        uris = re.findall(r'filename="(package://[^"]+)"', text)
        assert uris and all(library.resolve_package_uri(u).is_file() for u in uris)


def test_derived_actuators_follow_the_stated_rule_and_explicit_ones_win() -> None:
    doc = {
        "robot": {"type": "library", "name": "ur5"},
        "trajectory": {"type": "harmonic", "joints": [{"amplitude": 0.1}] * 6},
    }
    spec = JobDocument.model_validate(doc)
    _, acts, note = resolve_robot(spec.robot, None)
    limits = ET.fromstring((ROBOTS / library.ARMS["ur5"].file).read_text())
    effort = [float(limits.find(f"joint[@name='{j}']/limit").get("effort")) for j in library.ARMS["ur5"].joints]
    velocity = [float(limits.find(f"joint[@name='{j}']/limit").get("velocity")) for j in library.ARMS["ur5"].joints]
    assert [a.stall_torque for a in acts] == effort
    assert [a.no_load_speed for a in acts] == pytest.approx([2 * v for v in velocity])
    assert "half of it at the velocity limit" in note and "ur_description" in note
    own = [{"stall_torque": 1.0, "no_load_speed": 2.0, "gear_ratio": 100.0}] * 6
    _, acts2, _ = resolve_robot(
        JobDocument.model_validate({**doc, "actuators": own}).robot,
        JobDocument.model_validate({**doc, "actuators": own}).actuators,
    )
    assert [a.gear_ratio for a in acts2] == [100.0] * 6


# ----------------------------------------------------------------------------- physical inertials
SEED = (ROOT / "examples" / "urdf" / "seed2r.urdf").read_text()


def _with_fore(mass: str, inertia: str) -> dict:
    text = re.sub(
        r'(<link name="fore">.*?<mass value=")[^"]*("/>\s*<inertia )[^/]*/>',
        lambda m: f"{m.group(1)}{mass}{m.group(2)}{inertia}/>",
        SEED,
        flags=re.S,
    )
    assert text != SEED or mass == "2"
    return {"type": "urdf", "urdf": text, "joints": ["shoulder", "elbow"], "tool": "tool", "gravity": [0, -9.81, 0]}


@pytest.mark.parametrize(
    ("mass", "inertia", "words"),
    [
        ("2", 'ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.166"', "triangle inequality"),
        ("2", 'ixx="0.1" ixy="0.2" ixz="0" iyy="0.1" iyz="0" izz="0.166"', "not positive semi-definite"),
        ("0", 'ixx="0.01" ixy="0" ixz="0" iyy="0.166" iyz="0" izz="0.166"', "massless body has no inertia"),
        ("-1", 'ixx="0.01" ixy="0" ixz="0" iyy="0.166" iyz="0" izz="0.166"', "mass must be"),
    ],
)
def test_non_physical_inertial_is_refused_naming_the_link(mass: str, inertia: str, words: str) -> None:
    with pytest.raises(SpecError) as exc:
        arm_from_spec(_with_fore(mass, inertia))
    assert exc.value.field == "robot.urdf"
    assert "link 'fore'" in exc.value.reason and words in exc.value.reason


def test_massless_link_without_inertia_is_accepted_and_noted() -> None:
    robot = _with_fore("0", 'ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"')
    spec = JobDocument.model_validate(
        {
            "robot": robot,
            "actuators": [{"stall_torque": 50.0, "no_load_speed": 5.6}] * 2,
            "trajectory": {"type": "harmonic", "joints": [{"amplitude": 0.1}] * 2},
        }
    )
    _, _, note = resolve_robot(spec.robot, spec.actuators)
    assert "Massless links" in note and "fore" in note


def test_puma560_regrouped_inertials_are_physical_and_leave_the_dynamics_unchanged() -> None:
    """The shipped URDF against the published set (Corke's mdl_puma560 numbers, which no rigid
    body has) built by the same generator, both in pinocchio: identical M(q) and tau."""
    import importlib

    gen = importlib.import_module("tools.gen_urdf")
    shipped = (ROOT / "examples" / "urdf" / "puma560.urdf").read_text()
    assert shipped == gen.puma560()
    regroup, mass1 = gen.PUMA_REGROUP, gen.PUMA_LINK1_MASS
    try:
        gen.PUMA_REGROUP, gen.PUMA_LINK1_MASS = 0.0, 0.0
        published = gen.puma560()
    finally:
        gen.PUMA_REGROUP, gen.PUMA_LINK1_MASS = regroup, mass1
    # mdl_puma560's link 1: m = 0, I = diag(0, 0.35, 0) in DH frame 1 (izz in the URDF frame)
    published = published.replace('ixx="0.175" ixy="0" ixz="0" iyy="0.175"', 'ixx="0" ixy="0" ixz="0" iyy="0"', 1)
    assert '<mass value="0"/>\n      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0.35"/>' in published
    six = [f"joint{i}" for i in range(1, 7)]
    arm_from_spec({"type": "urdf", "urdf": shipped, "joints": six, "tool": "tool0"})  # passes the checks
    with pytest.raises(SpecError, match="link 'link[13]'"):
        arm_from_spec({"type": "urdf", "urdf": published, "joints": six, "tool": "tool0"})
    a, b = pin.buildModelFromXML(shipped), pin.buildModelFromXML(published)
    rng = np.random.default_rng(3)
    for _ in range(20):
        q, qd, qdd = (rng.uniform(-3, 3, 6) for _ in range(3))
        Ma, ta = _pin_terms(a, q, qd, qdd)
        Mb, tb = _pin_terms(b, q, qd, qdd)
        assert rel(Ma, Mb) < 1e-12 and rel(ta, tb) < 1e-12


def test_missing_extra_is_one_field_named_line(monkeypatch: pytest.MonkeyPatch) -> None:
    """Without the wheel (its distribution not found) a library job names robot.name and the extra."""
    from importlib import metadata

    def absent(name: str) -> None:
        raise metadata.PackageNotFoundError(name)

    library.library_urdf.cache_clear()
    monkeypatch.setattr(library.metadata, "distribution", absent)
    doc = {"robot": {"type": "library", "name": "ur5"}, "trajectory": {"type": "harmonic", "joints": [{}] * 6}}
    try:
        with pytest.raises(SpecError) as exc:
            resolve_robot(JobDocument.model_validate(doc).robot, None)
    finally:
        library.library_urdf.cache_clear()
    assert exc.value.field == "robot.name"
    assert "pip install 'dlcc[robots]'" in exc.value.reason and "\n" not in exc.value.reason
