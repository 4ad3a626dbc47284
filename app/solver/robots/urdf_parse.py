"""URDF text checked and reduced to the serial chain the solver models (:mod:`app.solver.robots.urdf`).

Parsed with :mod:`xml.etree` before any dynamics library sees it; anything unsupported is a
:class:`SpecError` naming ``robot.urdf``, ``robot.joints.<i>`` or ``robot.tool``: DOCTYPE or
ENTITY declarations, malformed XML, elements nested deeper than :data:`MAX_DEPTH` or more than
:data:`MAX_ELEMENTS` of them (the dynamics libraries' own parsers recurse), floating or planar
joints, closed chains, several roots, movable joints off the chain to the tool, links moved by a
joint without an inertial, inertia
inertials no rigid body can have (:func:`check_physical_inertia`: negative mass, an inertia
tensor that is not positive semi-definite or breaks the triangle inequality, inertia on a
massless link), non-finite numbers. Lengths in m, angles in rad,
masses in kg, inertias in kg m^2.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

from app.solver.errors import SpecError

MOVABLE = ("revolute", "continuous", "prismatic")
KNOWN = (*MOVABLE, "fixed", "floating", "planar")
INERTIA_ATTRIBUTES = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
MAX_DEPTH = 16  # <robot><link><visual><geometry><mesh/> is 5; xacro-expanded files stay under 10
MAX_ELEMENTS = 10_000  # a 12-joint arm with visuals, collisions and transmissions has a few hundred
FEED_CHARS = 65_536


@dataclass(frozen=True)
class UrdfJoint:
    """A joint as declared: type, parent and child links, and its ``<limit>`` (rad, N m, rad/s)."""

    name: str
    type: str
    parent: str
    child: str
    lower: float | None = None
    upper: float | None = None
    effort: float | None = None
    velocity: float | None = None


@dataclass(frozen=True)
class UrdfChain:
    """The checked structure of a URDF: the root link, the movable joints to the tool (in order)
    and the links along the way."""

    name: str
    root: str
    joints: tuple[UrdfJoint, ...]
    chain_links: tuple[str, ...]  # root .. tool, every link on the path


def _error(reason: str, field: str = "robot.urdf") -> SpecError:
    return SpecError(field, reason)


def _float(el: ET.Element, attr: str, where: str, default: float | None = None) -> float | None:
    v = el.get(attr)
    if v is None:
        return default
    try:
        x = float(v)
    except ValueError:
        raise _error(f"{where}: attribute {attr}={v!r} is not a number") from None
    if not math.isfinite(x):
        raise _error(f"{where}: attribute {attr}={v!r} is not finite")
    return x


def parse_chain(text: str, joints: list[str] | tuple[str, ...], tool: str) -> UrdfChain:
    """Check the URDF text and extract the serial chain from the root link to ``tool``.

    Raises :class:`SpecError` naming ``robot.urdf``, ``robot.joints.<i>`` or ``robot.tool``.
    """
    root_el = _parse_xml(text)
    links = _links(root_el)
    by_name, parent_of = _joints(root_el, links)
    root = _root_link(links, parent_of)
    if tool not in links:
        raise _error(f"no link named '{tool}' in the URDF (links: {', '.join(list(links)[:20])})", "robot.tool")
    path = _path_to(tool, root, parent_of)
    _check_listed_joints(joints, by_name, path, root, tool)
    _check_inertials(links, {by_name[n].child for n in joints})
    ordered = tuple(by_name[n] for n in joints)
    for j in ordered:
        if j.velocity is not None and j.velocity <= 0:
            raise _error(f"joint '{j.name}': limit velocity must be > 0")
        if j.effort is not None and j.effort < 0:
            raise _error(f"joint '{j.name}': limit effort must be >= 0")
    return UrdfChain(root_el.get("name", ""), root, ordered, (root, *[j.child for j in path]))


def count_links(text: str) -> int:
    """How many ``<link>`` elements the URDF text declares (checked like :func:`parse_chain`)."""
    return len(_parse_xml(text).findall("link"))


def _parse_xml(text: str) -> ET.Element:
    """The ``<robot>`` element (no DOCTYPE or ENTITY declarations: no entity expansion; at most
    :data:`MAX_DEPTH` levels and :data:`MAX_ELEMENTS` elements, counted while reading, so a
    hostile document is refused before it is built)."""
    if "<!DOCTYPE" in text or "<!ENTITY" in text:
        raise _error("DOCTYPE and ENTITY declarations are not accepted in URDF text")
    parser = ET.XMLPullParser(events=("start", "end"))
    root_el: ET.Element | None = None
    depth = elements = 0
    try:
        for start in range(0, len(text), FEED_CHARS):
            parser.feed(text[start : start + FEED_CHARS])
            for event, el in parser.read_events():
                if event == "end":
                    depth -= 1
                    continue
                depth += 1
                elements += 1
                root_el = el if root_el is None else root_el
                if depth > MAX_DEPTH:
                    raise _error(f"elements are nested {depth} deep (<{el.tag}>); a URDF needs at most {MAX_DEPTH}")
                if elements > MAX_ELEMENTS:
                    raise _error(f"the URDF has more than {MAX_ELEMENTS} elements; this service reads at most that")
        parser.close()
    except ET.ParseError as exc:
        raise _error(f"not well-formed XML: {exc}") from None
    if root_el is None:
        raise _error("not well-formed XML: no element found")
    if root_el.tag != "robot":
        raise _error(f"the root element is <{root_el.tag}>; a URDF has <robot>")
    return root_el


def _links(root_el: ET.Element) -> dict[str, ET.Element]:
    """Every ``<link>`` by name (named, unique, at least one)."""
    links: dict[str, ET.Element] = {}
    for el in root_el.findall("link"):
        name = el.get("name")
        if not name:
            raise _error("a <link> has no name")
        if name in links:
            raise _error(f"link '{name}' is defined twice")
        links[name] = el
    if not links:
        raise _error("the URDF has no <link>")
    return links


def _joints(root_el: ET.Element, links: dict[str, ET.Element]) -> tuple[dict[str, UrdfJoint], dict[str, UrdfJoint]]:
    """Every ``<joint>`` checked, by name and by child link (one parent joint per link)."""
    by_name: dict[str, UrdfJoint] = {}
    parent_of: dict[str, UrdfJoint] = {}  # child link -> joint
    for el in root_el.findall("joint"):
        j = _joint(el, by_name, parent_of, links)
        by_name[j.name] = j
        parent_of[j.child] = j
    return by_name, parent_of


def _joint(
    el: ET.Element, by_name: dict[str, UrdfJoint], parent_of: dict[str, UrdfJoint], links: dict[str, ET.Element]
) -> UrdfJoint:
    """One ``<joint>``: name, supported type, links that exist (and have no other parent joint),
    limit, axis and origin."""
    name = el.get("name")
    jtype = el.get("type")
    if not name:
        raise _error("a <joint> has no name")
    if name in by_name:
        raise _error(f"joint '{name}' is defined twice")
    if jtype not in KNOWN:
        raise _error(f"joint '{name}' has unknown type {jtype!r}")
    if jtype in ("floating", "planar"):
        raise _error(
            f"joint '{name}' is of type {jtype}: floating-base and planar joints are not supported "
            "(fixed-base serial arms only)"
        )
    p, c = el.find("parent"), el.find("child")
    parent = p.get("link") if p is not None else None
    child = c.get("link") if c is not None else None
    if not parent or not child:
        raise _error(f"joint '{name}' needs <parent link=...> and <child link=...>")
    for lk in (parent, child):
        if lk not in links:
            raise _error(f"joint '{name}' refers to link '{lk}', which is not defined")
    if child in parent_of:
        raise _error(
            f"link '{child}' is the child of joints '{parent_of[child].name}' and '{name}': "
            "closed kinematic chains are not supported"
        )
    where = f"joint '{name}'"
    lower, upper, effort, velocity = _limit(el, jtype, where)
    _check_axis(el, jtype, where)
    _check_origin(el, where)
    return UrdfJoint(name, jtype, parent, child, lower, upper, effort, velocity)


def _limit(el: ET.Element, jtype: str, where: str) -> tuple[float | None, float | None, float | None, float | None]:
    """(lower, upper, effort, velocity) of a joint's ``<limit>``; lower = upper = 0 (the URDF
    default) means no position limit; revolute and prismatic joints must have one."""
    lower = upper = effort = velocity = None
    lim = el.find("limit")
    if lim is not None:
        effort = _float(lim, "effort", where)
        velocity = _float(lim, "velocity", where)
        if jtype != "continuous":
            lower = _float(lim, "lower", where, 0.0)
            upper = _float(lim, "upper", where, 0.0)
            if lower == upper == 0.0:  # URDF default: no position limit given
                lower = upper = None
            elif not lower < upper:
                raise _error(f"{where}: limit lower={lower} must be below upper={upper}")
    elif jtype in ("revolute", "prismatic"):
        raise _error(f"{where} ({jtype}) has no <limit> element (required by URDF)")
    return lower, upper, effort, velocity


def _check_axis(el: ET.Element, jtype: str, where: str) -> None:
    ax = el.find("axis")
    if ax is None or jtype not in MOVABLE:
        return
    try:
        axis = [float(v) for v in (ax.get("xyz") or "1 0 0").split()]
    except ValueError:
        raise _error(f"{where}: axis xyz is not three numbers") from None
    if len(axis) != 3 or not all(math.isfinite(v) for v in axis) or np.linalg.norm(axis) < 1e-9:
        raise _error(f"{where}: axis xyz must be three finite numbers, not all zero")


def _check_origin(el: ET.Element, where: str) -> None:
    o = el.find("origin")
    if o is None:
        return
    for attr in ("xyz", "rpy"):
        val = o.get(attr)
        if val is not None:
            try:
                nums = [float(v) for v in val.split()]
            except ValueError:
                nums = []
            if len(nums) != 3 or not all(math.isfinite(v) for v in nums):
                raise _error(f"{where}: origin {attr} must be three finite numbers")


def _root_link(links: dict[str, ET.Element], parent_of: dict[str, UrdfJoint]) -> str:
    """The one link without a parent joint (one connected tree)."""
    roots = [lk for lk in links if lk not in parent_of]
    if len(roots) != 1:
        what = "no root link (a cycle)" if not roots else f"{len(roots)} root links ({', '.join(roots[:5])})"
        raise _error(f"the URDF has {what}; it must be one connected tree")
    return roots[0]


def _path_to(tool: str, root: str, parent_of: dict[str, UrdfJoint]) -> list[UrdfJoint]:
    """The joints from the root to ``tool`` (walked up from the tool; a cycle never reaches
    the root)."""
    path: list[UrdfJoint] = []
    lk = tool
    seen = {lk}
    while lk != root:
        j = parent_of[lk]
        path.append(j)
        lk = j.parent
        if lk in seen:
            raise _error(f"link '{lk}' is its own ancestor: closed kinematic chains are not supported")
        seen.add(lk)
    path.reverse()
    return path


def _check_listed_joints(
    joints: list[str] | tuple[str, ...], by_name: dict[str, UrdfJoint], path: list[UrdfJoint], root: str, tool: str
) -> None:
    """The listed joints are exactly the movable joints on the path, in chain order, and no
    movable joint of the URDF is off that path (no branched robots)."""
    movable_on_path = [j.name for j in path if j.type in MOVABLE]
    movable_names = [n for n, j in by_name.items() if j.type in MOVABLE]
    if not joints:
        raise _error("list the movable joints, base to tool", "robot.joints")
    if len(set(joints)) != len(joints):
        raise _error("a joint is listed twice", "robot.joints")
    for i, name in enumerate(joints):
        field = f"robot.joints.{i}"
        if name not in by_name:
            movable = ", ".join(movable_names[:20])
            raise _error(f"no joint named '{name}' in the URDF (movable joints: {movable})", field)
        if by_name[name].type not in MOVABLE:
            raise _error(f"joint '{name}' is {by_name[name].type}, not movable", field)
        if name not in movable_on_path:
            raise _error(
                f"joint '{name}' is not on the chain from '{root}' to the tool link '{tool}' "
                "(only serial chains to the tool are supported)",
                field,
            )
    for name in movable_on_path:
        if name not in joints:
            raise _error(
                f"the chain from '{root}' to '{tool}' passes through movable joint '{name}', which is not listed",
                "robot.joints",
            )
    if list(joints) != movable_on_path:
        raise _error(f"list the joints in chain order, base to tool: {movable_on_path}", "robot.joints")
    for name in movable_names:
        if name not in joints:
            raise _error(
                f"movable joint '{name}' is not on the chain to the tool: branched robots are not supported "
                "(make it fixed or remove it)"
            )


def _check_inertials(links: dict[str, ET.Element], moved: set[str]) -> None:
    """Every link moved through a movable joint has an inertial; every inertial is valid."""
    for name in moved:
        _check_inertial(links[name], name, required=True)
    for name, el in links.items():
        if el.find("inertial") is not None:
            _check_inertial(el, name, required=False)


def _check_inertial(el: ET.Element, name: str, required: bool) -> None:
    """Mass, inertia tensor and the inertial's ``<origin>`` (three finite numbers each for xyz and
    rpy). (An ``<axis/>`` without ``xyz`` is the URDF default (1, 0, 0), see :func:`_check_axis`.)"""
    inertial = el.find("inertial")
    where = f"link '{name}'"
    if inertial is None:
        if required:
            raise _error(f"{where} moves with a joint but has no <inertial> (mass and inertia)")
        return
    _check_origin(inertial, f"{where} <inertial>")
    mass_el, inertia_el = inertial.find("mass"), inertial.find("inertia")
    if mass_el is None or mass_el.get("value") is None:
        raise _error(f"{where}: <inertial> needs <mass value=...>")
    if inertia_el is None:
        raise _error(f"{where}: <inertial> needs <inertia ixx= ... izz=...>")
    mass = _float(mass_el, "value", where)
    if mass < 0:
        raise _error(f"{where}: mass must be >= 0")
    vals = {}
    for attr in INERTIA_ATTRIBUTES:
        v = _float(inertia_el, attr, where)
        if v is None:
            raise _error(f"{where}: <inertia> needs attribute {attr}")
        vals[attr] = v
    check_physical_inertia(name, mass, inertia_matrix(vals))


# Relative slack of the physical checks: URDF numbers are printed with a few digits, so a thin rod
# (Izz = 0, Ixx = Iyy) may miss the triangle inequality by a rounding error.
PHYSICAL_RTOL = 1e-6


def check_physical_inertia(name: str, mass: float, inertia: np.ndarray) -> None:
    """Refuse an inertial no rigid body can have, naming the link (``robot.urdf``).

    ``mass`` (kg) >= 0 and finite; ``inertia`` (kg m^2, about the centre of mass) finite,
    symmetric, positive semi-definite, and its principal moments ``I1, I2, I3`` satisfy the
    triangle inequality ``Ia <= Ib + Ic`` (each moment is an integral of ``r^2`` less one squared
    coordinate, so no moment exceeds the sum of the other two). A massless link must have zero
    inertia; a link with mass and zero inertia is a point mass (valid). Checks are relative to
    the largest principal moment, with slack :data:`PHYSICAL_RTOL` for printed round-off.
    """
    where = f"link '{name}'"
    if not math.isfinite(mass) or mass < 0:
        raise _error(f"{where}: mass must be a finite number >= 0 (got {mass})")
    inertia = np.asarray(inertia, dtype=float)
    if not np.all(np.isfinite(inertia)):
        raise _error(f"{where}: the inertia tensor has a non-finite entry")
    scale = float(np.abs(inertia).max())
    if not np.allclose(inertia, inertia.T, rtol=0.0, atol=PHYSICAL_RTOL * scale):
        raise _error(f"{where}: the inertia tensor is not symmetric")
    moments = np.linalg.eigvalsh(0.5 * (inertia + inertia.T))
    slack = PHYSICAL_RTOL * max(scale, 1e-300)
    if moments[0] < -slack:
        raise _error(
            f"{where}: the inertia tensor is not positive semi-definite (principal moments "
            f"{_moments(moments)} kg m^2)"
        )
    if moments[2] > moments[0] + moments[1] + slack:
        raise _error(
            f"{where}: principal moments {_moments(moments)} kg m^2 break the triangle inequality "
            f"(the largest, {moments[2]:.6g}, exceeds the sum of the other two): no rigid body has this inertia"
        )
    if mass == 0 and scale > 0:
        raise _error(f"{where}: mass 0 with a non-zero inertia tensor: a massless body has no inertia")


def _moments(m: np.ndarray) -> str:
    return "(" + ", ".join(f"{x:.6g}" for x in m) + ")"


def massless_links(text: str, links: tuple[str, ...] | list[str]) -> list[str]:
    """The links among ``links`` whose ``<inertial>`` has mass 0 (and, once checked, zero
    inertia): accepted, but worth a note in the result (a frame, not a body)."""
    root = ET.fromstring(text)
    out = []
    for el in root.findall("link"):
        if el.get("name") not in links:
            continue
        m = el.find("inertial/mass")
        if m is not None and m.get("value") is not None and float(m.get("value")) == 0.0:
            out.append(el.get("name"))
    return out


def inertia_matrix(v: dict[str, float]) -> np.ndarray:
    """The symmetric 3x3 tensor (kg m^2) of the six ``<inertia>`` attributes."""
    return np.array([[v["ixx"], v["ixy"], v["ixz"]], [v["ixy"], v["iyy"], v["iyz"]], [v["ixz"], v["iyz"], v["izz"]]])


def scale_inertials(text: str, factor: float) -> str:
    """The URDF text with every link mass and inertia multiplied by ``factor``."""
    root = ET.fromstring(text)
    for inertial in root.iter("inertial"):
        m = inertial.find("mass")
        if m is not None and m.get("value") is not None:
            m.set("value", repr(float(m.get("value")) * factor))
        i = inertial.find("inertia")
        if i is not None:
            for attr in INERTIA_ATTRIBUTES:
                if i.get(attr) is not None:
                    i.set(attr, repr(float(i.get(attr)) * factor))
    return ET.tostring(root, encoding="unicode")
