"""The NLP rows of the structural and thermal limits: the flange wrench and the RMS torque
(docs/payloads.md, "Structural and thermal limits"; the limits: :mod:`app.solver.problem.load_limits`).

In the NLP (rows only when a limit is set; :func:`limit_groups` from ``Transcription._build``,
:func:`limit_bounds` from ``stage_bounds``, both from the transcription's layout):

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
deployed run inside the limit. On the as-deployed run,
:func:`app.solver.verify.utilisation.utilisation_rows` measures the same
quantities with code that shares nothing with these expressions (a numpy closed form of the planar
chain, pinocchio's kinematics for urdf arms; the independent plant's accelerations).
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from app.solver.nlp.intervals import intervals
from app.solver.nlp.layout import Layout, Rows, Symbols
from app.solver.nlp.structured import SummedGroup, ones_column, select_columns
from app.solver.problem.build import Problem
from app.solver.problem.load_limits import LoadLimits, load_limits_of

if TYPE_CHECKING:
    from app.solver.nlp.stage import NlpResult, StageSettings

ACTIVE = 1.0 - 2e-4  # a squared row at or above this (margin 0) binds: |value| within 1e-4 of its limit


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


def limit_groups(layout: Layout, p: Problem, sym: Symbols) -> tuple[list, LoadLimits, np.ndarray]:
    """The ``flange`` point group and the ``rms`` summed group of the job's limits (none without),
    the limits they bound and the flange points' times (s; empty without flange limits)."""
    lim = load_limits_of(p.spec, p.dof)
    groups: list = []
    n = layout.n
    iq, iqd, imp = layout.ix[:, :n], layout.ix[:, n:], np.full((1, 1), layout.imp)
    flange_times = np.zeros(0)
    if lim.force is not None or lim.moment is not None:
        col = layout.grid.colloc
        taus = np.unique(np.concatenate([col.tau, col.between_nodes(1), [1.0]]))
        W, dW, count = layout.element_point_maps(taus)
        flange_times = ((np.arange(layout.N)[:, None] + taus[None, :]) * layout.grid.h).ravel()
        F, M = tool_wrench(p.arm, sym.q, sym.qd, sym.qdd, sym.m)
        out = []
        if lim.force is not None:
            out.append(ca.sumsqr(F) / lim.force**2)
        if lim.moment is not None:
            out.append(ca.sumsqr(M) / lim.moment**2)
        z = ca.vertcat(sym.q, sym.qd, sym.qdd, sym.m)
        Ff = ca.Function("flange", [z, sym.none], [ca.vertcat(*out)])
        groups.append(layout.group("flange", Ff, [(W, iq), (W, iqd), (dW, iqd), (ones_column(count), imp)], count))
    joints = lim.rated_joints
    if len(joints):
        hold_flag = ca.SX.sym("hold")
        G = p.arm.gravity_torque(sym.q, sym.m)
        sq = (1.0 - hold_flag) * sym.tau**2 + hold_flag * G**2
        scale = ca.DM(1.0 / lim.rated[joints] ** 2)
        Fr = ca.Function("rms", [sym.z_env, hold_flag], [scale * sq[joints.tolist()]])
        wq = np.concatenate([np.tile(layout.grid.colloc.quadrature, layout.N) * layout.grid.h, [0.0]])
        columns = np.arange(layout.ncol)
        weights = lim.duty * wq / p.reference.duration
        flags = np.zeros(layout.ncol)
        if lim.duty < 1.0:  # the held final pose: x_f's column again, as a static hold
            columns = np.concatenate([columns, [layout.nodes]])
            weights = np.concatenate([weights, [1.0 - lim.duty]])
            flags = np.concatenate([flags, [1.0]])
        s = select_columns(columns, layout.ncol)
        parts = [(s, iq), (s, iqd), (s, layout.iv), (ones_column(len(columns)), imp)]
        points = layout.group("rms_points", Fr, parts, len(columns), flags[None, :])
        groups.append(SummedGroup("rms", points, weights))
    return groups, lim, flange_times


def limit_bounds(layout: Layout, rows: Rows, settings: StageSettings, lbg: np.ndarray, ubg: np.ndarray) -> None:
    """The stage's bounds of ``flange`` and ``rms`` (in place): ``(1 - margin)^2`` above."""
    margin = np.broadcast_to(np.asarray(settings.torque_margin, dtype=float), (layout.n,))
    if "flange" in rows.slices:
        sl = rows.slices["flange"]
        lbg[sl], ubg[sl] = -np.inf, (1.0 - float(np.max(margin))) ** 2
    if "rms" in rows.slices:
        sl = rows.slices["rms"]
        lbg[sl], ubg[sl] = -np.inf, (1.0 - margin[rows.load_limits.rated_joints]) ** 2


def binding_intervals(layout: Layout, rows: Rows, bound: NlpResult) -> list:
    """The limits active at the open-loop capacity (``bound``, margin 0): ``flange force limit`` and
    ``flange moment limit`` (joint = the last, the flange's) over the intervals where they bind,
    ``RMS torque limit`` of a joint over the whole motion."""
    found: list = []
    lim = rows.load_limits
    if lim.empty:
        return found
    values = _group_values(rows)
    if "flange" in values:
        v = np.asarray(values["flange"](bound.w)).ravel()
        names = [k for k, on in (("flange force limit", lim.force), ("flange moment limit", lim.moment)) if on]
        v = v.reshape(-1, len(names))
        for i, name in enumerate(names):
            found += intervals(rows.flange_times, v[:, i] >= ACTIVE, name, layout.n - 1)
    if "rms" in values:
        v = np.asarray(values["rms"](bound.w)).ravel()
        for j, value in zip(lim.rated_joints, v, strict=True):
            if value >= ACTIVE:
                found += intervals(np.array([0.0, layout.grid.duration]), np.ones(2, bool), "RMS torque limit", j)
    return found


def _group_values(rows: Rows) -> dict[str, ca.Function]:
    wanted = [gr for name, gr in rows.groups.items() if name in ("flange", "rms")]
    return {gr.name: ca.Function(gr.name, [rows.w], [gr.value(rows.w)]) for gr in wanted}
