"""Structural and thermal limits: the flange wrench and the RMS torque (docs/payloads.md,
"Structural and thermal limits"; the job fields in :mod:`app.schemas.load_limits`).

In the NLP (rows only when a limit is set; :func:`limit_groups` from ``Transcription._build``,
:func:`limit_bounds` from ``stage_bounds``):

* ``flange``: at every element's nodes and between them (the points of the envelope checks),
  ``|F|^2 / F_max^2`` and ``|M|^2 / M_max^2`` of the payload body, ``F = m_p (a_c - g)`` (N, base
  frame: what the flange applies to the payload; the payload loads the flange with its negative)
  and the moment about the tool point. Planar arms (:func:`planar_wrench`): the in-plane force and
  the moment normal to the plane ``M = m_p izz alpha + r_c x F`` (N m, counter-clockwise positive),
  ``a_c`` from the arm's own tool-point function (its Jacobian and ``jtimes`` for ``J qdd + Jdot
  qdot``), ``alpha`` and ``omega`` the last link's absolute rates (the sums of the joint rates).
  urdf and library arms (:func:`spatial_wrench`): 3-D, from the tool link's pose function;
* ``rms``: one summed row per joint with a ``rated_torque``, ``(d mean_t tau^2 + (1 - d)
  G(q(t_f))^2) / rated^2`` with the collocation quadrature for the mean (the running cost's) and
  the static torque of the final column for the hold; ``tau`` is the commanded joint torque and
  ``rated`` the joint-side rating ``gear_ratio x rated_torque``.

Both are bounded by ``(1 - margin)^2`` with the stage's torque margin (fraction; per joint for
``rms``, the largest for ``flange``), the pipeline's margin logic: the design stages keep the
deployed run inside the limit. On the as-deployed run, :func:`utilisation_rows` measures the same
quantities with code that shares nothing with these expressions (a numpy closed form of the planar
chain, pinocchio's kinematics for urdf arms; the independent plant's accelerations).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from app.solver.errors import SpecError
from app.solver.nlp.held_envelope import element_point_maps
from app.solver.nlp.structured import SummedGroup, ones_column, select_columns
from app.solver.robots.arms import PayloadBody

if TYPE_CHECKING:
    from app.solver.nlp.stage import NlpResult, StageSettings
    from app.solver.nlp.transcription import Transcription
    from app.solver.problem.build import Problem

ACTIVE = 1.0 - 2e-4  # a squared row at or above this (margin 0) binds: |value| within 1e-4 of its limit
REFERENCE_RMS_SLACK = 1.05  # refuse a rating the bare arm's reference motion already exceeds by more
ROW_TOLERANCE = 1e-6  # a utilisation row fails when worst > limit (1 + this)


@dataclass(frozen=True)
class LoadLimits:
    """The job's limits in solver units: ``force`` (N) and ``moment`` (N m) at the tool point, or
    None; ``rated`` (n,) the joint-side continuous ratings ``gear_ratio x rated_torque`` (N m, NaN:
    no rating); ``duty`` the duty cycle in (0, 1]."""

    force: float | None
    moment: float | None
    rated: np.ndarray
    duty: float

    @property
    def rated_joints(self) -> np.ndarray:
        """0-based joints with a rating."""
        return np.flatnonzero(np.isfinite(self.rated))

    @property
    def empty(self) -> bool:
        return self.force is None and self.moment is None and not len(self.rated_joints)


def load_limits_of(problem: Problem) -> LoadLimits:
    spec = problem.spec
    tool = spec.tool_limits
    rated = np.full(problem.dof, np.nan)
    for i, a in enumerate(spec.actuators or []):
        if i < problem.dof and a.rated_torque is not None:
            rated[i] = a.gear_ratio * a.rated_torque
    return LoadLimits(
        force=None if tool is None else tool.force,
        moment=None if tool is None else tool.moment,
        rated=rated,
        duty=float(spec.duty_cycle),
    )


def check_limits(problem: Problem) -> None:
    """Refuse a rating the payload-free arm already exceeds along the reference motion by more than
    :data:`REFERENCE_RMS_SLACK` (raises :class:`SpecError` naming ``actuators.<i>.rated_torque``;
    the band lets the motion move a little, so a closer call is left to the NLP, which then reports
    the job infeasible). Flange limits need no check: the wrench is proportional to the payload, so
    a zero payload always meets them."""
    lim = load_limits_of(problem)
    joints = lim.rated_joints
    if not len(joints):
        return
    ref = problem.reference
    t = np.linspace(0.0, ref.duration, 401)
    q, qd, qdd = ref.sample(t)
    tau = np.asarray(problem.arm.inverse_dynamics.map(len(t))(q.T, qd.T, qdd.T, 0.0)).T
    q_end = ref.x_goal[: problem.dof] if ref.kind == "point-to-point" else q[-1]
    hold = np.asarray(problem.arm.gravity_torque(q_end, 0.0)).ravel()
    rms = rms_of(t, tau, hold, lim.duty)
    for j in joints:
        if rms[j] > REFERENCE_RMS_SLACK * lim.rated[j]:
            raise SpecError(
                f"actuators.{j}.rated_torque",
                f"the arm without payload already needs an RMS torque of {rms[j]:.4g} N m at joint {j + 1} along the "
                f"reference motion (duty cycle {lim.duty:g}), above gear_ratio x rated_torque = {lim.rated[j]:.4g} N m",
            )


def rms_of(t: np.ndarray, tau: np.ndarray, hold: np.ndarray, duty: float) -> np.ndarray:
    """RMS torque per joint (N m) over a duty cycle: trapezoid mean of ``tau`` (T, n) over ``t``
    (s), then ``sqrt(d mean + (1 - d) hold^2)``."""
    span = max(float(t[-1] - t[0]), 1e-12)
    mean = np.trapezoid(tau**2, t, axis=0) / span
    return np.sqrt(duty * mean + (1.0 - duty) * np.asarray(hold, dtype=float) ** 2)


# ---------------------------------------------------------------------------- NLP rows
def planar_wrench(arm: Any, q: ca.SX, qd: ca.SX, qdd: ca.SX, m: ca.SX) -> tuple[ca.SX, ca.SX]:
    """(F (2,), M) of the payload body on a planar arm, symbolic (module docstring)."""
    tool = arm.tool_position(q)
    J = ca.jacobian(tool, q)
    a_tool = J @ qdd + ca.jtimes(J @ qd, q, qd)
    phi, omega, alpha = ca.sum1(q), ca.sum1(qd), ca.sum1(qdd)
    e = ca.vertcat(ca.cos(phi), ca.sin(phi))
    perp = ca.vertcat(-e[1], e[0])
    body = arm.payload
    r = body.com[0] * e + body.com[1] * perp
    a_c = a_tool + alpha * ca.vertcat(-r[1], r[0]) - omega**2 * r
    F = m * (a_c + ca.vertcat(0.0, arm.gravity))
    M = m * body.inertia[2] * alpha + (r[0] * F[1] - r[1] * F[0])
    return F, M


def spatial_wrench(arm: Any, q: ca.SX, qd: ca.SX, qdd: ca.SX, m: ca.SX) -> tuple[ca.SX, ca.SX]:
    """(F (3,), M (3,)) of the payload body on a urdf or library arm, root-frame axes, symbolic:
    the tool link's pose ``H(q)`` gives the body's centre of mass ``p_c = p_tool + R com`` and the
    link's rates, ``skew(omega) = Rdot R'``, ``alpha = d omega / dt``; ``F = m (a_c - g)`` and the
    moment about the tool point ``M = I_w alpha + omega x I_w omega + (R com) x F``, ``I_w = m R I R'``."""
    H = arm.tool_pose(q)
    R = H[:3, :3]
    p_tool = H[:3, 3] + R @ ca.DM(arm.payload_offset)
    body = arm.payload
    r = R @ ca.DM(body.com)
    p_c = p_tool + r
    J = ca.jacobian(p_c, q)
    a_c = J @ qdd + ca.jtimes(J @ qd, q, qd)
    Rdot = ca.reshape(ca.jtimes(ca.vec(R), q, qd), 3, 3)
    W = Rdot @ R.T
    omega = ca.vertcat(W[2, 1], W[0, 2], W[1, 0])
    alpha = ca.jtimes(omega, q, qd) + ca.jtimes(omega, qd, qdd)
    I_w = m * (R @ ca.DM(body.inertia_matrix) @ R.T)
    F = m * (a_c - ca.DM(arm.gravity))
    M = I_w @ alpha + ca.cross(omega, I_w @ omega) + ca.cross(r, F)
    return F, M


