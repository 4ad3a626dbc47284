"""Bounds of one NLP stage of a :class:`~app.solver.nlp.transcription.Transcription`, from its
:class:`~app.solver.nlp.layout.Layout` and :class:`~app.solver.nlp.layout.Rows`.

Everything a stage changes is a bound: joint limits (Omega), the tolerance band
``|q - q_d| <= eps (1 - margin_j)`` at the nodes and between them (paths), ``x(0) = x_0``, the final
state, the payload interval, and the scaled torque envelope ``|(u + k qdot) / tau_s| <= 1 - margin_j``
at the nodes, between them and, with ``hold_drift``, for the torque held over one controller tick;
the job's motion limits (:func:`motion_rows.motion_bounds`) with ``motion_margin``.
"""

from __future__ import annotations

import numpy as np

from app.solver.nlp.layout import Layout, Rows
from app.solver.nlp.load_rows import limit_bounds
from app.solver.nlp.motion_rows import motion_bounds
from app.solver.nlp.stage import StageSettings
from app.solver.problem.build import Problem


def stage_bounds(
    layout: Layout, rows: Rows, p: Problem, settings: StageSettings
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(lbw, ubw, lbg, ubg) of one stage: joint limits, the tolerance band at the nodes,
    the initial and final states, the payload bounds and the margined envelope (also for a
    held torque when ``settings.hold_drift``); ``p`` is the job's problem (the transcription
    reads it at every solve: a reused one is rebound to the next job's)."""
    n = layout.n
    lbw = np.full(layout.nw, -np.inf)
    ubw = np.full(layout.nw, np.inf)
    ref = p.reference
    qd_ref, _, _ = ref.sample(layout.times)
    tolerance_margins = np.broadcast_to(np.asarray(settings.tolerance_margin, dtype=float), (n,))
    eps = p.tolerance * (1.0 - tolerance_margins)  # per joint
    # joint limits (Omega)
    for k, lim in enumerate(p.arm.limits):
        if lim.position is not None:
            lbw[layout.ix[:, k]] = lim.position[0]
            ubw[layout.ix[:, k]] = lim.position[1]
        if lim.velocity is not None:
            lbw[layout.ix[:, n + k]] = -lim.velocity
            ubw[layout.ix[:, n + k]] = lim.velocity
    if ref.kind == "path":
        lbw[layout.ix[:, :n]] = np.maximum(lbw[layout.ix[:, :n]], qd_ref - eps)
        ubw[layout.ix[:, :n]] = np.minimum(ubw[layout.ix[:, :n]], qd_ref + eps)
    x0 = ref.x0
    lbw[layout.ix[0]] = x0
    ubw[layout.ix[0]] = x0
    if p.final_state == "desired":
        xf = ref.x_goal if ref.kind == "point-to-point" else ref.desired_state(np.array([ref.duration]))[0]
        lbw[layout.ix[-1]] = xf
        ubw[layout.ix[-1]] = xf
    lbw[layout.imp] = settings.payload_bounds[0]
    ubw[layout.imp] = settings.payload_bounds[1]
    lbg = np.zeros(rows.ng)
    ubg = np.zeros(rows.ng)
    sl = rows.slices["tol_mid"]
    if ref.kind == "path":
        q_mid = ref.sample(rows.tol_times)[0]
        lbg[sl] = (q_mid - eps).ravel()
        ubg[sl] = (q_mid + eps).ravel()
    else:
        lbg[sl], ubg[sl] = -np.inf, np.inf
    margin = np.broadcast_to(np.asarray(settings.torque_margin, dtype=float), (n,))  # per joint
    active = {"env": True, "env_mid": True, "env_hold": settings.hold_drift, "env_set": settings.robust_set}
    hold = rows.hold_times
    times = {"env": rows.env_times, "env_mid": rows.mid_times, "env_hold": hold, "env_set": hold}
    for name, on in active.items():
        if name not in rows.slices:
            continue
        sl = rows.slices[name]
        if not on:
            lbg[sl], ubg[sl] = -np.inf, np.inf
            continue
        t = times[name]
        lim = 1.0 - margin[None, :] - settings.margin_profile.at(t)  # (points, n)
        blocks = (sl.stop - sl.start) // (n * len(t))  # output blocks of n per point (point-major)
        ubg[sl] = np.repeat(lim, blocks, axis=0).ravel()
        lbg[sl] = -ubg[sl]
    limit_bounds(layout, rows, settings, lbg, ubg)
    motion_bounds(layout, rows, p, settings, lbg, ubg)
    return lbw, ubw, lbg, ubg

