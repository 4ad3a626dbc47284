"""Pydantic models of the verification figures (the result's ``verification``, its robustness
cases and each design attempt's): one independent simulation of the exported gain table on a
plant that shares no code with the NLP (README, "The result document"). Units: s, rad, N m, Hz.

The solver builds the figures as dicts (:func:`app.solver.verify.verification.verify_table`, completed
by :mod:`app.solver.run`); these models read them and are what every other module reads.
The models stay open (``extra="allow"``): a robust design attempt adds its worst-case figures
over the scenarios, a run that stopped early says until when it simulated.
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from app.schemas.fields import Open


class UtilisationRow(BaseModel):
    """The run's worst value of one quantity (flange load, RMS torque, acceleration, jerk, torque
    rate, peak torque) against the job's limit for it."""

    model_config = ConfigDict(extra="forbid")

    quantity: str = Field(description="What is measured, e.g. 'peak torque', 'acceleration'.")
    joint: int | None = Field(description="1-based joint; null for the flange (tool link).")
    worst: float = Field(description="Largest magnitude over the run, in `unit`.")
    limit: float | None = Field(description="The job's limit in `unit`; null when none is set.")
    ratio: float | None = Field(description="worst / limit; null without a (positive) limit.")
    unit: str = Field(description="Unit of worst and limit, e.g. 'N m', 'rad/s^2'.")


class Verification(Open):
    """Figures of one independent simulation of the exported gain table."""

    max_tracking_error: float | None = Field(
        None, description="Worst |q - q_d| over time and joints (rad); point-to-point: at t_f."
    )
    max_tracking_error_time: float | None = Field(None, description="When the worst error occurs (s).")
    leaves_tolerance_at: float | None = Field(None, description="First time the error exceeds the tolerance (s).")
    max_torque_violation: float | None = Field(None, description="Worst torque excess outside the envelope (N m).")
    max_torque_violation_joint: int | None = Field(None, description="1-based joint of the worst violation.")
    max_torque_violation_time: float | None = Field(None, description="When the worst violation occurs (s).")
    passed: bool = Field(False, description="Inside the tolerance and the envelope (within torque_limit).")
    tracking_error_per_joint: list[float] | None = Field(None, description="Worst tracking error per joint (rad).")
    torque_violation_per_joint: list[float] | None = Field(
        None, description="Worst torque excess outside the envelope per joint (N m)."
    )
    tolerance: float | None = Field(None, description="Tracking tolerance checked against (rad).")
    torque_limit: float | None = Field(None, description="Allowed envelope violation (N m).")
    message: str | None = None
    hold: str | None = Field(
        None, description="How the law ran: 'zoh' (sampled, torque held between ticks) or 'continuous' (diagnostic)."
    )
    rate_hz: float | None = Field(None, description="Rate the law was sampled at (Hz).")
    delay: int | None = Field(None, description="Computation delay (ticks, 0 or 1).")
    max_spectral_radius: float | None = Field(
        None,
        description="Largest spectral radius of the sampled error dynamics over the table (< 1: contracts); "
        "null when not computed (scenario runs).",
    )
    simulation: str | None = Field(None, description="How the simulation was run, in words.")
    utilisation: list[UtilisationRow] = Field(
        default_factory=list, description="Worst load, acceleration, jerk and torque rate against the job's limits."
    )


class RobustnessCase(Verification):
    case: str = Field(description="Which perturbed plant, e.g. 'payload +5%'.")


class NominalVerification(Verification):
    rtol: float | None = Field(None, description="solve_ivp tolerance of the continuous diagnostic.")
    method: str | None = Field(None, description="What was simulated, in words.")
    robustness: list[RobustnessCase] = Field(default_factory=list)


class Attempt(Open):
    """One design attempt of the verified family (margins, payloads, its verification)."""

    attempt: int
    torque_margin: float
    tolerance_margin: float
    torque_margins: list[float]
    tolerance_margins: list[float]
    payload_backoff: float | None = None
    margin_payload_kg: float | None = None
    design_payload_kg: float | None = None
    status: str
    verification: NominalVerification | None = None


Figures = Verification | dict[str, Any] | None  # typed, or as stored (pages and templates hold stored dicts)


def figures_of(ver: Figures) -> NominalVerification | None:
    """``ver`` typed (as the result's verification, with its robustness cases); None when absent
    or not well-formed verification figures."""
    if ver is None or isinstance(ver, NominalVerification):
        return ver
    try:
        return NominalVerification.model_validate(ver if isinstance(ver, dict) else ver.model_dump(by_alias=True))
    except ValidationError:
        return None
