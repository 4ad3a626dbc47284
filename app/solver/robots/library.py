"""Robot arms by name from the ``example-robot-data`` wheel (optional extra ``dlcc[robots]``).

The wheel is a data package (no Python module): its URDFs live under
``cmeel.prefix/share/example-robot-data/robots/<package>/...`` in site-packages, found through
the distribution's own file list (:func:`robots_dir`); ``package://`` URIs in them resolve to
files of the wheel (:func:`resolve_package_uri`).

A library arm becomes the ``urdf`` robot (:mod:`app.solver.robots.urdf`) on a reduced URDF text
(:func:`reduce_urdf`): links keep only their ``<inertial>`` (visuals, collisions and meshes are
never needed), joints their origin, axis and limit; ``<transmission>``, ``<gazebo>`` and the
like are dropped. The model is the chain from the root link to the tool link, plus everything
rigidly carried by a link before the tool: movable joints off the chain (grippers, jaws) are
frozen as fixed joints at ``q = 0`` (clipped into their limits) and carried as mass; every link
beyond the tool link (a hand or fingers past the chosen tool) is removed. Units as in URDF: m,
rad, kg, kg m^2.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import lru_cache
from importlib import metadata
from pathlib import Path

import numpy as np

from app.solver.errors import SpecError

DISTRIBUTION = "example-robot-data"
EXTRA = "robots"
_ROBOTS = "cmeel.prefix/share/example-robot-data/robots"
MOVABLE = ("revolute", "continuous", "prismatic")


@dataclass(frozen=True)
class LibraryArm:
    """One arm of the table: the URDF file (relative to :func:`robots_dir`), its default tool
    link and the movable joints from the root to that link, base to tool."""

    name: str
    title: str
    file: str
    tool_link: str
    joints: tuple[str, ...]


_UR_JOINTS = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)

ARMS: dict[str, LibraryArm] = {
    a.name: a
    for a in (
        LibraryArm("ur3", "Universal Robots UR3", "ur_description/urdf/ur3_robot.urdf", "tool0", _UR_JOINTS),
        LibraryArm("ur5", "Universal Robots UR5", "ur_description/urdf/ur5_robot.urdf", "tool0", _UR_JOINTS),
        LibraryArm("ur10", "Universal Robots UR10", "ur_description/urdf/ur10_robot.urdf", "tool0", _UR_JOINTS),
        LibraryArm(
            "panda",
            "Franka Emika Panda (with hand, fingers removed)",
            "panda_description/urdf/panda.urdf",
            "panda_hand",
            tuple(f"panda_joint{i}" for i in range(1, 8)),
        ),
        LibraryArm(
            "kinova",
            "Kinova Jaco 2 (j2s6s200, fingers carried as mass)",
            "kinova_description/robots/kinova.urdf",
            "j2s6s200_end_effector",
            tuple(f"j2s6s200_joint_{i}" for i in range(1, 7)),
        ),
        LibraryArm(
            "xarm7",
            "UFactory xArm 7",
            "xarm_description/urdf/xarm7.urdf",
            "link_eef",
            tuple(f"joint{i}" for i in range(1, 8)),
        ),
        LibraryArm(
            "z1",
            "Unitree Z1 (flange, no gripper)",
            "z1_description/urdf/z1.urdf",
            "link06",
            tuple(f"joint{i}" for i in range(1, 7)),
        ),
        LibraryArm(
            "so101",
            "SO-ARM101 (jaw frozen closed, carried as mass)",
            "so_arm_description/urdf/so101.urdf",
            "gripper_frame_link",
            ("shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll"),
        ),
    )
}


def robots_dir() -> Path:
    """The ``robots`` directory of the installed example-robot-data wheel.

    Raises :class:`SpecError` on ``robot.name`` naming the extra when it is not installed."""
    try:
        dist = metadata.distribution(DISTRIBUTION)
    except metadata.PackageNotFoundError:
        raise SpecError(
            "robot.name", f"robots by name need the optional extra: pip install 'dlcc[{EXTRA}]' ({DISTRIBUTION})"
        ) from None
    path = Path(str(dist.locate_file(_ROBOTS)))
    if not path.is_dir():
        raise SpecError("robot.name", f"{DISTRIBUTION} is installed but has no {_ROBOTS}: reinstall dlcc[{EXTRA}]")
    return path


def resolve_package_uri(uri: str) -> Path:
    """``package://<package>/<path>`` -> the file inside the wheel: ``example-robot-data`` is the
    wheel's share directory, any other package one of its ``robots/<package>`` directories
    (other URIs: a plain path)."""
    if not uri.startswith("package://"):
        return Path(uri)
    package, _, rest = uri[len("package://") :].partition("/")
    if package == DISTRIBUTION:
        return robots_dir().parent / rest
    return robots_dir() / package / rest


def arm(name: str) -> LibraryArm:
    """The table entry of ``name``; :class:`SpecError` on ``robot.name`` listing the choices."""
    if name not in ARMS:
        raise SpecError("robot.name", f"no library robot named '{name}' (available: {', '.join(ARMS)})")
    return ARMS[name]


@lru_cache(maxsize=32)
def library_urdf(name: str, tool_link: str | None = None) -> tuple[str, tuple[str, ...], str]:
    """(reduced URDF text, movable joints root -> tool, tool link) of a library arm."""
    entry = arm(name)
    tool = tool_link or entry.tool_link
    text = (robots_dir() / entry.file).read_text()
    reduced, joints = reduce_urdf(text, tool)
    return reduced, joints, tool


def reduce_urdf(text: str, tool: str) -> tuple[str, tuple[str, ...]]:
    """The URDF reduced to the arm carrying ``tool`` (see the module docstring) and the movable
    joints from the root to ``tool``. Raises :class:`SpecError` on ``robot.tool_link``."""
    root = ET.fromstring(text)
    links = {el.get("name"): el for el in root.findall("link")}
    joints = root.findall("joint")
    parent_of = {j.find("child").get("link"): j for j in joints}
    if tool not in links:
        raise SpecError("robot.tool_link", f"no link named '{tool}' in this robot (links: {', '.join(links)})")
    path, lk = [], tool
    while lk in parent_of:
        path.append(parent_of[lk])
        lk = parent_of[lk].find("parent").get("link")
    path.reverse()
    beyond = _descendants(tool, joints)
    out = ET.Element("robot", {"name": root.get("name", "robot")})
    for name, el in links.items():
        if name not in beyond:
            out.append(_bare_link(el))
    on_path = {id(j) for j in path}
    for j in joints:
        if j.find("child").get("link") not in beyond:
            out.append(_bare_joint(j, movable=id(j) in on_path and j.get("type") in MOVABLE))
    chain = tuple(j.get("name") for j in path if j.get("type") in MOVABLE)
    return ET.tostring(out, encoding="unicode"), chain


def _descendants(link: str, joints: list[ET.Element]) -> set[str]:
    children: dict[str, list[str]] = {}
    for j in joints:
        children.setdefault(j.find("parent").get("link"), []).append(j.find("child").get("link"))
    out, stack = set(), list(children.get(link, []))
    while stack:
        c = stack.pop()
        out.add(c)
        stack.extend(children.get(c, []))
    return out


def _bare_link(el: ET.Element) -> ET.Element:
    link = ET.Element("link", {"name": el.get("name")})
    inertial = el.find("inertial")
    if inertial is not None:
        link.append(inertial)
    return link


def _bare_joint(el: ET.Element, movable: bool) -> ET.Element:
    """The joint with origin, parent, child (and axis and limit if it stays movable); a movable
    joint off the chain becomes fixed at q = 0 clipped into its limits."""
    out = ET.Element("joint", {"name": el.get("name"), "type": el.get("type") if movable else "fixed"})
    for tag in ("parent", "child"):
        out.append(ET.Element(tag, {"link": el.find(tag).get("link")}))
    T = _origin(el)
    if movable:
        for tag in ("axis", "limit"):
            if el.find(tag) is not None:
                out.append(ET.Element(tag, dict(el.find(tag).attrib)))
    elif el.get("type") in MOVABLE:
        T = T @ _motion(el)
    out.append(_origin_element(T))
    return out


def _origin(el: ET.Element) -> np.ndarray:
    """The joint's ``<origin>`` as a 4x4 transform (URDF: R = Rz(yaw) Ry(pitch) Rx(roll))."""
    T = np.eye(4)
    o = el.find("origin")
    if o is not None:
        r, p, y = (float(v) for v in (o.get("rpy") or "0 0 0").split())
        T[:3, :3] = _rot([0, 0, 1], y) @ _rot([0, 1, 0], p) @ _rot([1, 0, 0], r)
        T[:3, 3] = [float(v) for v in (o.get("xyz") or "0 0 0").split()]
    return T


