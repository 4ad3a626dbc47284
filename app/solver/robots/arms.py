"""Rigid-body models of planar serial arms carrying a rigid payload body at the tool.

Conventions (the job-document contract, README "The job document"):

* The arm moves in a vertical plane; gravity acts along -y with magnitude ``gravity`` (m/s^2).
  ``gravity = 0`` models a horizontal plane.
* Joint angle ``q[i]`` (rad) is measured relative to the previous link; ``q[0]`` from +x.
  The absolute angle of link i is ``phi_i = q[0] + ... + q[i]``.
* ``com`` (m) is measured along the link from the link's own joint; ``inertia`` (kg m^2) is
  about the link's centre of mass, normal to the plane.
* The payload ``m_p`` (kg) is a rigid body fixed to the last link (:class:`PayloadBody`): its
  centre of mass at ``com = (x, y)`` (m) from the tool point (the far end of the last link), x
  along the last link and y normal to it in the plane (the link's frame rotated by +90 degrees),
  and its inertia ``m_p izz`` about that centre, normal to the plane, with ``izz`` per kg
  (m^2). Default: ``com = (0, 0)``, ``izz = 0``, a point mass at the tool point, and then the
  expressions are exactly those of a point payload.

The equations of motion are ``D(q) qdd + C(q, qd) + G(q) + F(qd) = tau`` (Eq. 23-25 of the
paper for n = 2, plus joint friction), with ``C`` the vector of Coriolis and centrifugal torques
(N m), ``G`` the gravity torques (N m), ``F`` the joint friction (N m, :class:`JointFriction`:
``b qd + fc tanh(qd / w)`` per joint, opposing the motion; zero unless the actuators give it) and
``tau`` the joint torques the motors deliver (N m). D, C and G are affine in ``m_p`` (the body's
ten inertial parameters are all proportional to it, its com and per-kg inertia being fixed),
which is what lets the payload be a decision variable of the NLP; F does not depend on it.

Everything here is built from CasADi SX expressions once per robot, then exposed as compiled
``casadi.Function`` objects that work on numbers (numpy) and on symbols alike.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import casadi as ca
import numpy as np


@dataclass(frozen=True)
class Link:
    """One rigid link: length (m), centre of mass from its joint (m), mass (kg), inertia about
    the centre of mass (kg m^2)."""

    length: float
    com: float
    mass: float
    inertia: float


@dataclass(frozen=True)
class JointLimits:
    """Optional per-joint limits: position interval (rad) and speed bound (rad/s, symmetric)."""

    position: tuple[float, float] | None = None
    velocity: float | None = None


@dataclass(frozen=True)
class JointFriction:
    """Per-joint friction at the joints, from the actuators (``ActuatorSpec.viscous``,
    ``coulomb``, ``coulomb_width``): ``F_i(qd) = viscous_i qd_i + coulomb_i tanh(qd_i / width_i)``
    (N m), with ``viscous`` in N m s/rad, ``coulomb`` in N m and ``width`` in rad/s. ``F`` opposes
    the motion: the motor delivers ``tau = D qdd + C + G + F``. Empty tuples: no friction (the
    model's expressions are then exactly the frictionless ones)."""

    viscous: tuple[float, ...] = ()
    coulomb: tuple[float, ...] = ()
    width: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if not len(self.viscous) == len(self.coulomb) == len(self.width):
            raise ValueError("viscous, coulomb and width need one entry per joint each")
        if any(b < 0 for b in self.viscous) or any(f < 0 for f in self.coulomb) or any(w <= 0 for w in self.width):
            raise ValueError("friction needs viscous >= 0, coulomb >= 0 and width > 0")

    def check(self, dof: int) -> None:
        """Raise ``ValueError`` unless there is no friction or one entry per joint of a ``dof``-joint arm."""
        if self.viscous and len(self.viscous) != dof:
            raise ValueError(f"friction given for {len(self.viscous)} joints; the arm has {dof}")

    def torque(self, qd: ca.SX) -> ca.SX | None:
        """``F(qd)`` (n,) N m as an SX expression, or ``None`` when every coefficient is zero (the
        callers then leave their expressions untouched)."""
        if not any(self.viscous) and not any(self.coulomb):
            return None
        terms = []
        for i, (b, fc, w) in enumerate(zip(self.viscous, self.coulomb, self.width, strict=True)):
            t = ca.SX(0)
            if b:
                t = t + b * qd[i]
            if fc:
                t = t + fc * ca.tanh(qd[i] / w)
            terms.append(t)
        return ca.vertcat(*terms)


@dataclass(frozen=True)
class PayloadBody:
    """A rigid payload body per kg of payload, in the tool frame.

    ``com`` (m): the centre of mass measured from the tool point, in the tool frame's axes (planar
    arms: the last link's frame, x along the link, y normal to it in the plane, z out of the
    plane; URDF arms: the tool link's frame, the tool point being its origin plus
    ``payload_offset``). ``inertia`` (m^2 = kg m^2 per kg): ``(ixx, iyy, izz, ixy, ixz, iyz)``
    about the centre of mass, tool-frame axes (products of inertia as the off-diagonal entries,
    as in a URDF ``<inertia>``); a payload of ``m_p`` kg has inertia ``m_p`` times this. Planar
    arms use ``com[0]``, ``com[1]`` and ``izz`` only. The default is a point mass at the tool
    point (:attr:`is_point`)."""

    com: tuple[float, float, float] = (0.0, 0.0, 0.0)
    inertia: tuple[float, float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)

    @classmethod
    def planar(cls, x: float = 0.0, y: float = 0.0, izz: float = 0.0) -> PayloadBody:
        """The body of a planar arm: com ``(x, y)`` (m, last link frame), ``izz`` (m^2 per kg)."""
        return cls((float(x), float(y), 0.0), (0.0, 0.0, float(izz), 0.0, 0.0, 0.0))

    @property
    def is_point(self) -> bool:
        """A point mass at the tool point: no com offset and no inertia."""
        return not any(self.com) and not any(self.inertia)

    @property
    def inertia_matrix(self) -> np.ndarray:
        """The per-kg inertia about the centre of mass as a symmetric 3x3 (m^2), tool-frame axes."""
        ixx, iyy, izz, ixy, ixz, iyz = self.inertia
        return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]], dtype=float)

    def document(self, planar: bool) -> dict[str, Any]:
        """The robot document's ``payload_body``: planar ``{"com": [x, y], "inertia": izz}``, else
        ``{"com": [x, y, z], "inertia": [ixx, iyy, izz, ixy, ixz, iyz]}``."""
        if planar:
            return {"com": [self.com[0], self.com[1]], "inertia": self.inertia[2]}
        return {"com": list(self.com), "inertia": list(self.inertia)}

    @classmethod
    def from_document(cls, doc: dict[str, Any] | None, planar: bool) -> PayloadBody:
        """The inverse of :meth:`document`; ``None`` (no ``payload_body``): a point mass."""
        if not doc:
            return cls()
        com = [float(v) for v in doc.get("com") or ()]
        inertia = doc.get("inertia")
        if planar:
            com = (com + [0.0, 0.0])[:2]
            return cls.planar(com[0], com[1], float(inertia or 0.0))
        six = tuple(float(v) for v in inertia) if isinstance(inertia, list | tuple) else (0.0,) * 6
        return cls(tuple((com + [0.0, 0.0, 0.0])[:3]), six)  # type: ignore[arg-type]


