"""The as-deployed run's utilisation rows (the verification's ``utilisation``): peak torque, and
with the job's limits the RMS torque and the flange wrench (docs/payloads.md, "Structural and
thermal limits").

The same quantities the NLP bounds (:mod:`app.solver.nlp.load_rows`), measured with code that
shares nothing with those expressions: a numpy closed form of the planar chain, pinocchio's
kinematics for urdf arms, the independent plant's accelerations.
"""
from __future__ import annotations

from functools import lru_cache
from typing import Any

import numpy as np

from app.solver.problem.load_limits import LoadLimits
from app.solver.robots.arms import PayloadBody
from app.solver.verify.plants import forward_dynamics_many

ROW_TOLERANCE = 1e-6  # a utilisation row fails when worst > limit (1 + this)


def planar_wrench_numeric(robot: dict[str, Any], q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                          m: float) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """(F (T, 2) N, M (T,) N m) of the payload body of a planar robot document at rows of q, qd,
    qdd (T, n): the closed form of the chain's point accelerations, no CasADi (module docstring)."""
    links = robot["links"]
    g = float(robot.get("gravity", 9.81))
    body = robot.get("payload_body") or {}
    cx, cy = ((body.get("com") or [0.0, 0.0]) + [0.0, 0.0])[:2]
    izz = float(body.get("inertia") or 0.0)
    T = q.shape[0]
    acc = np.zeros((T, 2))
    phi = np.zeros(T)
    om = np.zeros(T)
    al = np.zeros(T)
    for i, lk in enumerate(links):
        phi, om, al = phi + q[:, i], om + qd[:, i], al + qdd[:, i]
        e = np.stack([np.cos(phi), np.sin(phi)], axis=1)
        perp = np.stack([-e[:, 1], e[:, 0]], axis=1)
        acc = acc + float(lk["length"]) * (al[:, None] * perp - (om**2)[:, None] * e)
    r = cx * e + cy * perp
    a_c = acc + al[:, None] * np.stack([-r[:, 1], r[:, 0]], axis=1) - (om**2)[:, None] * r
    F = m * (a_c + np.array([0.0, g]))
    M = m * izz * al + (r[:, 0] * F[:, 1] - r[:, 1] * F[:, 0])
    return F, M


@lru_cache(maxsize=8)
def _pinocchio_tool(urdf: str, joints: tuple[str, ...], tool: str) -> tuple[Any, list[Any], int, Any]:
    """The URDF's pinocchio model, its listed joints, the tool link's parent joint and placement."""
    import pinocchio as pin

    model = pin.buildModelFromXML(urdf)
    frame = model.frames[model.getFrameId(tool)]
    return model, [model.joints[model.getJointId(j)] for j in joints], frame.parentJoint, frame.placement


def spatial_wrench_numeric(robot: dict[str, Any], q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                           m: float) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """(F (T, 3) N, M (T, 3) N m) of the payload body of a urdf robot document at rows of q, qd, qdd:
    pinocchio's forward kinematics of the tool link's joint (spatial velocity and acceleration),
    the body's Newton-Euler wrench ``Y (a - g) + v x* Y v`` there, moved to the tool point. Axes:
    the joint's frame (the magnitudes are what the limits bound)."""
    import pinocchio as pin

    model, joints, jid, placement = _pinocchio_tool(robot["urdf"], tuple(robot["joints"]), robot["tool"])
    data = model.createData()
    body = PayloadBody.from_document(robot.get("payload_body"), planar=False)
    offset = np.asarray(robot.get("payload_offset") or (0.0, 0.0, 0.0), dtype=float)
    p_tool = placement.act(offset)
    Rp = placement.rotation
    Y = pin.Inertia(float(m), placement.act(offset + np.asarray(body.com)), float(m) * Rp @ body.inertia_matrix @ Rp.T)
    g = np.asarray(robot.get("gravity", (0.0, 0.0, -9.81)), dtype=float)
    F, M = np.zeros((len(q), 3)), np.zeros((len(q), 3))
    for k in range(len(q)):
        cfg, vel, acc = np.zeros(model.nq), np.zeros(model.nv), np.zeros(model.nv)
        for i, jm in enumerate(joints):
            if jm.nq == 2:
                cfg[jm.idx_q], cfg[jm.idx_q + 1] = np.cos(q[k, i]), np.sin(q[k, i])
            else:
                cfg[jm.idx_q] = q[k, i]
            vel[jm.idx_v], acc[jm.idx_v] = qd[k, i], qdd[k, i]
        pin.forwardKinematics(model, data, cfg, vel, acc)
        v, a = data.v[jid], data.a[jid]
        g_local = data.oMi[jid].rotation.T @ g
        f = Y * pin.Motion(a.linear - g_local, a.angular) + v.cross(Y * v)
        F[k] = f.linear
        M[k] = f.angular - np.cross(p_tool, f.linear)
    return F, M


