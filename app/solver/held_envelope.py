"""Envelope groups of a sampled controller's design: the held torque, and the corner plants.

Both are evaluated at the *hold points* of every element (its start, the points between nodes
and the collocation roots), on the torque the plant needs there to follow the state polynomial,
``ID(q, qdot, qddot)``, scaled by the stall torque (``k`` = envelope slope, ``h`` = hold time):

* ``env_hold``: ``(ID + k qdot) / tau_s`` and ``(ID + k (qdot + h qddot)) / tau_s``: the torque
  held over one tick must stay inside the envelope at the speed the tick ends with (the speed
  moves while the torque is held);
* ``env_set`` (only with ``corners``, the robust design): the same two for every corner plant
  ``(link-mass factor f, payload factor p)``: ``ID_f(q, qdot, qddot, p m_p)``. The inverse
  dynamics are linear in the masses, inertias and the payload for a fixed motion, so the vertices
  of that box bound every plant inside it.

Stages bound them through :func:`stage_bounds.stage_bounds` (``hold_drift``, ``robust_set``);
otherwise their bounds are infinite. The Galerkin family gets ``env_hold`` with ``h = 0`` and is
never bounded by it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np
import scipy.sparse as sps

from app.solver.structured import PointGroup, ones_column

if TYPE_CHECKING:
    from app.solver.transcription import Transcription


def element_point_maps(tr: Transcription, taus: np.ndarray) -> tuple[sps.csr_matrix, sps.csr_matrix, int]:
    """Value and time-derivative maps from the node columns to the points ``taus`` (in [0, 1])
    of every element, and the point count (element-major)."""
    N, K1, ncol, h = tr.N, tr.K1, tr.ncol, tr.grid.h
    col = tr.grid.colloc
    L, dL = col.basis_at(taus), col.basis_derivative_at(taus) / h
    nh = len(taus)
    W, dW = sps.lil_matrix((N * nh, ncol)), sps.lil_matrix((N * nh, ncol))
    for i in range(N):
        W[i * nh : (i + 1) * nh, i * K1 : (i + 1) * K1] = L
        dW[i * nh : (i + 1) * nh, i * K1 : (i + 1) * K1] = dL
    return W.tocsr(), dW.tocsr(), N * nh


def hold_point_maps(tr: Transcription) -> tuple[sps.csr_matrix, sps.csr_matrix, int]:
    """The maps of :func:`element_point_maps` at the hold points; sets ``tr.hold_times`` (s)."""
    col = tr.grid.colloc
    taus = np.unique(np.concatenate([[0.0], col.between_nodes(1), col.tau[1:]]))
    tr.hold_times = ((np.arange(tr.N)[:, None] + taus[None, :]) * tr.grid.h).ravel()  # s, point times
    return element_point_maps(tr, taus)


def _envelope_pair(tr: Transcription, tau: ca.SX, qd: ca.SX, qdd: ca.SX, hold: float) -> ca.SX:
    k, ts = ca.DM(tr.slope), ca.DM(tr.stall)
    return ca.vertcat((tau + k * qd) / ts, (tau + k * (qd + hold * qdd)) / ts)


def held_envelope_groups(tr: Transcription, sym: Any, corners: tuple[tuple[float, float], ...]) -> list[PointGroup]:
    """``env_hold`` and, with ``corners``, ``env_set`` (see the module docstring)."""
    n = tr.n
    W, dW, count = hold_point_maps(tr)
    hold = tr.hold_seconds if tr.family == "open-loop" else 0.0
    z = ca.vertcat(sym.q, sym.qd, sym.qdd, sym.m)
    iq, iqd, imp = tr.ix[:, :n], tr.ix[:, n:], np.full((1, 1), tr.imp)
    parts = [(W, iq), (W, iqd), (dW, iqd), (ones_column(count), imp)]
    tau = tr.p.arm.inverse_dynamics(sym.q, sym.qd, sym.qdd, sym.m)
    F = ca.Function("env_hold", [z, sym.none], [_envelope_pair(tr, tau, sym.qd, sym.qdd, hold)])
    groups = [tr._group("env_hold", F, parts, count)]
    if corners:
        pairs = []
        for link_factor, payload_factor in corners:
            arm = tr.p.arm.scaled(link_factor)
            tau_c = arm.inverse_dynamics(sym.q, sym.qd, sym.qdd, payload_factor * sym.m)
            pairs.append(_envelope_pair(tr, tau_c, sym.qd, sym.qdd, hold))
        F_set = ca.Function("env_set", [z, sym.none], [ca.vertcat(*pairs)])
        groups.append(tr._group("env_set", F_set, parts, count))
    return groups
