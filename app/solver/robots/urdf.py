"""Serial arms described by a URDF: the model interface of :class:`app.solver.robots.arms.PlanarArm`
for any fixed-base serial chain, dynamics from adam-robotics' CasADi backend.

Conventions:

* ``q`` are the listed joints, base to tool (rad for revolute/continuous, m for prismatic);
  every other joint of the URDF must be fixed (branches of fixed links are carried as mass).
* ``gravity`` is the gravity acceleration vector (m/s^2) in the URDF root frame, e.g.
  ``(0, 0, -9.81)``.
* The tool point is the tool link's origin plus an optional offset ``payload_offset`` given in
  the tool link's frame (m). The payload ``m_p`` (kg) is a rigid body fixed to the tool link
  (:class:`app.solver.robots.arms.PayloadBody`, ``payload``): its centre of mass at ``com`` (m, tool
  link axes) from the tool point, its inertia about that centre ``m_p I`` with ``I`` the per-kg
  inertia in the tool link's axes; default a point mass at the tool point. With ``p(q)`` the
  centre of mass, ``Jv = dp/dq``, ``Jw`` the tool link's angular-velocity Jacobian (root frame),
  ``w = Jw qd`` and ``I_w = R I R'`` (``R`` the tool link's orientation): ``D += m_p (Jv'Jv +
  Jw' I_w Jw)``, ``C += m_p (Jv' (dJv/dt) qd + Jw' (I_w (dJw/dt) qd + w x I_w w))``,
  ``G += -m_p Jv' g``: affine in ``m_p`` (the rnea backend adds the same body to the last body's
  Newton-Euler balance).
* ``armature`` (kg m^2, at the joint) is the reflected rotor inertia ``gear_ratio^2 x
  rotor_inertia`` per joint, added to the diagonal of ``D``.
* ``friction`` (:class:`app.solver.robots.arms.JointFriction`, from the actuators) is the joint
  friction ``F(qd) = b qd + fc tanh(qd / w)`` (N m), opposing the motion.

``D(q) qdd + C(q, qd) + G(q) + F(qd) = tau`` as for the planar model. The URDF is parsed and checked by
:mod:`app.solver.robots.urdf_parse` (clear :class:`SpecError` for anything unsupported) before adam sees it.
"""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from functools import cached_property, lru_cache
from typing import Any

import casadi as ca
import numpy as np

from app.solver.errors import SpecError
from app.solver.robots.arms import ArmFunctions, JointFriction, JointLimits, PayloadBody, function_table
from app.solver.robots.urdf_parse import (
    INERTIA_ATTRIBUTES,
    UrdfChain,
    UrdfJoint,
    inertia_matrix,
    parse_chain,
    scale_inertials,
)

__all__ = ["UrdfArm", "UrdfChain", "UrdfJoint", "parse_chain", "rigid_bodies", "rnea", "scale_inertials", "urdf_arm"]


