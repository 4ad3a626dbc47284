"""Verification plants that share no code with the NLP's model (:mod:`robots`, :mod:`urdf`).

The controller is verified on a plant built independently of the equations the NLP used:

* 2-link planar arms: the paper's closed form (Eq. 23-25), written out here in numpy;
* other planar arms: pinocchio, built programmatically (revolute joints about z, each joint at
  the end of the previous link along its x axis, gravity along -y);
* URDF arms: pinocchio from the URDF text (``pin.buildModelFromXML``).

The pinocchio plant itself is :class:`~app.solver.verify.pinocchio_plant.PinocchioPlant`.

Conventions (the same physical model as the job document, README "The job document"):

* ``q`` (rad), ``qdot`` (rad/s), ``tau`` (N m) at the joints, base to tool;
  ``D(q) qddot + h(q, qdot) + b qdot + fc tanh(qdot / w) = tau`` with ``h`` the Coriolis,
  centrifugal and gravity torques, ``b`` the viscous friction (N m s/rad, >= 0: the actuators'
  ``viscous`` plus any unmodelled ``viscous_friction`` of a robustness case), ``fc`` the Coulomb
  friction (N m, >= 0, the actuators' ``coulomb``) and ``w`` its smoothing speed (rad/s, > 0,
  ``coulomb_width``): the same smoothing as the NLP's model, so the nominal plant and model agree;
  friction opposes the motion, so ``tau`` is the torque the motors deliver;
* the payload (kg) is a rigid body fixed to the last link (the robot document's ``payload_body``,
  per kg: ``com`` (m) from the tool point in the tool frame, ``inertia`` about that centre of mass
  in the tool frame's axes, m^2 per kg); without it a point mass at the tool point. The tool
  point is the far end of the last link for planar arms (tool frame: x along the last link, y
  normal to it in the plane), the tool link's origin plus ``payload_offset`` (m, tool link
  frame) for URDF arms;
* ``armature`` in the robot document (kg m^2, the reflected rotor inertia gear_ratio^2 x
  rotor_inertia) is added to the diagonal of ``D``;
* perturbations for robustness checks: every link mass and rotational inertia x
  ``link_mass_factor``; every link's centre of mass moved ``com_shift`` metres along the link
  (planar: along the link line; URDF: towards the next joint's origin; the last link: towards the
  tool origin when it is offset, else not moved).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import pinocchio as pin

from app.schemas.robot import DEFAULT_COULOMB_WIDTH
from app.solver.verify.pinocchio_plant import PinocchioPlant


class Plant(Protocol):
    dof: int

    def forward_dynamics(self, q: np.ndarray, qdot: np.ndarray, tau: np.ndarray, payload_kg: float) -> np.ndarray:
        """Joint accelerations (rad/s^2), shape (dof,)."""
        ...

    def mass_matrix(self, q: np.ndarray, payload_kg: float) -> np.ndarray:
        """D(q) (kg m^2), shape (dof, dof), symmetric positive definite."""
        ...


@dataclass
class ClosedForm2R:
    """The 2-link arm of the paper, Eq. 24 with the coefficients a1..a5 of Eq. 25, the payload
    body taken as part of link 2 (its mass, first moment and inertia about joint 2 by the
    parallel-axis theorem). A centre of mass off the link's line (``body[1]``) adds the
    coefficients ``a6 = l1 m_p y`` and ``a7 = m_p y``: ``D11 = a1 + a2 + 2 (a3 c2 - a6 s2)``,
    ``D12 = a2 + a3 c2 - a6 s2``, the Coriolis factor ``a3 s2 + a6 c2`` and gravity
    ``g (a5 c12 - a7 s12)``; with ``a6 = a7 = 0`` the formulas are Eq. 24 exactly."""

    l1: float
    lc1: float
    m1: float
    i1: float
    l2: float
    lc2: float
    m2: float
    i2: float
    g: float
    friction: np.ndarray = field(default_factory=lambda: np.zeros(2))  # viscous b (N m s/rad)
    coulomb: np.ndarray = field(default_factory=lambda: np.zeros(2))  # fc (N m)
    coulomb_width: np.ndarray = field(default_factory=lambda: np.ones(2))  # w (rad/s)
    # the payload body per kg: com (m) from the tool point along link 2 (x) and normal to it in
    # the plane (y), inertia about it normal to the plane (m^2 per kg); zeros: a point mass
    body: tuple[float, float, float] = (0.0, 0.0, 0.0)
    dof: int = 2
    # (a1..a7, g, b1, b2) as Python floats per payload, for the per-tick float paths
    _floats: dict[float, tuple[float, ...]] = field(default_factory=dict, init=False, repr=False, compare=False)

    def _a(self, mp: float) -> tuple[float, float, float, float, float, float, float]:
        """``(a1, ..., a7)``: Eq. 25 with the payload body part of link 2 (see the class)."""
        x, y, izz = self.body
        if x or y or izz:
            a2 = self.i2 + self.m2 * self.lc2**2 + mp * ((self.l2 + x) ** 2 + y * y + izz)
            first = self.m2 * self.lc2 + mp * (self.l2 + x)
            a6, a7 = self.l1 * mp * y, mp * y
        else:
            a2 = self.i2 + self.m2 * self.lc2**2 + mp * self.l2**2
            first = self.m2 * self.lc2 + mp * self.l2
            a6 = a7 = 0.0
        a1 = self.i1 + self.m1 * self.lc1**2 + (self.m2 + mp) * self.l1**2
        a3 = self.l1 * first
        a4 = self.m1 * self.lc1 + self.l1 * (self.m2 + mp)
        return a1, a2, a3, a4, first, a6, a7

    def mass_matrix(self, q: np.ndarray, payload_kg: float) -> np.ndarray:
        a1, a2, a3, _, _, a6, _ = self._a(payload_kg)
        c2 = np.cos(q[1])
        if a6:
            beta = a3 * c2 - a6 * np.sin(q[1])
            return np.array([[a1 + a2 + 2 * beta, a2 + beta], [a2 + beta, a2]])
        return np.array([[a1 + a2 + 2 * a3 * c2, a2 + a3 * c2], [a2 + a3 * c2, a2]])

    def forward_dynamics(self, q: np.ndarray, qdot: np.ndarray, tau: np.ndarray, payload_kg: float) -> np.ndarray:
        a1, a2, a3, a4, a5, a6, a7 = self._a(payload_kg)
        c2, s2 = np.cos(q[1]), np.sin(q[1])
        c1, c12 = np.cos(q[0]), np.cos(q[0] + q[1])
        x3, x4 = qdot[0], qdot[1]
        if a6:
            beta, hh = a3 * c2 - a6 * s2, a3 * s2 + a6 * c2
            d11, d12, d22 = a1 + a2 + 2 * beta, a2 + beta, a2
        else:
            hh = a3 * s2
            d11, d12, d22 = a1 + a2 + 2 * a3 * c2, a2 + a3 * c2, a2
        r1 = tau[0] + hh * (2 * x3 * x4 + x4 * x4) - self.g * (a4 * c1 + a5 * c12) - self.friction[0] * x3
        r2 = tau[1] - hh * x3 * x3 - self.g * a5 * c12 - self.friction[1] * x4
        if a6:  # the body's first moment normal to link 2: gravity -g a7 s12 on both joints
            lift = self.g * a7 * np.sin(q[0] + q[1])
            r1, r2 = r1 + lift, r2 + lift
        if np.any(self.coulomb):
            fc, w = self.coulomb, self.coulomb_width
            r1 = r1 - fc[0] * np.tanh(x3 / w[0])
            r2 = r2 - fc[1] * np.tanh(x4 / w[1])
        det = d11 * d22 - d12 * d12
        return np.array([(d22 * r1 - d12 * r2) / det, (d11 * r2 - d12 * r1) / det])

    def mass_matrices(self, q: np.ndarray, payload_kg: float) -> np.ndarray:
        """:meth:`mass_matrix` at every row of ``q`` (T, 2): (T, 2, 2), the same formulas."""
        a1, a2, a3, _, _, a6, _ = self._a(payload_kg)
        c2 = np.cos(q[:, 1])
        D = np.empty((len(q), 2, 2))
        if a6:
            beta = a3 * c2 - a6 * np.sin(q[:, 1])
            D[:, 0, 0] = a1 + a2 + 2 * beta
            D[:, 0, 1] = D[:, 1, 0] = a2 + beta
        else:
            D[:, 0, 0] = a1 + a2 + 2 * a3 * c2
            D[:, 0, 1] = D[:, 1, 0] = a2 + a3 * c2
        D[:, 1, 1] = a2
        return D

    def forward_dynamics_many(self, q: np.ndarray, qdot: np.ndarray, tau: np.ndarray, payload_kg: float) -> np.ndarray:
        """:meth:`forward_dynamics` at every row of ``q``, ``qdot``, ``tau`` (T, 2): (T, 2). The
        formulas broadcast, so the rows go through them as columns in one pass."""
        return self.forward_dynamics(q.T, qdot.T, tau.T, payload_kg).T

    def _float_constants(self, payload_kg: float) -> tuple[float, ...]:
        """``(a1, ..., a7, g, b1, b2)`` at ``payload_kg`` as Python floats (cached)."""
        key = float(payload_kg)
        got = self._floats.get(key)
        if got is None:
            a = tuple(float(v) for v in self._a(key))
            got = self._floats[key] = (*a, float(self.g), float(self.friction[0]), float(self.friction[1]))
        return got

    def mass_solve(self, q: np.ndarray, payload_kg: float, v: np.ndarray) -> np.ndarray:
        """``D(q)^-1 v`` (2,) by the 2x2 inverse on Python floats, the same formula as
        :meth:`forward_dynamics`' (the controller evaluates it at every tick, where
        ``np.linalg.solve`` costs ~4x this; equal to rounding, tests/solver/test_plants.py)."""
        a1, a2, a3, _, _, a6, _ = self._float_constants(payload_kg)[:7]
        c2 = math.cos(float(q[1]))
        if a6:
            beta = a3 * c2 - a6 * math.sin(float(q[1]))
            d11, d12, d22 = a1 + a2 + 2 * beta, a2 + beta, a2
        else:
            d11, d12, d22 = a1 + a2 + 2 * a3 * c2, a2 + a3 * c2, a2
        det = d11 * d22 - d12 * d12
        v1, v2 = float(v[0]), float(v[1])
        return np.array([(d22 * v1 - d12 * v2) / det, (d11 * v2 - d12 * v1) / det])

    def rk4_hold(self, payload_kg: float, x: np.ndarray, tau: np.ndarray, h: float, steps: int) -> np.ndarray:
        """``steps`` classical RK4 steps of size ``h`` (s) from ``x = (q, qdot)`` with ``tau`` (N m)
        held: the states after each step, (steps, 4). The same equations as
        :meth:`forward_dynamics` on Python floats (a hold integrated step by step is dominated by
        numpy's per-call cost on 2-vectors: this is ~5x faster, equal to rounding; see
        tests/solver/test_plants.py)."""
        a1, a2, a3, a4, a5, a6, a7, g, b1, b2 = self._float_constants(payload_kg)
        t1, t2 = float(tau[0]), float(tau[1])
        cos, sin, tanh = math.cos, math.sin, math.tanh
        fc1, fc2 = float(self.coulomb[0]), float(self.coulomb[1])
        cw1, cw2 = float(self.coulomb_width[0]), float(self.coulomb_width[1])
        coulomb = bool(fc1 or fc2)

        offaxis = bool(a6)  # a centre of mass off link 2's line

        def acc(q1: float, q2: float, x3: float, x4: float) -> tuple[float, float]:
            c2, s2 = cos(q2), sin(q2)
            c1, c12 = cos(q1), cos(q1 + q2)
            if offaxis:
                beta, hh = a3 * c2 - a6 * s2, a3 * s2 + a6 * c2
                d11, d12, d22 = a1 + a2 + 2 * beta, a2 + beta, a2
            else:
                hh = a3 * s2
                d11, d12, d22 = a1 + a2 + 2 * a3 * c2, a2 + a3 * c2, a2
            r1 = t1 + hh * (2 * x3 * x4 + x4 * x4) - g * (a4 * c1 + a5 * c12) - b1 * x3
            r2 = t2 - hh * x3 * x3 - g * a5 * c12 - b2 * x4
            if offaxis:
                lift = g * a7 * sin(q1 + q2)
                r1, r2 = r1 + lift, r2 + lift
            if coulomb:
                r1 -= fc1 * tanh(x3 / cw1)
                r2 -= fc2 * tanh(x4 / cw2)
            det = d11 * d22 - d12 * d12
            return (d22 * r1 - d12 * r2) / det, (d11 * r2 - d12 * r1) / det

        q1, q2, v1, v2 = (float(v) for v in x)
        out = np.empty((steps, 4))
        half, sixth = 0.5 * h, h / 6.0
        for i in range(steps):
            k1a, k1b = acc(q1, q2, v1, v2)
            p1, p2, w1, w2 = q1 + half * v1, q2 + half * v2, v1 + half * k1a, v2 + half * k1b
            k2a, k2b = acc(p1, p2, w1, w2)
            r1, r2, y1, y2 = q1 + half * w1, q2 + half * w2, v1 + half * k2a, v2 + half * k2b
            k3a, k3b = acc(r1, r2, y1, y2)
            s1, s2, z1, z2 = q1 + h * y1, q2 + h * y2, v1 + h * k3a, v2 + h * k3b
            k4a, k4b = acc(s1, s2, z1, z2)
            q1, q2 = q1 + sixth * (v1 + 2.0 * w1 + 2.0 * y1 + z1), q2 + sixth * (v2 + 2.0 * w2 + 2.0 * y2 + z2)
            v1, v2 = v1 + sixth * (k1a + 2.0 * k2a + 2.0 * k3a + k4a), v2 + sixth * (k1b + 2.0 * k2b + 2.0 * k3b + k4b)
            out[i] = (q1, q2, v1, v2)
        return out


def mass_matrices(plant: Plant, q: np.ndarray, payload_kg: float) -> np.ndarray:
    """``D(q)`` at every row of ``q`` (T, n): (T, n, n); in one vectorised pass where the plant
    offers one (the closed-form 2R), else row by row."""
    many = getattr(plant, "mass_matrices", None)
    if many is not None:
        return many(q, payload_kg)
    return np.stack([plant.mass_matrix(qk, payload_kg) for qk in q]).reshape(len(q), plant.dof, plant.dof)


def solve_mass(plant: Plant, q: np.ndarray, payload_kg: float, v: np.ndarray) -> np.ndarray:
    """``D(q)^-1 v`` (n,): by the plant's own closed form where it has one (the 2R arm), else by
    ``np.linalg.solve`` on :meth:`Plant.mass_matrix`."""
    own = getattr(plant, "mass_solve", None)
    if own is not None:
        return own(q, payload_kg, v)
    return np.linalg.solve(plant.mass_matrix(q, payload_kg), v)


def forward_dynamics_many(
    plant: Plant, q: np.ndarray, qdot: np.ndarray, tau: np.ndarray, payload_kg: float
) -> np.ndarray:
    """Joint accelerations at every row of ``q``, ``qdot``, ``tau`` (T, n): (T, n); vectorised
    where the plant offers it, else row by row."""
    many = getattr(plant, "forward_dynamics_many", None)
    if many is not None:
        return many(q, qdot, tau, payload_kg)
    rows = [plant.forward_dynamics(a, b, c, payload_kg) for a, b, c in zip(q, qdot, tau, strict=True)]
    return np.stack(rows).reshape(len(q), plant.dof)


def independent_plant(
    robot_doc: dict[str, Any],
    *,
    link_mass_factor: float = 1.0,
    com_shift: float = 0.0,
    viscous_friction: float | list[float] = 0.0,
    actuators: list[dict[str, Any]] | None = None,
) -> Plant:
    """The verification plant of a robot document (``Problem.robot_document()`` /
    gain table ``robot``): planar (``type`` ``"planar"``) or URDF (``type`` ``"urdf"``).

    ``actuators`` (``Problem.actuator_documents()`` / gain table ``actuators``) give the joints'
    nominal friction (``viscous``, ``coulomb``, ``coulomb_width``; absent: none);
    ``viscous_friction`` (N m s/rad, per joint or one number) is an unmodelled viscous friction
    added on top of it (a robustness case)."""
    urdf = robot_doc.get("type") == "urdf"
    n = len(robot_doc["joints"]) if urdf else len(robot_doc["links"])
    b0, fc, w = _nominal_friction(actuators, n)
    b = b0 + _friction(viscous_friction, n)
    com, inertia = _payload_body(robot_doc.get("payload_body"), planar=not urdf)
    if urdf:
        return _urdf_plant(robot_doc, link_mass_factor, com_shift, b, fc, w, com, inertia)
    links = robot_doc["links"]
    gravity = float(robot_doc.get("gravity", 9.81))
    scaled = [
        (float(lk["length"]), float(lk["com"]) + com_shift, float(lk["mass"]) * link_mass_factor,
         float(lk["inertia"]) * link_mass_factor)
        for lk in links
    ]  # fmt: skip
    if len(scaled) == 2:
        (l1, c1, m1, i1), (l2, c2, m2, i2) = scaled
        return ClosedForm2R(l1, c1, m1, i1, l2, c2, m2, i2, gravity, b, fc, w, (com[0], com[1], inertia[2, 2]))
    return _planar_pinocchio(scaled, gravity, b, fc, w, com, inertia)


def _payload_body(doc: dict[str, Any] | None, planar: bool) -> tuple[np.ndarray, np.ndarray]:
    """``(com (3,), inertia (3, 3))`` per kg of the robot document's ``payload_body`` (tool frame;
    planar: ``com`` [x, y], ``inertia`` izz), zeros without one (a point mass at the tool point)."""
    com, inertia = np.zeros(3), np.zeros((3, 3))
    if not doc:
        return com, inertia
    c = [float(v) for v in doc.get("com") or ()]
    com[: len(c)] = c
    value = doc.get("inertia")
    if planar:
        com[2] = 0.0
        inertia[2, 2] = float(value or 0.0)
    elif value:
        ixx, iyy, izz, ixy, ixz, iyz = (float(v) for v in value)
        inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    return com, inertia


def _friction(value: float | list[float], n: int) -> np.ndarray:
    b = np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()
    if np.any(b < 0):
        raise ValueError("viscous friction must be >= 0")
    return b


def _nominal_friction(actuators: list[dict[str, Any]] | None, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(b, fc, w)`` (n,) each: the actuators' ``viscous`` (N m s/rad), ``coulomb`` (N m) and
    ``coulomb_width`` (rad/s, default :data:`DEFAULT_COULOMB_WIDTH`); zeros without actuators."""
    b, fc, w = np.zeros(n), np.zeros(n), np.full(n, DEFAULT_COULOMB_WIDTH)
    if not actuators:
        return b, fc, w
    if len(actuators) != n:
        raise ValueError(f"{len(actuators)} actuators for {n} joints")
    for i, a in enumerate(actuators):
        b[i] = float(a.get("viscous", 0.0))
        fc[i] = float(a.get("coulomb", 0.0))
        w[i] = float(a.get("coulomb_width", DEFAULT_COULOMB_WIDTH))
    if np.any(b < 0) or np.any(fc < 0) or np.any(w <= 0):
        raise ValueError("actuator friction needs viscous >= 0, coulomb >= 0 and coulomb_width > 0")
    return b, fc, w


