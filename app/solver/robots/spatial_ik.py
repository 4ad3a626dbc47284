"""Numerical inverse kinematics for spatial (URDF) arms: tool position, optionally orientation.

``solve_ik`` is a bounded nonlinear least-squares solve (scipy ``least_squares``, trust-region
reflective, inside the URDF joint limits) of

    r(q) = [p(q) - p_target ; w_rot * rotvec(R_target' R(q))]

with ``p`` the payload point (m) and ``R`` the tool link's orientation. A solution is accepted when
the position is met within ``1e-7`` m and the orientation (when asked for) within ``1e-6`` rad.

Branches: an arm generally has several IK solutions (PUMA-like arms: up to 8; position-only on a
6-DOF arm: a continuum). The solve starts from ``seed`` (the document's ``branch``: joint angles,
rad) and converges to the solution of that basin; without a seed it starts from the middle of the
joint ranges and then a few deterministic restarts, and keeps the solution closest to the first
start. Successive targets (waypoints, the goal of a point-to-point move) are seeded with the
previous solution, so a motion stays on one branch.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from app.solver.errors import SpecError

POSITION_TOL = 1e-7  # m
ORIENTATION_TOL = 1e-6  # rad
W_ROT = 0.5  # m per rad: weight of the orientation residual
NFEV_PER_JOINT = 100  # residual evaluations per start and joint (scipy's own default for "trf")
FIRST_RESTARTS = 8  # restarts of an unseeded target
PATH_RESTARTS = 4  # restarts of a target seeded with the previous solution


def ik_work(joints: int, targets: int, point_to_point: bool = False) -> int:
    """Worst-case IK work of a motion, in joint x residual-evaluation units: the sum over its
    tool targets of starts x evaluations per start x joints (what :func:`solve_path_ik` and the
    point-to-point start/goal solves may spend before they give up)."""
    if targets <= 0:
        return 0
    if point_to_point:
        starts = 2 * (FIRST_RESTARTS + 1)
    else:
        starts = FIRST_RESTARTS + 1 + (targets - 1) * (PATH_RESTARTS + 1)
    return starts * NFEV_PER_JOINT * joints * joints


def _bounds(arm, n: int) -> tuple[np.ndarray, np.ndarray]:
    lo = np.full(n, -np.inf)
    hi = np.full(n, np.inf)
    for k, lim in enumerate(getattr(arm, "limits", ()) or ()):
        if lim.position is not None:
            lo[k], hi[k] = lim.position
    return lo, hi


def solve_ik(
    arm,
    position,
    rpy=None,
    seed=None,
    field: str = "trajectory",
    restarts: int = FIRST_RESTARTS,
) -> np.ndarray:
    """Joint angles (rad) putting the payload point at ``position`` (m, root frame) and, if
    ``rpy`` is given, the tool frame at that roll-pitch-yaw orientation (rad, extrinsic xyz).

    Raises :class:`SpecError` naming ``field`` when no solution is found within the joint limits.
    """
    n = arm.dof
    target = np.asarray(position, dtype=float)
    if target.shape != (3,):
        raise SpecError(field, f"give (x, y, z) for a urdf robot ({target.size} coordinates given)")
    R_t = Rotation.from_euler("xyz", rpy).as_matrix() if rpy is not None else None
    lo, hi = _bounds(arm, n)
    fpos = arm.tool_position
    fpose = arm.tool_pose

    def residual(q: np.ndarray) -> np.ndarray:
        p = np.asarray(fpos(q)).ravel() - target
        if R_t is None:
            return p
        R = np.asarray(fpose(q))[:3, :3]
        return np.concatenate([p, W_ROT * Rotation.from_matrix(R_t.T @ R).as_rotvec()])

    def jac(q: np.ndarray) -> np.ndarray:
        J = np.asarray(arm.tool_jacobian(q))
        if R_t is None:
            return J
        # orientation rows by central differences (cheap: n evaluations of a compiled function)
        h = 1e-7
        rows = np.zeros((3, n))
        for k in range(n):
            e = np.zeros(n)
            e[k] = h
            rows[:, k] = (residual(q + e)[3:] - residual(q - e)[3:]) / (2 * h)
        return np.vstack([J, rows])

    mid = np.where(np.isfinite(lo) & np.isfinite(hi), 0.5 * (lo + hi), 0.0)
    first = mid if seed is None else np.asarray(seed, dtype=float)
    if first.shape != (n,):
        raise SpecError(f"{field}.branch", f"{first.size} joint angles given; the robot has {n} joints")
    starts = [first]
    rng = np.random.default_rng(12345)
    width = np.where(np.isfinite(hi - lo), hi - lo, 2 * np.pi)
    base = np.where(np.isfinite(lo), lo, -np.pi)
    starts += [base + width * rng.uniform(0.05, 0.95, n) for _ in range(restarts)]
    best = None
    best_cost = np.inf
    for s in starts:
        x0 = np.clip(s, lo + 1e-9 * width, hi - 1e-9 * width)
        sol = least_squares(
            residual, x0, jac=jac, bounds=(lo, hi), method="trf", xtol=1e-14, ftol=1e-14, gtol=1e-14,
            max_nfev=NFEV_PER_JOINT * n,
        )
        r = residual(sol.x)
        ok = np.linalg.norm(r[:3]) <= POSITION_TOL and (R_t is None or np.linalg.norm(r[3:]) / W_ROT <= ORIENTATION_TOL)
        if ok:
            return sol.x
        if sol.cost < best_cost:
            best, best_cost = sol.x, sol.cost
    r = residual(best)
    p = np.asarray(fpos(best)).ravel()
    what = f"({', '.join(f'{v:g}' for v in target)})"
    reason = (
        f"no joint angles within the joint limits put the tool at {what}"
        + (" with the requested orientation" if R_t is not None else "")
        + f": the closest found is ({', '.join(f'{v:.4g}' for v in p)}), {np.linalg.norm(r[:3]):.3g} m away"
    )
    if R_t is not None:
        reason += f", orientation off by {np.linalg.norm(r[3:]) / W_ROT:.3g} rad"
    raise SpecError(field, reason)


def solve_path_ik(
    arm,
    points: np.ndarray,
    rpy=None,
    seed=None,
    field: str = "trajectory.points",
) -> np.ndarray:
    """IK of successive targets, each seeded with the previous solution (one branch)."""
    out = []
    prev = seed
    for i, p in enumerate(points):
        restarts = FIRST_RESTARTS if prev is None else PATH_RESTARTS
        q = solve_ik(arm, p, None if rpy is None else rpy[i], prev, f"{field}.{i}", restarts=restarts)
        out.append(q)
        prev = q
    return np.array(out)
