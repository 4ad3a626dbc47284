"""Structural and thermal limits of a job in solver units: the flange wrench and the RMS torque
(docs/payloads.md, "Structural and thermal limits"; the job fields in :mod:`app.schemas.load_limits`).

:func:`check_limits` refuses a rating the bare arm's reference motion already exceeds. The NLP's
rows are in :mod:`app.solver.nlp.load_rows`, the as-deployed measure in
:mod:`app.solver.verify.utilisation`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.schemas import JobDocument
from app.solver.errors import SpecError
from app.solver.problem.trajectories import Reference
from app.solver.robots.arms import ArmFunctions

REFERENCE_RMS_SLACK = 1.05  # refuse a rating the bare arm's reference motion already exceeds by more


@dataclass(frozen=True)
class LoadLimits:
    """The job's limits in solver units: ``force`` (N) and ``moment`` (N m) at the tool point, or
    None; ``rated`` (n,) the joint-side continuous ratings ``gear_ratio x rated_torque`` (N m, NaN:
    no rating); ``duty`` the duty cycle in (0, 1]."""

    force: float | None
    moment: float | None
    rated: np.ndarray
    duty: float

    @property
    def rated_joints(self) -> np.ndarray:
        """0-based joints with a rating."""
        return np.flatnonzero(np.isfinite(self.rated))

    @property
    def empty(self) -> bool:
        return self.force is None and self.moment is None and not len(self.rated_joints)


def load_limits_of(spec: JobDocument, dof: int) -> LoadLimits:
    """The limits of the job ``spec`` for an arm of ``dof`` joints."""
    tool = spec.tool_limits
    rated = np.full(dof, np.nan)
    for i, a in enumerate(spec.actuators or []):
        if i < dof and a.rated_torque is not None:
            rated[i] = a.gear_ratio * a.rated_torque
    return LoadLimits(
        force=None if tool is None else tool.force,
        moment=None if tool is None else tool.moment,
        rated=rated,
        duty=float(spec.duty_cycle),
    )


def check_limits(spec: JobDocument, arm: ArmFunctions, reference: Reference) -> None:
    """Refuse a rating the payload-free arm already exceeds along the reference motion by more than
    :data:`REFERENCE_RMS_SLACK` (raises :class:`SpecError` naming ``actuators.<i>.rated_torque``;
    the band lets the motion move a little, so a closer call is left to the NLP, which then reports
    the job infeasible). Flange limits need no check: the wrench is proportional to the payload, so
    a zero payload always meets them."""
    dof = arm.dof
    lim = load_limits_of(spec, dof)
    joints = lim.rated_joints
    if not len(joints):
        return
    ref = reference
    t = np.linspace(0.0, ref.duration, 401)
    q, qd, qdd = ref.sample(t)
    tau = np.asarray(arm.inverse_dynamics.map(len(t))(q.T, qd.T, qdd.T, 0.0)).T
    q_end = ref.x_goal[: dof] if ref.kind == "point-to-point" else q[-1]
    hold = np.asarray(arm.gravity_torque(q_end, 0.0)).ravel()
    rms = rms_of(t, tau, hold, lim.duty)
    for j in joints:
        if rms[j] > REFERENCE_RMS_SLACK * lim.rated[j]:
            raise SpecError(
                f"actuators.{j}.rated_torque",
                f"the arm without payload already needs an RMS torque of {rms[j]:.4g} N m at joint {j + 1} along the "
                f"reference motion (duty cycle {lim.duty:g}), above gear_ratio x rated_torque = {lim.rated[j]:.4g} N m",
            )


def rms_of(t: np.ndarray, tau: np.ndarray, hold: np.ndarray, duty: float) -> np.ndarray:
    """RMS torque per joint (N m) over a duty cycle: trapezoid mean of ``tau`` (T, n) over ``t``
    (s), then ``sqrt(d mean + (1 - d) hold^2)``."""
    span = max(float(t[-1] - t[0]), 1e-12)
    mean = np.trapezoid(tau**2, t, axis=0) / span
    return np.sqrt(duty * mean + (1.0 - duty) * np.asarray(hold, dtype=float) ** 2)
