"""The NLP rows of the joint acceleration, jerk and torque-rate limits (``motion_limits``,
docs/motion-limits.md; the limits themselves: :mod:`app.solver.problem.motion_limits`).

Limits per joint (``None``: no limit, and then no row is built at all, so a job without limits
has exactly the NLP it had before). Units: rad/s^2, rad/s^3, N m/s.

The state polynomials of the collocation: ``qdot`` of element i is a polynomial in
``tau = (t - t_i) / h``, so ``qddot = dqdot/dt`` and ``jerk = d^2 qdot/dt^2`` are linear in the
decision vector (affine groups). They are bounded at every element's own nodes (its start,
its roots and, Legendre, its end: both sides of every element boundary) and at the points
between nodes where the envelope is checked (``CHECKS_PER_INTERVAL``):

* ``acc``: ``|qddot| <= A (1 - margin)``;
* ``jerk``: ``|d qddot/dt| <= J (1 - margin)``, and ``jerk_jump`` at each inner element
  boundary ``t_b``. ``qdot`` is only C0 there, so the NLP's acceleration may jump; the tables'
  feedforward is the inverse dynamics along the state polynomial, so the deployed torque, and with
  it the plant's acceleration, takes that jump within one tick (rate f). The controller-rate
  finite difference across it is then a convex combination of ``jump f + jerk`` of the two sides,
  so the conservative treatment bounds both: ``|(qddot+ - qddot-) f + jerk(t_b-)| <= J (1 - m)``
  and the same with ``jerk(t_b+)``;
* ``torque_rate``: open-loop (the family every sampled design uses), the rate of that
  feedforward ``ID(q, qdot, qddot)``: ``d ID/dt`` along ``(qdot, qddot, jerk)`` inside the
  elements (``ca.jtimes``, a point group) and ``torque_rate_jump``: ``D(q) (qddot+ - qddot-) f +
  d ID/dt`` of either side at the boundaries (the NLP's torque variable ``tau_s v`` is not what
  the tables apply between roots, so bounding ``dv/dt`` would not bound the deployed rate);
  Galerkin, the law ``tau(q, qdot, v, m_p)`` is what ships, and ``d tau/dt`` is its directional
  derivative along ``(qdot, qddot, dv/dt)`` (``ca.jtimes``).

Torque-rate rows are scaled by the stall torque (``d v/dt``, 1/s). The bounds come per stage from
:func:`motion_bounds` with ``StageSettings.motion_margin`` (a fraction of each limit: 0 at the
bound, the design loop's own for the designs). :func:`binding_rows` says what binds at a solve.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np
import scipy.sparse as sps

from app.solver.nlp.intervals import MAX_BINDING_INTERVALS, intervals
from app.solver.nlp.layout import Layout, Rows, Symbols
from app.solver.nlp.structured import AffineGroup, PointGroup, affine, identity_function, ones_column
from app.solver.problem.build import Problem
from app.solver.problem.motion_limits import GROUPS, QUANTITIES, MotionLimits

if TYPE_CHECKING:
    from app.solver.nlp.stage import NlpResult, StageSettings

BINDING_RTOL = 1e-4  # a row within this of its limit, with a non-zero multiplier, binds


def _maps(layout: Layout, taus: np.ndarray) -> tuple[sps.csr_matrix, sps.csr_matrix, sps.csr_matrix]:
    """Value, first and second time-derivative maps from the node columns to ``taus`` of every
    element (element-major)."""
    N, K1, ncol, h = layout.N, layout.K1, layout.ncol, layout.grid.h
    col = layout.grid.colloc
    blocks = (col.basis_at(taus), col.basis_derivative_at(taus) / h, col.basis_second_derivative_at(taus) / h**2)
    out = []
    for B in blocks:
        M = sps.lil_matrix((N * len(taus), ncol))
        for i in range(N):
            M[i * len(taus) : (i + 1) * len(taus), i * K1 : (i + 1) * K1] = B
        out.append(M.tocsr())
    return out[0], out[1], out[2]


def check_taus(layout: Layout, per_interval: int) -> np.ndarray:
    """The points of every element where the limits are bounded: its nodes, its end and
    ``per_interval`` points between consecutive nodes (sorted, in [0, 1])."""
    col = layout.grid.colloc
    return np.unique(np.concatenate([col.tau, [1.0], col.between_nodes(per_interval)]))


def motion_limit_groups(
    layout: Layout, p: Problem, sym: Symbols, per_interval: int
) -> tuple[list, dict[str, np.ndarray]]:
    """The rows of the limits the job sets (none without limits) and the time (s) of every point
    of each group, by group."""
    limits: MotionLimits = p.motion_limits
    motion_times: dict[str, np.ndarray] = {}
    if limits.empty:
        return [], motion_times
    n, N, h = layout.n, layout.N, layout.grid.h
    taus = check_taus(layout, per_interval)
    W, dW, ddW = _maps(layout, taus)
    count = W.shape[0]
    times = ((np.arange(N)[:, None] + taus[None, :]) * h).ravel()
    iqd = layout.ix[:, n:]
    groups = []
    if limits.acceleration is not None:
        groups.append(affine(layout.group("acc", identity_function(n), [(dW, iqd)], count)))
        motion_times["acc"] = times
    rate = float(p.spec.controller.rate_hz)
    last = len(taus) - 1
    inner = np.arange(N - 1)
    # across boundary i + 1 (time t_b): the rows of its left side (end of element i) and right side
    # (start of element i + 1) in the maps, and the jump of qddot there (right minus left)
    left, right = inner * len(taus) + last, (inner + 1) * len(taus)
    jump = (dW[right] - dW[left]).tocsr()
    if limits.jerk is not None:
        groups.append(affine(layout.group("jerk", identity_function(n), [(ddW, iqd)], count)))
        motion_times["jerk"] = times
        if N > 1:
            tick_jerk = sps.vstack([rate * jump + ddW[left], rate * jump + ddW[right]]).tocsr()
            groups.append(affine(layout.group("jerk_jump", identity_function(n), [(tick_jerk, iqd)], 2 * (N - 1))))
            motion_times["jerk_jump"] = np.tile((inner + 1) * h, 2)
    if limits.torque_rate is not None:
        if layout.family == "open-loop":
            groups += _feedforward_torque_rate(layout, p.arm, sym, (W, dW, ddW), count, (left, right), rate)
            if N > 1:
                motion_times["torque_rate_jump"] = np.repeat((inner + 1) * h, 2)  # both sides per point
        else:
            groups.append(_galerkin_torque_rate(layout, sym, W, dW, count))
        motion_times["torque_rate"] = times
    return groups, motion_times


def _feedforward_torque_rate(
    layout: Layout,
    arm: Any,
    sym: Symbols,
    maps: tuple[sps.csr_matrix, sps.csr_matrix, sps.csr_matrix],
    count: int,
    sides: tuple[np.ndarray, np.ndarray],
    rate: float,
) -> list[PointGroup]:
    """Open-loop family: the tables ship the inverse dynamics along the state polynomial as the
    feedforward (:func:`controllers.feedforward`), so its rate is what the drive sees: inside the
    elements ``d ID/dt`` along ``(qdot, qddot, jerk)`` (``ca.jtimes``); at a boundary the
    acceleration jump makes the feedforward jump by ``D(q) (qddot+ - qddot-)``, which a held
    torque takes within one tick, so the tick across it changes the torque by a convex combination
    of ``jump f + d ID/dt`` of either side: both are bounded. Per stall torque."""
    n = layout.n
    W, dW, ddW = maps
    q, qd, qdd, m, none = sym.q, sym.qd, sym.qdd, sym.m, sym.none
    jerk = ca.SX.sym("jerk", n)
    stall = ca.DM(layout.stall)

    def id_rate(a: ca.SX, j: ca.SX) -> ca.SX:
        return ca.jtimes(arm.inverse_dynamics(q, qd, a, m), ca.vertcat(q, qd, a), ca.vertcat(qd, a, j))

    F = ca.Function("torque_rate", [ca.vertcat(q, qd, qdd, jerk, m), none], [id_rate(qdd, jerk) / stall])
    iq, iqd, imp = layout.ix[:, :n], layout.ix[:, n:], np.full((1, 1), layout.imp)
    parts = [(W, iq), (W, iqd), (dW, iqd), (ddW, iqd), (ones_column(count), imp)]
    groups = [layout.group("torque_rate", F, parts, count)]
    left, right = sides
    nb = len(left)
    if nb:
        a_l, a_r, j_l, j_r = (ca.SX.sym(s, n) for s in ("qdd_l", "qdd_r", "jerk_l", "jerk_r"))
        step = rate * (arm.mass_matrix(q, m) @ (a_r - a_l))
        expr = ca.vertcat(step + id_rate(a_l, j_l), step + id_rate(a_r, j_r)) / ca.vertcat(stall, stall)
        F_jump = ca.Function("torque_rate_jump", [ca.vertcat(q, qd, a_l, a_r, j_l, j_r, m), none], [expr])
        jump_parts = [(W[left], iq), (W[left], iqd), (dW[left], iqd), (dW[right], iqd), (ddW[left], iqd),
                      (ddW[right], iqd), (ones_column(nb), imp)]  # fmt: skip
        groups.append(layout.group("torque_rate_jump", F_jump, jump_parts, nb))
    return groups


def _galerkin_torque_rate(
    layout: Layout, sym: Symbols, W: sps.csr_matrix, dW: sps.csr_matrix, count: int
) -> PointGroup:
    """``d tau/dt / tau_s`` of the Galerkin law along the state and coefficient polynomials."""
    n, nv = layout.n, layout.nv
    q, qd, qdd, v, m = sym.q, sym.qd, sym.qdd, sym.v, sym.m
    vdot = ca.SX.sym("vdot", nv)
    rate = ca.jtimes(sym.tau, ca.vertcat(q, qd, v), ca.vertcat(qd, qdd, vdot)) / ca.DM(layout.stall)
    F = ca.Function("torque_rate", [ca.vertcat(q, qd, qdd, v, vdot, m), sym.none], [rate])
    iq, iqd, imp = layout.ix[:, :n], layout.ix[:, n:], np.full((1, 1), layout.imp)
    parts = [(W, iq), (W, iqd), (dW, iqd), (W, layout.iv), (dW, layout.iv), (ones_column(count), imp)]
    return layout.group("torque_rate", F, parts, count)


def _scaled_limit(layout: Layout, limits: MotionLimits, group: str) -> np.ndarray:
    """A group's limit per joint in the units of its rows (torque rate: per stall torque)."""
    lim = getattr(limits, GROUPS[group])
    return lim / layout.stall if GROUPS[group] == "torque_rate" else lim


