"""Is the joint-space inertia D(q) invertible along the whole path? Checked at submission on a
URDF arm: D(q) is evaluated at :data:`PATH_SAMPLES` times of the reference (the start included),
and around the worst sample the time of the worst conditioning is searched by golden section, so
a path that only passes through a singular configuration (a joint whose axis, URDF's default
``1 0 0`` among them, has no inertia about it in one pose) is found between samples. Units: s,
rad, kg m^2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from app.solver.problem.trajectories import Reference
from app.solver.robots.arms import ArmFunctions

PATH_SAMPLES = 24
REFINE_STEPS = 40  # golden-section steps: the bracket shrinks by 0.618^40 ~ 4e-9
MAX_CONDITION = 1e8  # largest / smallest eigenvalue of D(q) accepted: beyond it a solve loses 8 digits
GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0


@dataclass(frozen=True)
class WorstInertia:
    """Where on the path D(q) is worst conditioned: time (s), q (rad), its condition number
    (inf when singular), smallest eigenvalue (kg m^2) and the joint (0-based) its eigenvector
    moves most."""

    t: float
    q: np.ndarray
    condition: float
    smallest: float
    joint: int


def _conditioning(arm: ArmFunctions, q: np.ndarray) -> tuple[float, float, int]:
    D = np.asarray(arm.mass_matrix(q, 0.0), dtype=float)
    eig, vec = np.linalg.eigh(0.5 * (D + D.T))
    cond = math.inf if eig[0] <= 0 else float(eig[-1] / eig[0])
    return cond, float(eig[0]), int(np.argmax(np.abs(vec[:, 0])))


def worst_on_path(arm: ArmFunctions, reference: Reference) -> WorstInertia:
    """The worst conditioned D(q) along ``reference`` (see module)."""
    times = np.linspace(0.0, reference.duration, PATH_SAMPLES)
    q_path = reference.sample(times)[0]

    def at(t: float) -> tuple[float, np.ndarray]:
        q = reference.sample(np.array([t]))[0][0]
        return _conditioning(arm, q)[0], q

    conds = [_conditioning(arm, q)[0] for q in q_path]
    k = int(np.argmax(conds))
    lo, hi = times[max(k - 1, 0)], times[min(k + 1, PATH_SAMPLES - 1)]
    a, b = hi - GOLDEN * (hi - lo), lo + GOLDEN * (hi - lo)
    fa, fb = at(a)[0], at(b)[0]
    for _ in range(REFINE_STEPS):  # maximise the condition number on [lo, hi]
        if math.isinf(fa) or math.isinf(fb):
            break
        if fa > fb:
            hi, b, fb = b, a, fa
            a = hi - GOLDEN * (hi - lo)
            fa = at(a)[0]
        else:
            lo, a, fa = a, b, fb
            b = lo + GOLDEN * (hi - lo)
            fb = at(b)[0]
    candidates = [(conds[k], float(times[k])), (fa, a), (fb, b)]
    if reference.initial_offset is not None:  # the arm starts off the path
        candidates.append((_conditioning(arm, reference.x0[: reference.dof])[0], -1.0))
    cond, t = max(candidates, key=lambda c: c[0])
    q = reference.x0[: reference.dof] if t < 0 else reference.sample(np.array([t]))[0][0]
    cond, smallest, joint = _conditioning(arm, q)
    return WorstInertia(max(t, 0.0), np.asarray(q, dtype=float), cond, smallest, joint)