def tool_wrench(arm: Any, q: ca.SX, qd: ca.SX, qdd: ca.SX, m: ca.SX) -> tuple[ca.SX, ca.SX]:
    """The flange wrench of any arm: :func:`planar_wrench` or :func:`spatial_wrench`."""
    return spatial_wrench(arm, q, qd, qdd, m) if hasattr(arm, "tool_pose") else planar_wrench(arm, q, qd, qdd, m)


def limit_groups(tr: Transcription, sym: Any) -> list:
    """The ``flange`` point group and the ``rms`` summed group of the job's limits (none without)."""
    lim = load_limits_of(tr.p)
    tr.load_limits = lim
    groups: list = []
    n = tr.n
    iq, iqd, imp = tr.ix[:, :n], tr.ix[:, n:], np.full((1, 1), tr.imp)
    if lim.force is not None or lim.moment is not None:
        col = tr.grid.colloc
        taus = np.unique(np.concatenate([col.tau, col.between_nodes(1), [1.0]]))
        W, dW, count = element_point_maps(tr, taus)
        tr.flange_times = ((np.arange(tr.N)[:, None] + taus[None, :]) * tr.grid.h).ravel()
        F, M = tool_wrench(tr.p.arm, sym.q, sym.qd, sym.qdd, sym.m)
        out = []
        if lim.force is not None:
            out.append(ca.sumsqr(F) / lim.force**2)
        if lim.moment is not None:
            out.append(ca.sumsqr(M) / lim.moment**2)
        z = ca.vertcat(sym.q, sym.qd, sym.qdd, sym.m)
        Ff = ca.Function("flange", [z, sym.none], [ca.vertcat(*out)])
        groups.append(tr._group("flange", Ff, [(W, iq), (W, iqd), (dW, iqd), (ones_column(count), imp)], count))
    joints = lim.rated_joints
    if len(joints):
        hold_flag = ca.SX.sym("hold")
        G = tr.p.arm.gravity_torque(sym.q, sym.m)
        sq = (1.0 - hold_flag) * sym.tau**2 + hold_flag * G**2
        scale = ca.DM(1.0 / lim.rated[joints] ** 2)
        Fr = ca.Function("rms", [sym.z_env, hold_flag], [scale * sq[joints.tolist()]])
        wq = np.concatenate([np.tile(tr.grid.colloc.quadrature, tr.N) * tr.grid.h, [0.0]])
        columns = np.arange(tr.ncol)
        weights = lim.duty * wq / tr.p.reference.duration
        flags = np.zeros(tr.ncol)
        if lim.duty < 1.0:  # the held final pose: x_f's column again, as a static hold
            columns = np.concatenate([columns, [tr.nodes]])
            weights = np.concatenate([weights, [1.0 - lim.duty]])
            flags = np.concatenate([flags, [1.0]])
        s = select_columns(columns, tr.ncol)
        parts = [(s, iq), (s, iqd), (s, tr.iv), (ones_column(len(columns)), imp)]
        points = tr._group("rms_points", Fr, parts, len(columns), flags[None, :])
        groups.append(SummedGroup("rms", points, weights))
    return groups


