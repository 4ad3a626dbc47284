"""Desired motions: job-document trajectory entries -> :class:`Reference`.

Every reference is a CasADi function of time ``t`` (s) giving ``q_d`` (rad); velocities and
accelerations are CasADi derivatives of it, never hand-written. Two kinds:

* ``path`` (expression, polynomial, harmonic, waypoints): the tool must follow ``q_d(t)`` within
  the tolerance at every instant; ``x0 = x_d(0)``.
* ``point-to-point``: start and goal at rest; the path in between is free; the goal is met
  exactly by the NLP; for the cost ``x_d`` is the goal state; the tolerance applies to the final
  point. ``q_d(t)`` is then a quintic blend between the two configurations, used only as the
  initial guess and for drawing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from app.schemas import (
    ExpressionTrajectory,
    HarmonicTrajectory,
    PointToPointTrajectory,
    PolynomialTrajectory,
    WaypointsTrajectory,
)
from app.solver.errors import SpecError
from app.solver.gains.table import as_stored
from app.solver.problem.expressions import parse_expression
from app.solver.robots.arms import PlanarArm


@dataclass
class Reference:
    kind: str  # "path" or "point-to-point"
    duration: float
    dof: int
    function: ca.Function  # t -> (q_d, qd_d, qdd_d)
    x_goal: np.ndarray | None = None
    initial_offset: np.ndarray | None = None  # rad per joint: the arm starts this far off q_d(0)

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q_d, qd_d, qdd_d at times ``t``: each of shape (len(t), dof)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        q, qd, qdd = self._mapped(t.size)(t.reshape(1, -1))
        return np.asarray(q).T, np.asarray(qd).T, np.asarray(qdd).T

    def _mapped(self, n: int) -> ca.Function:
        cache = self.__dict__.setdefault("_map_cache", {})
        if n not in cache:
            cache[n] = self.function.map(n)
        return cache[n]

    @property
    def x0(self) -> np.ndarray:
        """The initial state: at rest or moving as the path starts, ``initial_offset`` off it."""
        q, qd, _ = self.sample(np.array([0.0]))
        if self.initial_offset is not None:
            q = q + np.asarray(self.initial_offset, dtype=float)
        return np.concatenate([q[0], qd[0]])

    def desired_state(self, t: np.ndarray) -> np.ndarray:
        """x_d(t) for the cost, shape (len(t), 2 dof): the path, or the goal for point-to-point."""
        if self.kind == "point-to-point":
            return np.tile(self.x_goal, (np.atleast_1d(t).size, 1))
        q, qd, _ = self.sample(t)
        return np.hstack([q, qd])


def _from_expr(q_expr: ca.SX, t: ca.SX, duration: float, field: str) -> ca.Function:
    qd = ca.jacobian(q_expr, t)
    qdd = ca.jacobian(qd, t)
    f = ca.Function("reference", [t], [q_expr, qd, qdd], ["t"], ["q", "qd", "qdd"])
    # Refuse non-finite values anywhere on the horizon (log of negatives, division by zero, ...).
    ts = np.linspace(0.0, duration, 4001)
    vals = [np.asarray(v) for v in f.map(ts.size)(ts.reshape(1, -1))]
    limits = {"position": 1e3, "velocity": 1e4, "acceleration": 1e6}  # rad, rad/s, rad/s^2
    for name, v in zip(("position", "velocity", "acceleration"), vals, strict=True):
        bad = ~np.isfinite(v)
        if bad.any():
            j, k = np.argwhere(bad)[0]
            raise SpecError(f"{field}.{j}", f"{name} is not finite at t = {ts[k]:.3g} s")
        big = np.abs(v) > limits[name]
        if big.any():
            j, k = np.argwhere(big)[0]
            raise SpecError(
                f"{field}.{j}",
                f"{name} {v[j, k]:.3g} at t = {ts[k]:.3g} s is beyond any arm (limit {limits[name]:g})",
            )
    return f


def ik_2r(arm: PlanarArm, xy: tuple[float, float], elbow: str, field: str) -> np.ndarray:
    """Analytic inverse kinematics of a 2-link planar arm; ``elbow`` = sign of q[1]."""
    if arm.dof != 2:
        raise SpecError(field, f"tool-space targets need a 2-link planar arm (this one has {arm.dof} joints)")
    if len(xy) != 2:
        raise SpecError(field, f"planar arms take (x, y) tool targets ({len(xy)} coordinates given)")
    l1, l2 = arm.links[0].length, arm.links[1].length
    x, y = float(xy[0]), float(xy[1])
    c2 = (x * x + y * y - l1 * l1 - l2 * l2) / (2 * l1 * l2)
    if c2 > 1 + 1e-12 or c2 < -1 - 1e-12:
        r = math.hypot(x, y)
        raise SpecError(
            field,
            f"({x:g}, {y:g}) is out of reach: distance {r:.4g} m, reachable {abs(l1 - l2):.4g}..{l1 + l2:.4g} m",
        )
    c2 = min(1.0, max(-1.0, c2))
    q2 = math.acos(c2) * (1.0 if elbow == "positive" else -1.0)
    q1 = math.atan2(y, x) - math.atan2(l2 * math.sin(q2), l1 + l2 * math.cos(q2))
    return np.array([q1, q2])


def build_reference(spec, arm: PlanarArm) -> Reference:
    n = arm.dof
    t = ca.SX.sym("t")
    field = "trajectory"
    if isinstance(spec, ExpressionTrajectory):
        _check_count(len(spec.joints), n, "trajectory.joints")
        q = ca.vertcat(
            *[parse_expression(e, t, spec.parameters, f"trajectory.joints.{i}") for i, e in enumerate(spec.joints)]
        )
        return Reference("path", spec.duration, n, _from_expr(q, t, spec.duration, "trajectory.joints"))
    if isinstance(spec, PolynomialTrajectory):
        _check_count(len(spec.coefficients), n, "trajectory.coefficients")
        q = ca.vertcat(*[sum(c * t**k for k, c in enumerate(cs)) + 0 * t for cs in spec.coefficients])
        return Reference("path", spec.duration, n, _from_expr(q, t, spec.duration, "trajectory.coefficients"))
    if isinstance(spec, HarmonicTrajectory):
        _check_count(len(spec.joints), n, "trajectory.joints")
        q = ca.vertcat(*[j.offset + j.amplitude * ca.sin(j.frequency * t + j.phase) for j in spec.joints])
        return Reference("path", spec.duration, n, _from_expr(q, t, spec.duration, "trajectory.joints"))
    if isinstance(spec, PointToPointTrajectory):
        if isinstance(arm, PlanarArm):
            qs = ik_2r(arm, spec.start, spec.elbow, f"{field}.start")
            qg = ik_2r(arm, spec.goal, spec.elbow, f"{field}.goal")
        else:  # spatial arm: numerical IK; the goal is seeded with the start (same branch)
            from app.solver.robots.spatial_ik import solve_ik

            qs = solve_ik(arm, spec.start, spec.start_rpy, spec.branch, f"{field}.start")
            qg = solve_ik(arm, spec.goal, spec.goal_rpy, qs, f"{field}.goal")
        # start and goal angles as the controller slot stores them (float32; the tool point moves
        # by < 1e-6 mm): the goal the verification measures against is the device's, to the bit
        qs, qg = as_stored(qs), as_stored(qg)
        s = t / spec.duration
        blend = 10 * s**3 - 15 * s**4 + 6 * s**5
        q = ca.DM(qs) + ca.DM(qg - qs) * blend
        ref = Reference("point-to-point", spec.duration, n, _from_expr(q, t, spec.duration, field))
        ref.x_goal = np.concatenate([qg, np.zeros(n)])
        return ref
    if isinstance(spec, WaypointsTrajectory):
        pts = np.asarray(spec.points, dtype=float)
        if spec.space == "tool" and not isinstance(arm, PlanarArm):
            from app.solver.robots.spatial_ik import solve_path_ik

            pts = solve_path_ik(arm, pts, spec.rpy, spec.branch, f"{field}.points")
        elif spec.space == "tool":
            pts = np.array([ik_2r(arm, p, spec.elbow, f"{field}.points.{i}") for i, p in enumerate(pts)])
            pts = np.unwrap(pts, axis=0)
        else:
            _check_count(pts.shape[1], n, "trajectory.points.0")
        from scipy.interpolate import CubicSpline  # imported here: it costs ~0.6 s of CLI start-up

        times = np.asarray(spec.times, dtype=float)
        spline = CubicSpline(times, pts, axis=0, bc_type="clamped")
        q = _piecewise_cubic(spline, t)
        return Reference("path", spec.duration, n, _from_expr(q, t, spec.duration, "trajectory.points"))
    raise SpecError("trajectory.type", "unsupported trajectory type")  # pragma: no cover


def _piecewise_cubic(spline, t: ca.SX) -> ca.SX:
    """A scipy cubic spline as a CasADi expression (nested if_else over the segments)."""
    x = spline.x
    c = spline.c  # (4, segments, dof)
    out = []
    for j in range(c.shape[2]):
        expr = None
        for k in range(len(x) - 2, -1, -1):
            dt = t - x[k]
            piece = ((c[0, k, j] * dt + c[1, k, j]) * dt + c[2, k, j]) * dt + c[3, k, j]
            expr = piece if expr is None else ca.if_else(t < x[k + 1], piece, expr)
        out.append(expr)
    return ca.vertcat(*out)


def _check_count(got: int, dof: int, field: str) -> None:
    if got != dof:
        raise SpecError(field, f"{got} joint entries given but the robot has {dof} joints")