def function_table(
    q: ca.SX,
    qd: ca.SX,
    a: ca.SX,
    tau: ca.SX,
    mp: ca.SX,
    *,
    D: ca.SX,
    C: ca.SX,
    G: ca.SX,
    ID: ca.SX,
    qdd: ca.SX,
    tool: ca.SX,
    J: ca.SX,
    F: ca.SX | None = None,
) -> dict[str, ca.Function]:
    """The compiled functions every arm model exposes (see :class:`ArmFunctions`), from its
    symbolic D, C, G, inverse dynamics ``ID(q, qd, a)``, forward dynamics ``qdd(q, qd, tau)``,
    tool point and tool Jacobian (both including the joint friction ``F``), and ``F`` itself
    (``None``: no friction, a zero function)."""
    n = q.shape[0]
    return {
        "friction": ca.Function("friction", [qd], [F if F is not None else ca.SX.zeros(n)], ["qd"], ["F"]),
        "D": ca.Function("D", [q, mp], [D], ["q", "m_p"], ["D"]),
        "C": ca.Function("C", [q, qd, mp], [C], ["q", "qd", "m_p"], ["C"]),
        "G": ca.Function("G", [q, mp], [G], ["q", "m_p"], ["G"]),
        "tool": ca.Function("tool", [q], [tool], ["q"], ["xy" if tool.shape[0] == 2 else "xyz"]),
        "tool_jacobian": ca.Function("tool_jacobian", [q], [J], ["q"], ["J"]),
        "forward_dynamics": ca.Function(
            "forward_dynamics", [q, qd, tau, mp], [qdd], ["q", "qd", "tau", "m_p"], ["qdd"]
        ),
        "inverse_dynamics": ca.Function("inverse_dynamics", [q, qd, a, mp], [ID], ["q", "qd", "qdd", "m_p"], ["tau"]),
    }


