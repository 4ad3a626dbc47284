"""Joint acceleration, jerk and torque-rate limits of a job (``motion_limits``,
docs/motion-limits.md): the limits in solver units and the start-state check.

Limits per joint (``None``: no limit, and then no NLP row is built at all). Units: rad/s^2, rad/s^3,
N m/s. The NLP's rows are in :mod:`app.solver.nlp.motion_rows`; :func:`check_start` refuses limits
that no motion can meet from the job's start state.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from app.schemas.limits import MotionLimitsSpec
from app.solver.errors import SpecError

if TYPE_CHECKING:
    from app.solver.problem.trajectories import Reference

QUANTITIES = ("acceleration", "jerk", "torque_rate")
UNITS = {"acceleration": "rad/s^2", "jerk": "rad/s^3", "torque_rate": "N m/s"}
GROUPS = {
    "acc": "acceleration",
    "jerk": "jerk",
    "jerk_jump": "jerk",
    "torque_rate": "torque_rate",
    "torque_rate_jump": "torque_rate",
}
START_CHECKS = 2001  # points of the start-state check over the motion


@dataclass(frozen=True)
class MotionLimits:
    """Per-joint limits (arrays of shape (n,), or ``None``)."""

    acceleration: np.ndarray | None = None  # rad/s^2
    jerk: np.ndarray | None = None  # rad/s^3
    torque_rate: np.ndarray | None = None  # N m/s

    @property
    def empty(self) -> bool:
        return all(getattr(self, q) is None for q in QUANTITIES)

    def document(self) -> dict[str, list[float] | None]:
        """As the gain table and the verification carry them (per joint, ``None`` = no limit)."""
        return {q: None if getattr(self, q) is None else [float(v) for v in getattr(self, q)] for q in QUANTITIES}


def motion_limits_of(spec: MotionLimitsSpec | None, n: int) -> MotionLimits:
    """The job's limits per joint; a list whose length is not the robot's joint count is refused
    naming the field."""
    if spec is None:
        return MotionLimits()
    out = {}
    for q in QUANTITIES:
        v = getattr(spec, q)
        if v is None:
            out[q] = None
        elif isinstance(v, list):
            if len(v) != n:
                reason = f"{len(v)} entries given; the robot has {n} joints (or give one number)"
                raise SpecError(f"motion_limits.{q}", reason)
            out[q] = np.asarray(v, dtype=float)
        else:
            out[q] = np.full(n, float(v))
    return MotionLimits(**out)


def check_start(limits: MotionLimits, reference: Reference, tolerance: float, field: str = "motion_limits") -> None:
    """Refuse an acceleration limit that no motion from the start state can meet.

    Paths: with ``|qddot| <= A`` from the start state ``(q0, qdot0)``, ``q(t)`` stays within
    ``A t^2 / 2`` of ``q0 + qdot0 t``; the band needs ``|q(t) - q_d(t)| <= eps``, so
    ``|q_d(t) - q0 - qdot0 t| <= eps + A t^2 / 2`` at every t is necessary. Point-to-point (rest
    to rest in T): ``|q_goal - q0| <= A T^2 / 4`` (bang-bang) is necessary. Jerk and torque-rate
    limits have no such closed-form test from the start state (the start acceleration and torque
    are free) and are only checked to be positive."""
    A = limits.acceleration
    if A is None:
        return
    n = reference.dof
    x0, T = reference.x0, reference.duration
    if reference.kind == "point-to-point":
        need = 4.0 * np.abs(reference.x_goal[:n] - x0[:n]) / T**2
        bad = np.flatnonzero(need > A)
        if bad.size:
            j = int(bad[0])
            raise SpecError(
                f"{field}.acceleration",
                f"joint {j + 1} must move {abs(reference.x_goal[j] - x0[j]):.4g} rad rest to rest in {T:.4g} s, "
                f"which needs at least {need[j]:.4g} rad/s^2 (4 d / T^2) against the limit {A[j]:.4g}",
            )
        return
    t = np.linspace(0.0, T, START_CHECKS)
    q_d, _, _ = reference.sample(t)
    r = np.abs(q_d - x0[None, :n] - x0[None, n:] * t[:, None])
    excess = r - (tolerance + 0.5 * A[None, :] * t[:, None] ** 2)
    i, j = np.unravel_index(int(np.argmax(excess)), excess.shape)
    if excess[i, j] > 0:
        raise SpecError(
            f"{field}.acceleration",
            f"joint {j + 1} cannot stay inside the band: at t = {t[i]:.4g} s the path is {r[i, j]:.4g} rad from the "
            f"start state's tangent, more than tolerance + A t^2/2 = {tolerance + 0.5 * A[j] * t[i] ** 2:.4g} rad "
            f"with A = {A[j]:.4g} rad/s^2",
        )
