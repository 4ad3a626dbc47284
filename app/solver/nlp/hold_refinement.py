"""Refinement of the held-torque check points of a solved stage, and duals across layouts.

The held-torque groups (:mod:`held_envelope`) bound the torque at a few hold points per element;
between them the inverse dynamics of the solution's polynomials can bulge out of the envelope
(a minimum-effort motion riding the margined envelope does, by up to ~1 % of the stall torque at
30 elements). :func:`hold_excess_times` evaluates the bounded groups at the middle of every
controller tick (where the deployed feedforward is held from) and names the ticks to add as hold
points; :meth:`Transcription.solve` adds them and re-solves (at most ``MAX_REFINEMENTS``
rounds, each from the last solution in IPOPT's warm-start mode), so the envelope holds at every
tick the arm will run, not only at the collocation points.
"""

from __future__ import annotations

import numpy as np

from app.solver.nlp.layout import Layout, Rows
from app.solver.nlp.stage import StageSettings
from app.solver.problem.collocation import Grid

REFINE_EXCESS = 1e-4  # of the stall torque: a held torque this far out between hold points adds one
REFINE_POINTS_PER_ELEMENT = 4  # refinement points added per element and round
MAX_REFINEMENTS = 3  # rounds of hold points added where a solved held torque left its bound


def hold_excess_times(
    layout: Layout, rows: Rows, rate_hz: float, settings: StageSettings, w: np.ndarray
) -> np.ndarray:
    """Where a solved stage's held torque leaves its bound between the hold points (s).

    The bounded groups (``env_hold``; ``env_set`` with ``robust_set``) are evaluated on the
    solution's polynomials at the middle of every controller tick, the points the deployed
    feedforward is held from; where one exceeds its margined bound by more than
    :data:`REFINE_EXCESS` (a fraction of the stall torque), the worst tick of each run of such
    ticks, per joint, is returned (at most :data:`REFINE_POINTS_PER_ELEMENT` per element, not
    already a hold point). Empty when every tick is inside."""
    active = [name for name, on in (("env_hold", settings.hold_drift), ("env_set", settings.robust_set)) if on]
    functions = rows.hold_functions
    if not any(name in functions for name in active):
        return np.zeros(0)
    n, grid = layout.n, layout.grid
    t = (np.arange(int(np.ceil(grid.duration * rate_hz - 1e-9))) + 0.5) / rate_hz
    t = t[t < grid.duration]
    X = w[layout.ix]
    x, xdot = grid.interpolate(X, t), grid.interpolate_derivative(X, t)
    z = np.vstack([x[:, :n].T, x[:, n:].T, xdot[:, n:].T, np.full((1, len(t)), w[layout.imp])])
    margin = np.broadcast_to(np.asarray(settings.torque_margin, dtype=float), (n,))
    lim = 1.0 - margin[None, :] - settings.margin_profile.at(t)  # (T, n)
    excess = np.full((len(t), n), -np.inf)
    for name in active:
        if name in functions:
            values = np.asarray(functions[name].map(len(t))(z, np.zeros((0, len(t)))))  # (blocks * n, T)
            worst = np.max(np.abs(values.reshape(-1, n, len(t))), axis=0).T  # (T, n)
            excess = np.maximum(excess, worst - lim)
    return _worst_of_runs(grid, rows.hold_times, t, excess)


def _worst_of_runs(grid: Grid, known: np.ndarray, t: np.ndarray, excess: np.ndarray) -> np.ndarray:
    picked: list[tuple[float, float]] = []  # (excess, time)
    for j in range(excess.shape[1]):
        over = excess[:, j] > REFINE_EXCESS
        k = 0
        while k < len(t):
            if not over[k]:
                k += 1
                continue
            end = k
            while end < len(t) and over[end]:
                end += 1
            best = k + int(np.argmax(excess[k:end, j]))
            picked.append((float(excess[best, j]), float(t[best])))
            k = end
    known = np.asarray(known)
    chosen: list[float] = []
    per_element: dict[int, int] = {}
    for _, time in sorted(picked, reverse=True):
        element = int(grid.locate(np.array([time]))[0][0])
        if per_element.get(element, 0) >= REFINE_POINTS_PER_ELEMENT or time in chosen:
            continue
        if len(known) and float(np.min(np.abs(known - time))) < 1e-9:
            continue
        per_element[element] = per_element.get(element, 0) + 1
        chosen.append(time)
    return np.array(sorted(chosen))


def map_duals(old: dict[str, slice] | None, slices: dict[str, slice], ng: int, lam_g: np.ndarray) -> np.ndarray:
    """Constraint multipliers of a solve with the ``g`` layout ``old`` (group slices) mapped onto
    ``slices`` group by group (rows of a group that grew start at 0); zeros for an unknown layout."""
    out = np.zeros(ng)
    if old is None:
        return out
    for name, sl in slices.items():
        if name in old:
            k = min(sl.stop - sl.start, old[name].stop - old[name].start)
            out[sl.start : sl.start + k] = lam_g[old[name].start : old[name].start + k]
    return out