class ArmFunctions:
    """The common interface of every arm model (:class:`PlanarArm`,
    :class:`app.solver.robots.urdf.UrdfArm`): ``dof``, ``limits``, ``gravity`` (m/s^2: a magnitude
    along -y for planar arms, a vector in the root frame for URDF arms), ``scaled``,
    ``link_points``, ``reach``, and the dynamics accessors below, each a compiled
    ``casadi.Function`` from the model's ``_functions`` table, usable on numbers and on SX
    symbols alike."""

    _functions: dict[str, ca.Function]
    limits: tuple[JointLimits, ...]
    gravity: float | tuple[float, float, float]

    @property
    def dof(self) -> int:
        """Number of joints n."""
        raise NotImplementedError

    def scaled(self, mass_factor: float = 1.0) -> ArmFunctions:
        """The same arm with every link mass and inertia multiplied by ``mass_factor``."""
        raise NotImplementedError

    def link_points(self, q: np.ndarray) -> np.ndarray:
        """Base, joints and tool point at ``q`` (m), base first; for drawing."""
        raise NotImplementedError

    @property
    def reach(self) -> float:
        """Upper bound on the distance of the tool point from the base (m)."""
        raise NotImplementedError

    @property
    def mass_matrix(self) -> ca.Function:
        """D(q, m_p) -> (n, n) joint-space inertia matrix (kg m^2)."""
        return self._functions["D"]

    @property
    def coriolis(self) -> ca.Function:
        """C(q, qd, m_p) -> (n,) Coriolis and centrifugal torques (N m)."""
        return self._functions["C"]

    @property
    def gravity_torque(self) -> ca.Function:
        """G(q, m_p) -> (n,) gravity torques (N m)."""
        return self._functions["G"]

    @property
    def tool_position(self) -> ca.Function:
        """tool(q) -> tool (payload) point in m: (x, y) for planar arms, (x, y, z) for URDF arms."""
        return self._functions["tool"]

    @property
    def tool_jacobian(self) -> ca.Function:
        return self._functions["tool_jacobian"]

    @property
    def friction_torque(self) -> ca.Function:
        """F(qd) -> (n,) joint friction torques (N m, opposing the motion; zero without friction)."""
        return self._functions["friction"]

    @property
    def forward_dynamics(self) -> ca.Function:
        """qdd = D^-1 (tau - C - G - F) as a function of (q, qd, tau, m_p)."""
        return self._functions["forward_dynamics"]

    @property
    def inverse_dynamics(self) -> ca.Function:
        """tau = D qdd + C + G + F as a function of (q, qd, qdd, m_p): the motor torques."""
        return self._functions["inverse_dynamics"]


