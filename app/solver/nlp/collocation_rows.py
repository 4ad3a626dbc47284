"""The collocation rows of the transcription: kinematics and dynamics at the roots, continuity at
the element boundaries, the torque envelope at the nodes and between them, and the tolerance band
between nodes (the groups of :class:`~app.solver.nlp.transcription.Transcription` that every job
has, in the order of ``g``).

Each function builds its groups from the :class:`~app.solver.nlp.layout.Layout` and the per-point
:class:`~app.solver.nlp.layout.Symbols`, and returns the times (s) of the points they bound where
the bounds need them.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
import scipy.sparse as sps

from app.solver.nlp.layout import Layout, Symbols
from app.solver.nlp.structured import (
    PointGroup,
    affine,
    difference_function,
    identity_function,
    ones_column,
    select_columns,
)
from app.solver.robots.arms import ArmFunctions

CHECKS_PER_INTERVAL = 1  # envelope and tolerance checks between consecutive nodes
TOLERANCE_CHECKS = 5  # tolerance checks between nodes (the C1 q polynomial bulged 2.6 % between 3)


@dataclass(frozen=True)
class _BetweenNodes:
    """Linear maps from the node columns to the points between nodes (``mid_times``)."""

    W: sps.csr_matrix  # value of the element polynomial, (N * nm, columns)
    dW: sps.csr_matrix  # its time derivative (1/s)
    count: int  # N * nm


def dynamics_groups(layout: Layout, sym: Symbols) -> list[PointGroup]:
    """``q' = qdot`` (affine) and ``D(q) qdd + C + G = u`` at the collocation roots, plus the
    dynamics at t = 0 (node tau_0 of element 0 enters no collocation equation; pinning it
    makes the exported u_ff(0) the consistent torque, not an arbitrary point of the envelope)."""
    n, N, K, K1, ncol = layout.n, layout.N, layout.K, layout.K1, layout.ncol
    col, h = layout.grid.colloc, layout.grid.h
    roots = np.array([i * K1 + 1 + j for i in range(N) for j in range(K)])
    NK = N * K
    sel_roots = select_columns(roots, ncol)
    d_roots = sps.lil_matrix((NK, ncol))  # time derivative at the roots
    for i in range(N):
        for j in range(K):
            d_roots[i * K + j, i * K1 : (i + 1) * K1] = col.derivative[:, j] / h
    d_roots = d_roots.tocsr()
    iq, iqd, imp = layout.ix[:, :n], layout.ix[:, n:], np.full((1, 1), layout.imp)
    # q' = qdot everywhere, not only at the roots (there they disagreed by up to ~1 rad/s
    # between roots on a bound): q' has degree K - 1, so with the K root equations it is
    # enough that qdot has no tau^K term (one row per element). The same motions as
    # q' = qdot also at the element start, whose row (nearly a combination of the root
    # rows) took IPOPT 490 bound-stage iterations at N = 160 instead of 44. Scaled by
    # 1/h like the root rows: unscaled, IPOPT's restoration phase took ~2x longer to prove a
    # stage infeasible (bisection, halved margins).
    lead = sps.lil_matrix((N, ncol))
    for i in range(N):
        lead[i, i * K1 : (i + 1) * K1] = col.leading / h
    d_kin = sps.vstack([d_roots, sps.csr_matrix((N, ncol))]).tocsr()
    sel_kin = sps.vstack([sel_roots, lead.tocsr()]).tocsr()
    kin = affine(layout.group("kin", difference_function(n), [(d_kin, iq), (sel_kin, iqd)], NK + N))
    dyn_parts = [(sel_roots, iq), (sel_roots, iqd), (d_roots, iqd), (sel_roots, layout.iv), (ones_column(NK), imp)]
    dyn = layout.group("dyn", sym.F_dyn, dyn_parts, NK)
    d0 = sps.lil_matrix((1, ncol))
    d0[0, :K1] = col.basis_derivative_at(np.array([0.0]))[0] / h
    s0 = select_columns(np.array([0]), ncol)
    dyn0_parts = [(s0, iq), (s0, iqd), (d0.tocsr(), iqd), (s0, layout.iv), (ones_column(1), imp)]
    return [kin, dyn, layout.group("dyn0", sym.F_dyn, dyn0_parts, 1)]


def continuity_groups(layout: Layout) -> list[PointGroup]:
    """The start of element i+1 (or ``x_f``) equals the end of element i, for the states and
    for the control (or coefficient) polynomials."""
    n, N, K1, ncol = layout.n, layout.N, layout.K1, layout.ncol
    E_start = sps.lil_matrix((N, ncol))
    E_end = sps.lil_matrix((N, ncol))
    for i in range(N):
        E_start[i, (i + 1) * K1 if i < N - 1 else layout.nodes] = 1.0
        E_end[i, i * K1 : (i + 1) * K1] = layout.grid.colloc.end
    E_start, E_end = E_start.tocsr(), E_end.tocsr()
    group, ix, iv = layout.group, layout.ix, layout.iv
    return [
        affine(group("cont_x", difference_function(2 * n), [(E_start, ix), (E_end, ix)], N)),
        affine(group("cont_v", difference_function(layout.nv), [(E_start, iv), (E_end, iv)], N)),
    ]


def _between_node_maps(layout: Layout) -> tuple[_BetweenNodes, np.ndarray]:
    """Where the envelope is checked between nodes: ``CHECKS_PER_INTERVAL`` points per gap
    (open-loop also at tau = 0), and their times ``mid_times`` (s)."""
    N, h = layout.N, layout.grid.h
    inner = layout.grid.colloc.between_nodes(CHECKS_PER_INTERVAL)
    mids = np.concatenate([[0.0], inner]) if layout.family == "open-loop" else inner
    mid_times = ((np.arange(N)[:, None] + mids[None, :]) * h).ravel()
    return _BetweenNodes(*layout.element_point_maps(mids)), mid_times


def envelope_groups(layout: Layout, arm: ArmFunctions, sym: Symbols) -> tuple[list[PointGroup], np.ndarray, np.ndarray]:
    """The torque envelope, scaled by the stall torque, at every distinct node (Radau:
    element starts after the first coincide with the previous element's last root, and
    ``x_f`` with the last root) and between nodes, where it is the torque the plant needs to
    follow the state polynomial (open-loop: inverse dynamics; Galerkin: the law with
    interpolated coefficients). Returns the groups, ``env_nodes`` (the node columns of ``env``)
    and ``mid_times`` (s, the points of ``env_mid``)."""
    n, N, K1, ncol = layout.n, layout.N, layout.K1, layout.ncol
    if layout.grid.colloc.end_is_node:
        nodes = [0] + [i * K1 + j for i in range(N) for j in range(1, K1)]
    else:
        nodes = list(range(layout.nodes + 1))
    env_nodes = np.array(nodes)
    ne = len(nodes)
    se = select_columns(env_nodes, ncol)
    iq, iqd, iv, imp = layout.ix[:, :n], layout.ix[:, n:], layout.iv, np.full((1, 1), layout.imp)
    env = layout.group("env", sym.F_env, [(se, iq), (se, iqd), (se, iv), (ones_column(ne), imp)], ne)
    between, mid_times = _between_node_maps(layout)
    W, dW, count = between.W, between.dW, between.count
    if layout.family == "open-loop":
        tau_mid = arm.inverse_dynamics(sym.q, sym.qd, sym.qdd, sym.m)
        z_mid = ca.vertcat(sym.q, sym.qd, sym.qdd, sym.m)
        expr = (tau_mid + ca.DM(layout.slope) * sym.qd) / ca.DM(layout.stall)
        parts = [(W, iq), (W, iqd), (dW, iqd), (ones_column(count), imp)]
    else:
        z_mid = ca.vertcat(sym.q, sym.qd, sym.qdd, sym.v, sym.m)
        expr = sym.F_env(sym.z_env, sym.none)
        parts = [(W, iq), (W, iqd), (dW, iqd), (W, iv), (ones_column(count), imp)]
    F_mid = ca.Function("env_mid", [z_mid, sym.none], [expr])
    env_mid = layout.group("env_mid", F_mid, parts, count)
    return [affine(env) if layout.family == "open-loop" else env, env_mid], env_nodes, mid_times


def tolerance_groups(layout: Layout) -> tuple[list[PointGroup], np.ndarray]:
    """The band at ``TOLERANCE_CHECKS`` points per gap between nodes (at the nodes: a bound
    on ``q``). Affine, so cheap. Returns the group and ``tol_times`` (s)."""
    inner = layout.grid.colloc.between_nodes(TOLERANCE_CHECKS)
    tol_times = ((np.arange(layout.N)[:, None] + inner[None, :]) * layout.grid.h).ravel()
    W, _, count = layout.element_point_maps(inner)
    band = layout.group("tol_mid", identity_function(layout.n), [(W, layout.ix[:, : layout.n])], count)
    return [affine(band)], tol_times