@dataclass(frozen=True)
class UrdfArm(ArmFunctions):
    """A fixed-base serial arm from URDF text (see module docstring for conventions)."""

    urdf: str
    joint_names: tuple[str, ...]
    tool: str
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)
    payload_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    armature: tuple[float, ...] = ()
    limits: tuple[JointLimits, ...] = field(default=())
    mass_factor: float = 1.0
    backend: str = "rnea"
    friction: JointFriction = field(default=JointFriction())
    payload: PayloadBody = field(default=PayloadBody())
    chain: UrdfChain = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        chain = parse_chain(self.urdf, self.joint_names, self.tool)
        object.__setattr__(self, "chain", chain)
        if self.backend not in ("rnea", "adam"):
            raise ValueError(self.backend)
        for i, j in enumerate(chain.joints):
            if j.type == "prismatic":
                raise SpecError(
                    f"robot.joints.{i}", f"joint '{j.name}' is prismatic: only revolute joints are supported"
                )
        if self.armature and len(self.armature) != len(self.joint_names):
            raise SpecError("robot.armature", f"{len(self.armature)} entries; expected {len(self.joint_names)}")
        try:
            self.friction.check(len(self.joint_names))
        except ValueError as exc:
            raise SpecError("actuators", str(exc)) from None

    @property
    def dof(self) -> int:
        return len(self.joint_names)

    @property
    def links(self) -> tuple[str, ...]:
        """Names of the links on the chain, root to tool (not the planar ``Link`` records)."""
        return self.chain.chain_links

    def urdf_limits(self) -> tuple[JointLimits, ...]:
        out = []
        for j in self.chain.joints:
            pos = (j.lower, j.upper) if j.lower is not None and j.upper is not None else None
            out.append(JointLimits(position=pos, velocity=j.velocity))
        return tuple(out)

    def scaled(self, mass_factor: float = 1.0) -> UrdfArm:
        """Every link mass and inertia x ``mass_factor`` (armature and friction are the motor's and
        the joint's, the payload body is per kg: unchanged)."""
        return urdf_arm(
            self.urdf,
            self.joint_names,
            self.tool,
            self.gravity,
            self.payload_offset,
            self.armature,
            self.mass_factor * mass_factor,
            self.backend,
            self.friction,
            self.payload,
        )

    # ------------------------------------------------------------------ symbolic core
    @cached_property
    def _kindyn(self) -> Any:  # adam.casadi.KinDynComputations (imported lazily)
        try:
            from adam.casadi import KinDynComputations
        except ImportError as exc:  # pragma: no cover - dependency missing
            raise SpecError("robot.type", f"URDF robots need adam-robotics[casadi] ({exc})") from None
        text = self.urdf if self.mass_factor == 1.0 else scale_inertials(self.urdf, self.mass_factor)
        text = re.sub(r"<axis\s*/>", '<axis xyz="1 0 0"/>', text)  # the URDF default, spelled out for adam
        g = np.array([*map(float, self.gravity), 0.0, 0.0, 0.0])
        return KinDynComputations(text, list(self.joint_names), gravity=g)

    @cached_property
    def _functions(self) -> dict[str, ca.Function]:
        n = self.dof
        q = ca.SX.sym("q", n)
        qd = ca.SX.sym("qd", n)
        mp = ca.SX.sym("m_p")
        a = ca.SX.sym("qdd", n)
        tau = ca.SX.sym("tau", n)
        H = ca.SX.eye(4)
        if self.backend == "adam":
            D, C, G, Ht = self._adam_terms(q, qd, mp)
            ID = D @ a + C + G
            h = C + G
        else:
            bodies, T_tool = rigid_bodies(self.urdf, self.chain, self.tool, self.mass_factor)
            com = np.asarray(self.payload_offset, dtype=float) + np.asarray(self.payload.com, dtype=float)
            point = T_tool[:3, :3] @ com + T_tool[:3, 3]
            Rt = T_tool[:3, :3]
            Ib = _clean(Rt @ self.payload.inertia_matrix @ Rt.T) if any(self.payload.inertia) else None
            arm_ = self.armature
            zero = ca.SX.zeros(n)
            ID = rnea(bodies, arm_, self.gravity, point, q, qd, a, mp, Ib)
            h = rnea(bodies, arm_, self.gravity, point, q, qd, zero, mp, Ib)
            G = rnea(bodies, arm_, self.gravity, point, q, zero, zero, mp, Ib)
            C = rnea(bodies, arm_, (0.0, 0.0, 0.0), point, q, qd, zero, mp, Ib)
            D = ca.jacobian(rnea(bodies, arm_, (0.0, 0.0, 0.0), point, q, zero, a, mp, Ib), a)
            D = 0.5 * (D + D.T)
            Ht = ca.SX.eye(4)
            for i, b in enumerate(bodies):
                Rq = _skew_rot(b.axis, q[i])
                Ht = Ht @ ca.DM(b.T) @ ca.vertcat(ca.horzcat(Rq, ca.DM.zeros(3, 1)), ca.DM([[0, 0, 0, 1]]))
            Ht = Ht @ ca.DM(T_tool)
        tool = Ht[:3, 3] + Ht[:3, :3] @ ca.DM(self.payload_offset)
        J = ca.jacobian(tool, q)
        F = self.friction.torque(qd)
        if F is not None:
            ID, h = ID + F, h + F
        qdd = ca.solve(D, tau - h)
        pts = [ca.DM.zeros(3)]
        if self.backend == "adam":
            for lk in self.chain.chain_links[1:]:
                pts.append(self._kindyn.forward_kinematics_fun(lk)(H, q)[:3, 3])
        else:
            T = ca.SX.eye(4)
            for i, b in enumerate(bodies):
                T = T @ ca.DM(b.T)
                pts.append(T[:3, 3])
                Rq = _skew_rot(b.axis, q[i])
                T = T @ ca.vertcat(ca.horzcat(Rq, ca.DM.zeros(3, 1)), ca.DM([[0, 0, 0, 1]]))
            pts.append((T @ ca.DM(T_tool))[:3, 3])
        pts.append(tool)
        table = function_table(q, qd, a, tau, mp, D=D, C=C, G=G, ID=ID, qdd=qdd, tool=tool, J=J, F=F)
        table["tool_pose"] = ca.Function("tool_pose", [q], [Ht], ["q"], ["H"])
        table["points"] = ca.Function("points", [q], [ca.horzcat(*pts).T], ["q"], ["points"])
        return table

    def _adam_terms(self, q: ca.SX, qd: ca.SX, mp: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
        """D, C, G and the tool pose from adam (CRBA and RNEA of its floating-base model with the
        base fixed at the identity; joint blocks), plus the payload body's and armature terms."""
        kd = self._kindyn
        H = ca.SX.eye(4)
        zero6 = ca.SX.zeros(6)
        M = kd.mass_matrix_fun()(H, q)[6:, 6:]
        M = 0.5 * (M + M.T)
        if self.armature:
            M = M + ca.diag(ca.DM(self.armature))
        Cb = kd.coriolis_term_fun()(H, q, zero6, qd)[6:]
        Gb = kd.gravity_term_fun()(H, q)[6:]
        Ht = kd.forward_kinematics_fun(self.tool)(H, q)
        com = np.asarray(self.payload_offset, dtype=float) + np.asarray(self.payload.com, dtype=float)
        point = Ht[:3, 3] + Ht[:3, :3] @ ca.DM(com)
        J = ca.jacobian(point, q)
        Jdqd = ca.jacobian(J @ qd, q) @ qd
        g = ca.DM(self.gravity)
        D, C, G = M + mp * (J.T @ J), Cb + mp * (J.T @ Jdqd), Gb - mp * (J.T @ g)
        if any(self.payload.inertia):  # the body's rotation with the tool link
            R = Ht[:3, :3]
            Rdot = ca.reshape(ca.jacobian(ca.vec(R), q) @ qd, 3, 3)
            W = Rdot @ R.T  # skew(w), w the tool link's angular velocity (root frame)
            w = ca.vertcat(W[2, 1], W[0, 2], W[1, 0])
            Jw = ca.jacobian(w, qd)
            Iw = R @ ca.DM(self.payload.inertia_matrix) @ R.T
            Jwdqd = ca.jacobian(Jw @ qd, q) @ qd
            D = D + mp * (Jw.T @ Iw @ Jw)
            C = C + mp * (Jw.T @ (Iw @ Jwdqd + ca.cross(w, Iw @ w)))
        return D, C, G, Ht

    # ------------------------------------------------------------------ public API
    # mass_matrix (incl. armature), coriolis, gravity_torque, tool_position ((3,) payload point in
    # the root frame), tool_jacobian, forward/inverse_dynamics: see ArmFunctions
    @property
    def tool_pose(self) -> ca.Function:
        """H(q) -> 4x4 homogeneous transform of the tool link (root frame)."""
        return self._functions["tool_pose"]

    def link_points(self, q: np.ndarray) -> np.ndarray:
        """Base, every link origin on the chain and the payload point, shape (k, 3) (m)."""
        pts = np.asarray(self._functions["points"](np.asarray(q, dtype=float)))
        keep = [0] + [i for i in range(1, len(pts)) if np.linalg.norm(pts[i] - pts[i - 1]) > 1e-12]
        return pts[keep]

    @property
    def reach(self) -> float:
        """Upper bound on the distance of the payload point from the base (m)."""
        pts = np.asarray(self._functions["points"](np.zeros(self.dof)))
        return float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))


