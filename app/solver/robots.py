"""Rigid-body models of planar serial arms with a point payload at the tool.

Conventions (the job-document contract, README "The job document"):

* The arm moves in a vertical plane; gravity acts along -y with magnitude ``gravity`` (m/s^2).
  ``gravity = 0`` models a horizontal plane.
* Joint angle ``q[i]`` (rad) is measured relative to the previous link; ``q[0]`` from +x.
  The absolute angle of link i is ``phi_i = q[0] + ... + q[i]``.
* ``com`` (m) is measured along the link from the link's own joint; ``inertia`` (kg m^2) is
  about the link's centre of mass, normal to the plane.
* The payload ``m_p`` (kg) is a point mass at the tool point (the far end of the last link).

The equations of motion are ``D(q) qdd + C(q, qd) + G(q) = tau`` (Eq. 23-25 of the paper for
n = 2), with ``C`` the vector of Coriolis and centrifugal torques (N m), ``G`` the gravity
torques (N m), ``tau`` the joint torques (N m).  All three are affine in ``m_p``, which is what
lets the payload be a decision variable of the NLP.

Everything here is built from CasADi SX expressions once per robot, then exposed as compiled
``casadi.Function`` objects that work on numbers (numpy) and on symbols alike.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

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
) -> dict[str, ca.Function]:
    """The compiled functions every arm model exposes (see :class:`ArmFunctions`), from its
    symbolic D, C, G, inverse dynamics ``ID(q, qd, a)``, forward dynamics ``qdd(q, qd, tau)``,
    tool point and tool Jacobian."""
    return {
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
    :class:`app.solver.urdf.UrdfArm`): ``dof``, ``limits``, ``gravity`` (m/s^2: a magnitude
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
    def forward_dynamics(self) -> ca.Function:
        """qdd = D^-1 (tau - C - G) as a function of (q, qd, tau, m_p)."""
        return self._functions["forward_dynamics"]

    @property
    def inverse_dynamics(self) -> ca.Function:
        """tau = D qdd + C + G as a function of (q, qd, qdd, m_p)."""
        return self._functions["inverse_dynamics"]


@dataclass(frozen=True)
class PlanarArm(ArmFunctions):
    """An n-link planar arm in a vertical plane (see module docstring for conventions)."""

    links: tuple[Link, ...]
    gravity: float = 9.81
    limits: tuple[JointLimits, ...] = field(default=())

    @property
    def dof(self) -> int:
        return len(self.links)

    def scaled(self, mass_factor: float = 1.0) -> PlanarArm:
        """The same arm with every link mass and inertia multiplied by ``mass_factor``
        (used for the perturbed-plant robustness checks)."""
        links = tuple(Link(lk.length, lk.com, lk.mass * mass_factor, lk.inertia * mass_factor) for lk in self.links)
        return PlanarArm(links=links, gravity=self.gravity, limits=self.limits)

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
        coms, _, tool = self._points(q)
        D = ca.SX.zeros(n, n)
        for i, lk in enumerate(self.links):
            Jv = ca.jacobian(coms[i], q)
            Jw = ca.DM([[1.0 if k <= i else 0.0 for k in range(n)]])
            D += lk.mass * (Jv.T @ Jv) + lk.inertia * (Jw.T @ Jw)
        Jt = ca.jacobian(tool, q)
        D += mp * (Jt.T @ Jt)
        D = ca.simplify(D) if n <= 2 else D
        zero = ca.SX.zeros(n)
        C = self._rnea(q, qd, zero, mp, 0.0)
        G = self._rnea(q, zero, zero, mp, self.gravity)
        tau = ca.SX.sym("tau", n)
        qdd = ca.solve(D, tau - self._rnea(q, qd, zero, mp, self.gravity))
        qdd_s = ca.SX.sym("qdd", n)
        ID = self._rnea(q, qd, qdd_s, mp, self.gravity)
        return function_table(q, qd, qdd_s, tau, mp, D=D, C=C, G=G, ID=ID, qdd=qdd, tool=tool, J=Jt)

    def _rnea(self, q: ca.SX, qd: ca.SX, qdd: ca.SX, mp: ca.SX, gravity: float) -> ca.SX:
        """Planar recursive Newton-Euler: joint torques for (q, qd, qdd) with the payload.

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
        force = mp * acc  # payload at the tool point
        torque = 0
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
