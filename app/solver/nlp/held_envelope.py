"""Envelope groups of a sampled controller's design: the held torque, and the corner plants.

Both are evaluated at the *hold points* of every element (its start, the points between nodes
and the collocation roots), on the torque the plant needs there to follow the state polynomial,
``ID(q, qdot, qddot)``, scaled by the stall torque (``k`` = envelope slope, ``h`` = hold time):

* ``env_hold``: ``(ID + k (qdot + a qddot)) / tau_s`` and ``(ID + k (qdot + b qddot)) / tau_s``:
  the torque held over one tick must stay inside the envelope at the speeds the hold starts and
  ends with (the speed moves while the torque is held). The feedforward held from tick t_k is the
  mean of ID over [t_k, t_k+1], i.e. ID at the middle s = t_k + T/2 (T = 1 / rate); with
  ``delay`` d it acts on [t_k + d T, t_k + (d + 1) T], so the speeds it meets are those at
  s + (d - 1/2) T and s + (d + 1/2) T: ``(a, b) = (hold - 3T/2, hold - T/2)`` with ``hold =
  (1 + d) T`` (:func:`hold_offsets`; without delay ``(-T/2, T/2)``). Bounding only ``(0, hold)``
  missed the start of a hold on a decelerating joint riding the envelope by ``k T |qddot| / 2``;
* ``env_set`` (only with ``corners``, the robust design): the same two for every corner plant
  ``(link-mass factor f, payload factor p)``: ``ID_f(q, qdot, qddot, p m_p)``. The inverse
  dynamics are linear in the masses, inertias and the payload for a fixed motion, so the vertices
  of that box bound every plant inside it, the nominal one included: a transcription with
  ``corners`` has ``env_set`` instead of ``env_hold``.

Stages bound them through :func:`stage_bounds.stage_bounds` (``hold_drift``, ``robust_set``);
otherwise their bounds are infinite. The Galerkin family gets ``env_hold`` with ``h = 0`` and is
never bounded by it.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np
import scipy.sparse as sps

from app.solver.nlp.layout import Layout, Symbols
from app.solver.nlp.structured import PointGroup, ones_column

HOLD_CHECKS_PER_INTERVAL = 1  # hold points between consecutive nodes


def hold_point_maps(layout: Layout, extra_hold_times: np.ndarray) -> tuple[sps.csr_matrix, sps.csr_matrix, np.ndarray]:
    """The maps at the hold points: :meth:`Layout.element_point_maps` at the regular points of
    every element, then :meth:`Layout.time_point_maps` at the refinement points
    ``extra_hold_times`` (s), and the hold points' times (s) in that order."""
    col = layout.grid.colloc
    taus = np.unique(np.concatenate([[0.0], col.between_nodes(HOLD_CHECKS_PER_INTERVAL), col.tau[1:]]))
    regular = ((np.arange(layout.N)[:, None] + taus[None, :]) * layout.grid.h).ravel()  # s, point times
    W, dW, _ = layout.element_point_maps(taus)
    extra = np.asarray(extra_hold_times, dtype=float)
    if len(extra):
        We, dWe = layout.time_point_maps(extra)
        W, dW = sps.vstack([W, We]).tocsr(), sps.vstack([dW, dWe]).tocsr()
    return W, dW, np.concatenate([regular, extra])


def hold_offsets(hold_seconds: float, rate_hz: float) -> tuple[float, float]:
    """(a, b) s: the speeds a torque held from the middle of a tick meets, ``qdot + a qddot`` at
    the start of its hold and ``qdot + b qddot`` at its end (module docstring); (0, 0) without a
    hold (continuous law, Galerkin)."""
    if hold_seconds <= 0.0:
        return 0.0, 0.0
    tick = 1.0 / rate_hz
    return hold_seconds - 1.5 * tick, hold_seconds - 0.5 * tick


def _envelope_pair(layout: Layout, tau: ca.SX, qd: ca.SX, qdd: ca.SX, offsets: tuple[float, float]) -> ca.SX:
    k, ts = ca.DM(layout.slope), ca.DM(layout.stall)
    a, b = offsets
    return ca.vertcat((tau + k * (qd + a * qdd)) / ts, (tau + k * (qd + b * qdd)) / ts)


def held_envelope_groups(
    layout: Layout, arm: Any, rate_hz: float, hold_seconds: float, extra_hold_times: np.ndarray, sym: Symbols,
    corners: tuple[tuple[float, float], ...],
) -> tuple[list[PointGroup], dict[str, ca.Function], np.ndarray]:  # fmt: skip
    """``env_hold``, or with ``corners`` ``env_set`` (see the module docstring): the group, its
    per-point function by name and the hold points' times (s)."""
    n = layout.n
    W, dW, times = hold_point_maps(layout, extra_hold_times)
    count = len(times)
    hold = hold_seconds if layout.family == "open-loop" else 0.0
    offsets = hold_offsets(hold, rate_hz)
    z = ca.vertcat(sym.q, sym.qd, sym.qdd, sym.m)
    iq, iqd, imp = layout.ix[:, :n], layout.ix[:, n:], np.full((1, 1), layout.imp)
    parts = [(W, iq), (W, iqd), (dW, iqd), (ones_column(count), imp)]
    if not corners:
        tau = arm.inverse_dynamics(sym.q, sym.qd, sym.qdd, sym.m)
        F = ca.Function("env_hold", [z, sym.none], [_envelope_pair(layout, tau, sym.qd, sym.qdd, offsets)])
        return [layout.group("env_hold", F, parts, count)], {"env_hold": F}, times
    # the nominal plant's held torque is inside the corners' convex hull (the inverse dynamics are
    # affine in the mass factors): env_set bounds it, and env_hold rows would only enlarge the KKT
    pairs = []
    for link_factor, payload_factor in corners:
        scaled = arm.scaled(link_factor)
        tau_c = scaled.inverse_dynamics(sym.q, sym.qd, sym.qdd, payload_factor * sym.m)
        pairs.append(_envelope_pair(layout, tau_c, sym.qd, sym.qdd, offsets))
    F_set = ca.Function("env_set", [z, sym.none], [ca.vertcat(*pairs)])
    return [layout.group("env_set", F_set, parts, count)], {"env_set": F_set}, times