@lru_cache(maxsize=16)
def urdf_arm(
    urdf: str,
    joints: tuple[str, ...],
    tool: str,
    gravity: tuple[float, float, float],
    payload_offset: tuple[float, float, float] = (0.0, 0.0, 0.0),
    armature: tuple[float, ...] = (),
    mass_factor: float = 1.0,
    backend: str = "rnea",
    friction: JointFriction = JointFriction(),
    payload: PayloadBody = PayloadBody(),
) -> UrdfArm:
    """A (cached) :class:`UrdfArm` with its joint limits read from the URDF, the joint
    ``friction`` (none by default) and the ``payload`` body (per kg; default a point mass at the
    tool point). Cached because the pipeline rebuilds the model from the robot
    document for every verification run and the symbolic build of a 6-DOF arm takes about a second."""
    arm = UrdfArm(urdf, joints, tool, tuple(map(float, gravity)), tuple(map(float, payload_offset)), armature)
    return UrdfArm(
        urdf,
        joints,
        tool,
        arm.gravity,
        arm.payload_offset,
        armature,
        arm.urdf_limits(),
        float(mass_factor),
        backend,
        friction,
        payload,
    )


# ----------------------------------------------------------------------------- compact RNEA
def _rpy(rpy: list[float]) -> np.ndarray:
    """Rotation matrix of URDF roll-pitch-yaw angles (rad): R = Rz(y) Ry(p) Rx(r)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def _origin(el: ET.Element | None) -> np.ndarray:
    T = np.eye(4)
    o = el.find("origin") if el is not None else None
    if o is not None:
        T[:3, :3] = _rpy([float(v) for v in (o.get("rpy") or "0 0 0").split()])
        T[:3, 3] = [float(v) for v in (o.get("xyz") or "0 0 0").split()]
    return T


def _clean(M: np.ndarray) -> np.ndarray:
    """Round-off zeros to exact zeros so CasADi drops the terms (cos(pi/2) = 6e-17)."""
    M = np.array(M, dtype=float)
    M[np.abs(M) < 1e-14] = 0.0
    return M


@dataclass(frozen=True)
class _Body:
    T: np.ndarray  # 4x4 joint frame in the previous body's frame (fixed part)
    axis: np.ndarray  # unit axis in the joint frame
    mass: float
    com: np.ndarray  # in the body (joint) frame
    inertia: np.ndarray  # about the com, body frame


def rigid_bodies(text: str, chain: UrdfChain, tool: str, mass_factor: float = 1.0) -> tuple[list[_Body], np.ndarray]:
    """The chain as moving rigid bodies: links attached through fixed joints (also branches)
    merged into the body of the closest movable joint above them. Returns the bodies and the
    tool link frame in the last body's frame."""
    root = ET.fromstring(text)
    joints = {el.get("name"): el for el in root.findall("joint")}
    links = {el.get("name"): el for el in root.findall("link")}
    children: dict[str, list[ET.Element]] = {}
    for el in root.findall("joint"):
        children.setdefault(el.find("parent").get("link"), []).append(el)
    movable = {j.name for j in chain.joints}
    bodies = []
    T_prev = np.eye(4)  # frame of the current body's joint in the previous body's frame
    # fixed transform from the previous movable joint frame to each chain link frame
    T_acc = np.eye(4)
    tool_T = None
    chain_names = list(chain.chain_links)
    parent_joint = {el.find("child").get("link"): el for el in joints.values()}
    for lk in chain_names[1:]:
        jel = parent_joint[lk]
        T_acc = T_acc @ _origin(jel)
        if jel.get("name") in movable:
            T_prev = T_acc
            ax = jel.find("axis")
            xyz = (ax.get("xyz") if ax is not None else None) or "1 0 0"  # <axis/>: the URDF default
            axis = np.array([float(v) for v in xyz.split()])
            axis = axis / np.linalg.norm(axis)
            bodies.append({"T": T_prev, "axis": axis, "links": []})
            T_acc = np.eye(4)
        if bodies:
            bodies[-1]["links"].append((lk, T_acc.copy()))
        if lk == tool:
            tool_T = T_acc.copy()
    # off-chain links rigidly attached (fixed joints) to chain links: merge into that body
    on_chain = set(chain_names)
    for b in bodies:
        stack = list(b["links"])
        while stack:
            lk, T = stack.pop()
            for jel in children.get(lk, []):
                c = jel.find("child").get("link")
                if c in on_chain or jel.get("type") != "fixed":
                    continue
                item = (c, T @ _origin(jel))
                b["links"].append(item)
                stack.append(item)
    out = []
    for b in bodies:
        m_tot, first = 0.0, np.zeros(3)
        parts = []
        for lk, T in b["links"]:
            inertial = links[lk].find("inertial")
            if inertial is None:
                continue
            To = T @ _origin(inertial)
            m = float(inertial.find("mass").get("value")) * mass_factor
            ie = inertial.find("inertia")
            Ic = inertia_matrix({a: float(ie.get(a)) * mass_factor for a in INERTIA_ATTRIBUTES})
            R = To[:3, :3]
            parts.append((m, To[:3, 3], R @ Ic @ R.T))
            m_tot += m
            first += m * To[:3, 3]
        com = first / m_tot if m_tot > 0 else np.zeros(3)
        inertia = np.zeros((3, 3))
        for m, c, Ic in parts:
            d = c - com
            inertia += Ic + m * (np.dot(d, d) * np.eye(3) - np.outer(d, d))
        out.append(_Body(_clean(b["T"]), _clean(b["axis"]), m_tot, _clean(com), _clean(inertia)))
    return out, _clean(tool_T)