def _planar_pinocchio(
    links: list[tuple[float, float, float, float]],
    gravity: float,
    b: np.ndarray,
    fc: np.ndarray | None = None,
    w: np.ndarray | None = None,
    body_com: np.ndarray | None = None,
    body_inertia: np.ndarray | None = None,
) -> PinocchioPlant:
    """Planar arm in pinocchio; the payload body (per kg, last link frame: ``body_com`` from the
    tool point, ``body_inertia`` about it) on the last joint."""
    model = pin.Model()
    parent, offset, ids = 0, 0.0, []
    for k, (length, com, mass, inertia) in enumerate(links):
        placement = pin.SE3(np.eye(3), np.array([offset, 0.0, 0.0]))
        jid = model.addJoint(parent, pin.JointModelRZ(), placement, f"joint{k + 1}")
        # only Izz acts in the plane; small positive Ixx, Iyy keep the body inertia valid
        rot = np.diag([1e-6, 1e-6, inertia])
        model.appendBodyToJoint(jid, pin.Inertia(mass, np.array([com, 0.0, 0.0]), rot), pin.SE3.Identity())
        parent, offset = jid, length
        ids.append(jid)
    model.gravity.linear = np.array([0.0, -gravity, 0.0])
    point = np.array([links[-1][0], 0.0, 0.0]) + (np.zeros(3) if body_com is None else body_com)
    return PinocchioPlant(model, ids, ids[-1], point, b, fc, w, body_inertia)