@dataclass(frozen=True)
class PlanarArm(ArmFunctions):
    """An n-link planar arm in a vertical plane (see module docstring for conventions)."""

    links: tuple[Link, ...]
    gravity: float = 9.81
    limits: tuple[JointLimits, ...] = field(default=())
    friction: JointFriction = field(default=JointFriction())
    payload: PayloadBody = field(default=PayloadBody())

    def __post_init__(self) -> None:
        self.friction.check(len(self.links))

    @property
    def dof(self) -> int:
        return len(self.links)

    def scaled(self, mass_factor: float = 1.0) -> PlanarArm:
        """The same arm with every link mass and inertia multiplied by ``mass_factor``
        (used for the perturbed-plant robustness checks); the joint friction and the payload body
        (per kg) are unchanged."""
        links = tuple(Link(lk.length, lk.com, lk.mass * mass_factor, lk.inertia * mass_factor) for lk in self.links)
        return PlanarArm(
            links=links, gravity=self.gravity, limits=self.limits, friction=self.friction, payload=self.payload
        )

    # ------------------------------------------------------------------ symbolic core
    def _points(self, q: ca.SX) -> tuple[list[ca.SX], list[ca.SX], ca.SX]:
        """Centres of mass and tool point positions (2-vectors), and absolute angles."""
        coms, phis = [], []
        joint = ca.SX.zeros(2)
        phi = 0
        for i, lk in enumerate(self.links):
            phi = phi + q[i]
            direction = ca.vertcat(ca.cos(phi), ca.sin(phi))
            coms.append(joint + lk.com * direction)
            joint = joint + lk.length * direction
            phis.append(phi)
        return coms, phis, joint

    @cached_property
    def _functions(self) -> dict[str, ca.Function]:
        n = self.dof
        q = ca.SX.sym("q", n)
        qd = ca.SX.sym("qd", n)
        mp = ca.SX.sym("m_p")
        coms, phis, tool = self._points(q)
        D = ca.SX.zeros(n, n)
        for i, lk in enumerate(self.links):
            Jv = ca.jacobian(coms[i], q)
            Jw = ca.DM([[1.0 if k <= i else 0.0 for k in range(n)]])
            D += lk.mass * (Jv.T @ Jv) + lk.inertia * (Jw.T @ Jw)
        Jt = ca.jacobian(tool, q)
        body = self.payload
        if body.is_point:
            D += mp * (Jt.T @ Jt)
        else:  # the body's centre of mass and its rotation with the last link
            e = ca.vertcat(ca.cos(phis[-1]), ca.sin(phis[-1]))
            perp = ca.vertcat(-e[1], e[0])
            Jb = ca.jacobian(tool + body.com[0] * e + body.com[1] * perp, q)
            D += mp * (Jb.T @ Jb)
            if body.inertia[2]:
                ones = ca.DM.ones(1, n)
                D += (mp * body.inertia[2]) * (ones.T @ ones)
        D = ca.simplify(D) if n <= 2 else D
        zero = ca.SX.zeros(n)
        C = self._rnea(q, qd, zero, mp, 0.0)
        G = self._rnea(q, zero, zero, mp, self.gravity)
        tau = ca.SX.sym("tau", n)
        F = self.friction.torque(qd)
        rhs = tau - self._rnea(q, qd, zero, mp, self.gravity)
        qdd = ca.solve(D, rhs if F is None else rhs - F)
        qdd_s = ca.SX.sym("qdd", n)
        ID = self._rnea(q, qd, qdd_s, mp, self.gravity)
        if F is not None:
            ID = ID + F
        return function_table(q, qd, qdd_s, tau, mp, D=D, C=C, G=G, ID=ID, qdd=qdd, tool=tool, J=Jt, F=F)

    def _rnea(self, q: ca.SX, qd: ca.SX, qdd: ca.SX, mp: ca.SX, gravity: float) -> ca.SX:
        """Planar recursive Newton-Euler: joint torques for (q, qd, qdd) with the payload body.

        Gravity enters as an upward base acceleration. 2-D cross products are scalars:
        ``a x b = a_x b_y - a_y b_x``; for a scalar rate w, ``w x r = w (-r_y, r_x)``. Far fewer
        operations than differentiating the Lagrangian, which keeps the NLP's derivatives cheap.
        """
        n = self.dof
        acc = ca.vertcat(0, gravity)  # acceleration of the current joint's origin
        phi = 0
        w = 0
        al = 0
        frames = []
        for i, lk in enumerate(self.links):
            phi = phi + q[i]
            w = w + qd[i]
            al = al + qdd[i]
            e = ca.vertcat(ca.cos(phi), ca.sin(phi))
            perp = ca.vertcat(-e[1], e[0])
            a_com = acc + lk.com * (al * perp - w * w * e)
            frames.append((e, a_com))
            acc = acc + lk.length * (al * perp - w * w * e)
        body = self.payload
        if body.is_point:
            force = mp * acc  # payload at the tool point
            torque = 0
        else:  # the body: force at its centre of mass r from the tool point, moment about the tool point
            r = body.com[0] * e + body.com[1] * perp
            force = mp * (acc + al * ca.vertcat(-r[1], r[0]) - w * w * r)
            torque = r[0] * force[1] - r[1] * force[0]
            if body.inertia[2]:
                torque = torque + (mp * body.inertia[2]) * al
        out = [None] * n
        for i in range(n - 1, -1, -1):
            lk = self.links[i]
            e, a_com = frames[i]
            f_com = lk.mass * a_com
            r_c = lk.com * e
            r_l = lk.length * e
            torque = (
                torque
                + lk.inertia * (sum(qdd[k] for k in range(i + 1)))
                + (r_c[0] * f_com[1] - r_c[1] * f_com[0])
                + (r_l[0] * force[1] - r_l[1] * force[0])
            )
            force = force + f_com
            out[i] = torque
        return ca.vertcat(*out)

    # ------------------------------------------------------------------ public API
    def link_points(self, q: np.ndarray) -> np.ndarray:
        """Joint positions and tool point, shape (n + 1, 2), base first (m); for drawing."""
        pts = [np.zeros(2)]
        phi = 0.0
        for qi, lk in zip(q, self.links, strict=True):
            phi += float(qi)
            pts.append(pts[-1] + lk.length * np.array([np.cos(phi), np.sin(phi)]))
        return np.array(pts)

    @property
    def reach(self) -> float:
        return float(sum(lk.length for lk in self.links))