def limit_bounds(tr: Transcription, settings: StageSettings, lbg: np.ndarray, ubg: np.ndarray) -> None:
    """The stage's bounds of ``flange`` and ``rms`` (in place): ``(1 - margin)^2`` above."""
    margin = np.broadcast_to(np.asarray(settings.torque_margin, dtype=float), (tr.n,))
    if "flange" in tr.slices:
        sl = tr.slices["flange"]
        lbg[sl], ubg[sl] = -np.inf, (1.0 - float(np.max(margin))) ** 2
    if "rms" in tr.slices:
        sl = tr.slices["rms"]
        lbg[sl], ubg[sl] = -np.inf, (1.0 - margin[tr.load_limits.rated_joints]) ** 2


def binding_intervals(tr: Transcription, bound: NlpResult) -> list:
    """The limits active at the open-loop capacity (``bound``, margin 0): ``flange force limit`` and
    ``flange moment limit`` (joint = the last, the flange's) over the intervals where they bind,
    ``RMS torque limit`` of a joint over the whole motion."""
    from app.solver.report import intervals

    rows: list = []
    lim = getattr(tr, "load_limits", None)
    if lim is None or lim.empty:
        return rows
    values = _group_values(tr)
    if "flange" in values:
        v = np.asarray(values["flange"](bound.w)).ravel()
        names = [k for k, on in (("flange force limit", lim.force), ("flange moment limit", lim.moment)) if on]
        v = v.reshape(-1, len(names))
        for i, name in enumerate(names):
            rows += intervals(tr.flange_times, v[:, i] >= ACTIVE, name, tr.n - 1)
    if "rms" in values:
        v = np.asarray(values["rms"](bound.w)).ravel()
        for j, value in zip(lim.rated_joints, v, strict=True):
            if value >= ACTIVE:
                rows += intervals(np.array([0.0, tr.p.reference.duration]), np.ones(2, bool), "RMS torque limit", j)
    return rows


def _group_values(tr: Transcription) -> dict[str, ca.Function]:
    w = tr.structured.w
    wanted = [gr for gr in tr.structured.groups if gr.name in ("flange", "rms")]
    return {gr.name: ca.Function(gr.name, [w], [gr.value(w)]) for gr in wanted}


# ---------------------------------------------------------------------------- as deployed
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
    from app.solver.verify.plants import forward_dynamics_many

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
