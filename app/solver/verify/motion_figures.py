"""Acceleration, jerk and torque rate of an as-deployed run, against the job's motion limits.

Measured on the verification's run (:class:`sampled.Simulation`), never on the collocation
polynomials. At the controller ticks ``t_k`` (zero-order hold; the continuous diagnostic: its
output grid), with ``dt`` the tick period:

* acceleration ``qddot_k``: the plant's forward dynamics at the tick's state ``x(t_k)`` with the
  torque held from that tick (the acceleration right after the tick: between ticks it changes only
  with the state);
* jerk ``(qddot_k - qddot_{k-1}) / dt`` and torque rate ``(tau_k - tau_{k-1}) / dt``: backward
  finite differences at the controller rate (the held torque steps once per tick, so this is the
  slew the drive is asked for).

One row per quantity and joint in the contract's form (``verification["utilisation"]``):
``{"quantity", "joint" (1-based), "worst" (max |.| over the run), "limit" (None: none set),
"ratio" (worst / limit), "unit"}``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from app.solver.verify.plants import Plant, forward_dynamics_many
from app.solver.verify.sampled import Simulation

ROWS = (  # (key in the limits and series, quantity name in the rows, unit)
    ("acceleration", "acceleration", "rad/s^2"),
    ("jerk", "jerk", "rad/s^3"),
    ("torque_rate", "torque rate", "N m/s"),
)
LIMIT_RTOL = 1e-6  # a worst value above limit (1 + this) fails the verification


def measured(sim: Simulation, plant: Plant, payload: float, step: int) -> dict[str, np.ndarray]:
    """Per-joint series at the ticks (every ``step``-th point of the run): ``time`` (s),
    ``acceleration`` (rad/s^2, T), ``jerk`` (rad/s^3, T - 1), ``torque_rate`` (N m/s, T - 1)."""
    n = plant.dof
    last = len(sim.t) - 1
    idx = np.arange(0, last, step) if last >= step else np.arange(0, len(sim.t))
    if len(idx) == 0:
        return {"time": np.zeros(0), **{q: np.zeros((0, n)) for q, _, _ in ROWS}}
    # the torque held from tick k is the one acting over the step after it (sim.u: the step ending there)
    u = sim.u[np.minimum(idx + 1, last)] if step > 1 else sim.u[idx]
    x = sim.x[idx]
    qdd = forward_dynamics_many(plant, x[:, :n], x[:, n:], u, payload)
    dt = np.diff(sim.t[idx])[:, None]
    return {
        "time": sim.t[idx],
        "acceleration": qdd,
        "jerk": np.diff(qdd, axis=0) / dt,
        "torque_rate": np.diff(u, axis=0) / dt,
    }


def motion_rows(
    sim: Simulation, plant: Plant, payload: float, limits: dict[str, Any] | None, step: int
) -> list[dict[str, Any]]:
    """The utilisation rows of acceleration, jerk and torque rate (see the module docstring);
    ``limits``: per quantity ``None`` or one value per joint (``MotionLimits.document()``)."""
    if len(sim.t) < 2:
        return []
    series = measured(sim, plant, payload, step)
    rows = []
    for key, name, unit in ROWS:
        values = series[key]
        lim = (limits or {}).get(key)
        for j in range(plant.dof):
            worst = float(np.max(np.abs(values[:, j]))) if len(values) else 0.0
            limit = None if lim is None else float(lim[j])
            ratio = None if limit is None else worst / limit
            row = {"quantity": name, "joint": j + 1, "worst": worst, "limit": limit, "ratio": ratio, "unit": unit}
            rows.append(row)
    return rows