def _rot(axis: list[float] | np.ndarray, angle: float) -> np.ndarray:
    """Rotation by ``angle`` (rad) about the unit ``axis`` (Rodrigues)."""
    a = np.asarray(axis, dtype=float)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def _motion(el: ET.Element) -> np.ndarray:
    """The joint's own motion at its frozen position q0 = 0 clipped into [lower, upper]."""
    lim = el.find("limit")
    q0 = 0.0
    if lim is not None and el.get("type") != "continuous":
        lo, hi = float(lim.get("lower", 0)), float(lim.get("upper", 0))
        if lo < hi:
            q0 = min(max(0.0, lo), hi)
    ax = el.find("axis")
    axis = np.array([float(v) for v in (ax.get("xyz") if ax is not None else "1 0 0").split()])
    axis = axis / np.linalg.norm(axis)
    M = np.eye(4)
    if el.get("type") == "prismatic":
        M[:3, 3] = q0 * axis
    else:
        M[:3, :3] = _rot(axis, q0)
    return M


def _origin_element(T: np.ndarray) -> ET.Element:
    """``<origin xyz rpy>`` of a transform, R = Rz(yaw) Ry(pitch) Rx(roll), at full precision."""
    R = T[:3, :3]
    pitch = math.asin(max(-1.0, min(1.0, -R[2, 0])))
    if abs(math.cos(pitch)) > 1e-12:
        roll, yaw = math.atan2(R[2, 1], R[2, 2]), math.atan2(R[1, 0], R[0, 0])
    else:  # gimbal lock: put everything in yaw
        roll, yaw = 0.0, math.atan2(-R[0, 1], R[1, 1])
    xyz = " ".join(repr(float(v)) for v in T[:3, 3])
    return ET.Element("origin", {"xyz": xyz, "rpy": f"{roll!r} {pitch!r} {yaw!r}"})
