"""Static-holding payload bound: the heaviest payload the arm can hold at rest in every
configuration of the path (torque envelope at zero speed is [-tau_s, tau_s]).

Gravity torques are affine in the payload, ``G(q, m) = G0(q) + m Gp(q)``, so the bound is a
minimum of ratios. For point-to-point motions only the start and goal (held at rest) count.
``None`` when gravity is zero (no static limit).
"""

from __future__ import annotations

import numpy as np

from app.solver.problem.build import Problem


def static_dlcc(problem: Problem, samples: int = 401) -> float | None:
    arm = problem.arm
    if not np.any(np.asarray(arm.gravity, dtype=float)):  # a float (planar) or a vector (urdf)
        return None
    if problem.reference.kind == "point-to-point":
        q = np.vstack([problem.reference.x0[: arm.dof], problem.reference.x_goal[: arm.dof]])
    else:
        q, _, _ = problem.reference.sample(np.linspace(0.0, problem.reference.duration, samples))
    G = arm.gravity_torque.map(len(q))
    g0 = np.asarray(G(q.T, 0.0)).T
    gp = np.asarray(G(q.T, 1.0)).T - g0
    ts = problem.stall[None, :]
    if np.any(np.abs(g0) > ts):
        return 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        m_up = np.where(gp > 1e-12, (ts - g0) / gp, np.inf)
        m_dn = np.where(gp < -1e-12, (-ts - g0) / gp, np.inf)
    m = float(min(m_up.min(), m_dn.min()))
    return m if np.isfinite(m) else None