def _skew_rot(axis: np.ndarray, q: ca.SX) -> ca.SX:
    """Rotation about a unit axis by q (Rodrigues); exact zeros for coordinate axes."""
    c, s = ca.cos(q), ca.sin(q)
    x, y, z = (float(v) for v in axis)
    return ca.vertcat(
        ca.horzcat(c + x * x * (1 - c), x * y * (1 - c) - z * s, x * z * (1 - c) + y * s),
        ca.horzcat(y * x * (1 - c) + z * s, c + y * y * (1 - c), y * z * (1 - c) - x * s),
        ca.horzcat(z * x * (1 - c) - y * s, z * y * (1 - c) + x * s, c + z * z * (1 - c)),
    )


def rnea(
    bodies: list[_Body],
    armature: tuple[float, ...],
    gravity: tuple[float, float, float],
    payload_point: np.ndarray,
    q: ca.SX,
    qd: ca.SX,
    qdd: ca.SX,
    mp: ca.SX,
    payload_inertia: np.ndarray | None = None,
) -> ca.SX:
    """Recursive Newton-Euler for revolute joints in body frames: tau for (q, qd, qdd) with the
    payload body ``mp`` (kg): its centre of mass at ``payload_point`` (m, last body frame) and its
    inertia about it ``mp payload_inertia`` (per kg, m^2, last body frame axes; ``None``: a
    point mass). Gravity as a base acceleration."""
    n = len(bodies)
    w = ca.SX.zeros(3)
    dw = ca.SX.zeros(3)
    acc = -ca.DM(gravity)
    frames = []
    for i, b in enumerate(bodies):
        R = ca.DM(b.T[:3, :3]) @ _skew_rot(b.axis, q[i])  # body i in body i-1
        p = ca.DM(b.T[:3, 3])
        Rt = R.T
        acc = Rt @ (acc + ca.cross(dw, p) + ca.cross(w, ca.cross(w, p)))
        a = ca.DM(b.axis)
        w_in = Rt @ w
        w = w_in + a * qd[i]
        dw = Rt @ dw + a * qdd[i] + ca.cross(w_in, a * qd[i])
        frames.append((R, p, w, dw, acc))
    f_next = ca.SX.zeros(3)
    n_next = ca.SX.zeros(3)
    tau = [None] * n
    for i in range(n - 1, -1, -1):
        b = bodies[i]
        R, p, w, dw, acc = frames[i]
        c = ca.DM(b.com)
        Ic = ca.DM(b.inertia)
        F = b.mass * (acc + ca.cross(dw, c) + ca.cross(w, ca.cross(w, c)))
        N = Ic @ dw + ca.cross(w, Ic @ w)
        f = F
        nm = N + ca.cross(c, F)
        if i == n - 1:
            r = ca.DM(payload_point)
            Fp = mp * (acc + ca.cross(dw, r) + ca.cross(w, ca.cross(w, r)))
            f = f + Fp
            nm = nm + ca.cross(r, Fp)
            if payload_inertia is not None:
                Ip = ca.DM(payload_inertia)
                nm = nm + mp * (Ip @ dw + ca.cross(w, Ip @ w))
        if i < n - 1:
            R1, p1 = frames[i + 1][0], frames[i + 1][1]
            fc = R1 @ f_next
            f = f + fc
            nm = nm + R1 @ n_next + ca.cross(p1, fc)
        tau[i] = ca.dot(nm, ca.DM(b.axis)) + (float(armature[i]) * qdd[i] if armature else 0)
        f_next, n_next = f, nm
    return ca.vertcat(*tau)