def motion_bounds(
    layout: Layout, rows: Rows, p: Problem, settings: StageSettings, lbg: np.ndarray, ubg: np.ndarray
) -> None:
    """Bound the limit rows (in place): ``+-limit (1 - margin)``, margin per quantity from
    ``settings.motion_margin`` (a number or a dict by quantity; fractions of the limit)."""
    for group in rows.motion_times:
        sl = rows.slices[group]
        margin = settings.motion_margin
        m = float(margin.get(GROUPS[group], 0.0)) if isinstance(margin, dict) else float(margin)
        lim = _scaled_limit(layout, p.motion_limits, group) * (1.0 - m)
        ubg[sl] = np.tile(lim, (sl.stop - sl.start) // layout.n)
        lbg[sl] = -ubg[sl]


def _values(group: AffineGroup | PointGroup, w: np.ndarray) -> np.ndarray:
    """A group's rows at ``w`` (point-major)."""
    if isinstance(group, AffineGroup):
        return group.G @ w + group.c
    z = (group.A @ w + group.b).reshape(group.count, -1).T
    return np.asarray(group.F.map(group.count)(z, group.c)).T.ravel()


def binding_rows(layout: Layout, rows: Rows, p: Problem, result: NlpResult) -> list:
    """What of the motion limits binds at ``result`` (the bound, a solve of the NLP ``rows``
    describe): rows within :data:`BINDING_RTOL` of their limit with a non-zero multiplier, merged
    into intervals per joint ("acceleration limit", "jerk limit", "torque rate limit")."""
    if not rows.motion_times:
        return []
    # the limit rows are the last of g: a later refinement (more hold rows) moves them by its growth
    shift = len(result.lam_g) - rows.ng
    found = []
    for quantity in QUANTITIES:
        t_all, active_all = [], []
        for group, q in GROUPS.items():
            if q != quantity or group not in rows.motion_times:
                continue
            sl = rows.slices[group]
            val = _values(rows.groups[group], result.w).reshape(-1, layout.n)
            lam = result.lam_g[sl.start + shift : sl.stop + shift].reshape(-1, layout.n)
            lim = _scaled_limit(layout, p.motion_limits, group)
            t_all.append(rows.motion_times[group])
            active_all.append((np.abs(val) >= lim * (1 - BINDING_RTOL)) & (np.abs(lam) > 1e-9))
        if not t_all:
            continue
        t, active = np.concatenate(t_all), np.vstack(active_all)
        order = np.argsort(t, kind="stable")
        for k in range(layout.n):
            found += intervals(t[order], active[order, k], f"{quantity.replace('_', ' ')} limit", k)
    return found[:MAX_BINDING_INTERVALS]