def _row(quantity: str, joint: int | None, worst: float, limit: float | None, unit: str) -> dict[str, Any]:
    ratio = None if limit is None or limit <= 0 else float(worst / limit)
    return {"quantity": quantity, "joint": joint, "worst": float(worst), "limit": limit, "ratio": ratio, "unit": unit}


def utilisation_rows(
    sim: Any, robot: dict[str, Any], plant: Any, payload: float, limits: LoadLimits | None, gear: np.ndarray
) -> list[dict[str, Any]]:
    """The as-deployed run's rows (the verification's ``utilisation``): ``peak torque`` per joint
    (the largest |tau| / envelope bound at the speed, limit = that bound), and with ``limits``
    ``RMS torque`` per rated joint (the held torque's exact mean square, the duty-cycle rule with
    the plant's static torque at q(t_f); limit ``gear x rated``), ``flange force`` and ``flange
    moment`` (the worst over every point, with the accelerations of the plant under the torque
    held before and after the point)."""
    if len(sim.t) < 2:
        return []
    n = sim.u.shape[1]
    rows = []
    side = np.where(sim.u >= 0.0, sim.u_max, -sim.u_min)
    ratio = np.abs(sim.u) / np.maximum(side, 1e-12)
    for j in range(n):
        k = int(np.argmax(ratio[:, j]))
        rows.append(_row("peak torque", j + 1, abs(sim.u[k, j]), float(side[k, j]), "N m"))
    if limits is None or limits.empty:
        return rows
    q, qd = sim.x[:, :n], sim.x[:, n:]
    joints = limits.rated_joints
    if len(joints):
        dt = np.diff(sim.t)
        span = float(sim.t[-1] - sim.t[0])
        mean = np.sum(sim.u[1:] ** 2 * dt[:, None], axis=0) / span  # held torque: constant over each step
        q_end = q[-1]
        hold = -plant.mass_matrix(q_end, payload) @ plant.forward_dynamics(q_end, np.zeros(n), np.zeros(n), payload)
        rms = np.sqrt(limits.duty * mean + (1.0 - limits.duty) * hold**2)
        for j in joints:
            rows.append(_row("RMS torque", int(j) + 1, rms[j], float(limits.rated[j]), "N m"))
    if limits.force is not None or limits.moment is not None:
        worst_f, worst_m = 0.0, 0.0
        wrench = planar_wrench_numeric if robot.get("type") == "planar" else spatial_wrench_numeric
        for u in (sim.u, np.vstack([sim.u[1:], sim.u[-1:]])):  # the torque held before / after each point
            qdd = forward_dynamics_many(plant, q, qd, u, payload)
            F, M = wrench(robot, q, qd, qdd, payload)
            worst_f = max(worst_f, float(np.max(np.linalg.norm(F, axis=1))))
            worst_m = max(worst_m, float(np.max(np.linalg.norm(np.reshape(M, (len(q), -1)), axis=1))))
        if limits.force is not None:
            rows.append(_row("flange force", None, worst_f, limits.force, "N"))
        if limits.moment is not None:
            rows.append(_row("flange moment", None, worst_m, limits.moment, "N m"))
    return rows


def apply_row_limits(fig: dict[str, Any]) -> None:
    """``passed`` False (and a ``message``) when a utilisation row's worst exceeds its limit by more
    than :data:`ROW_TOLERANCE` relative. ``peak torque`` rows are left to the envelope check, which
    already decides them with the job's ``torque_tolerance`` allowance."""
    over = [
        r for r in fig.get("utilisation") or []
        if r["limit"] is not None and r["quantity"] != "peak torque" and r["worst"] > r["limit"] * (1 + ROW_TOLERANCE)
    ]  # fmt: skip
    if not over:
        return
    fig["passed"] = False
    words = "; ".join(_row_words(r) for r in over)
    fig["message"] = (fig.get("message") + "; " if fig.get("message") else "") + "over a limit: " + words


def _row_words(r: dict[str, Any]) -> str:
    joint = "" if r["joint"] is None else f" joint {r['joint']}"
    return f"{r['quantity']}{joint} {r['worst']:.4g} > {r['limit']:.4g} {r['unit']}"