def _urdf_plant(
    doc: dict[str, Any],
    factor: float,
    com_shift: float,
    b: np.ndarray,
    fc: np.ndarray | None = None,
    w: np.ndarray | None = None,
    body_com: np.ndarray | None = None,
    body_inertia: np.ndarray | None = None,
) -> PinocchioPlant:
    """URDF arm in pinocchio; the payload body (per kg, tool link frame: ``body_com`` from the tool
    point, ``body_inertia`` about it) moved into the tool link's parent joint frame."""
    model = pin.buildModelFromXML(doc["urdf"])
    names = list(doc["joints"])
    ids = []
    for name in names:
        if not model.existJointName(name):
            raise ValueError(f"joint '{name}' is not a movable joint of the URDF")
        ids.append(model.getJointId(name))
    if model.nv != len(ids):
        raise ValueError(f"the URDF has {model.nv} degrees of freedom, the robot lists {len(ids)} joints")
    for jid in range(1, model.njoints):
        Y = model.inertias[jid]
        lever = Y.lever.copy()
        direction = _link_direction(model, jid, doc)
        if com_shift and direction is not None:
            lever = lever + com_shift * direction
        model.inertias[jid] = pin.Inertia(Y.mass * factor, lever, Y.inertia * factor)
    tool = doc["tool"]
    if not model.existFrame(tool):
        raise ValueError(f"no link named '{tool}' in the URDF")
    frame = model.frames[model.getFrameId(tool)]
    offset = np.asarray(doc.get("payload_offset") or (0.0, 0.0, 0.0), dtype=float)
    if body_com is not None:
        offset = offset + body_com
    point = frame.placement.act(offset)
    inertia = None
    if body_inertia is not None and np.any(body_inertia):
        R = frame.placement.rotation
        inertia = R @ body_inertia @ R.T
    armature = doc.get("armature")
    if armature:
        for jid, a in zip(ids, armature, strict=True):
            model.armature[model.joints[jid].idx_v] = float(a)
    model.gravity.linear = np.asarray(doc.get("gravity", (0.0, 0.0, -9.81)), dtype=float)
    return PinocchioPlant(model, ids, frame.parentJoint, point, b, fc, w, inertia)


def _link_direction(model: pin.Model, jid: int, doc: dict[str, Any]) -> np.ndarray | None:
    """Unit vector (joint frame) from joint ``jid`` to the next joint's origin, or to the tool."""
    children = [k for k in range(1, model.njoints) if model.parents[k] == jid]
    if children:
        p = model.jointPlacements[children[0]].translation
    else:
        frame = model.frames[model.getFrameId(doc["tool"])] if model.existFrame(doc["tool"]) else None
        p = frame.placement.translation if frame is not None and frame.parentJoint == jid else np.zeros(3)
    norm = float(np.linalg.norm(p))
    return p / norm if norm > 1e-12 else None
