"""Pydantic model of the result document (``GET /api/v1/jobs/{id}/result``, ``dlcc solve --json``).

The pipeline builds a :class:`ResultDocument`; the worker serialises it once with
:meth:`ResultDocument.to_json` and the store keeps that JSON. Field names and values on the wire
are the public contract (README, "The result document"); every field listed there is typed here.
Units: kg, s, rad, N m.

:attr:`ResultDocument.verified` is the one place that decides whether a job's controller passed
its independent verification (the gateway's deploy gate, the pages and the listings read it).
"""

from __future__ import annotations

import enum
from typing import Any

from pydantic import BaseModel, ConfigDict, Field


class ResultStatus(enum.StrEnum):
    """How a pipeline run ended."""

    succeeded = "succeeded"
    infeasible = "infeasible"
    failed = "failed"
    cancelled = "cancelled"


class JobStatus(enum.StrEnum):
    """A job's life: :class:`ResultStatus` plus the two states before a result exists.

    (Python enums with members cannot be subclassed, so the values are repeated; a test checks
    that every :class:`ResultStatus` is a :class:`JobStatus` with the same value.)
    """

    queued = "queued"
    running = "running"
    succeeded = "succeeded"
    infeasible = "infeasible"
    failed = "failed"
    cancelled = "cancelled"


class _Open(BaseModel):
    """Typed fields plus whatever else the solver reports (kept on the wire, never dropped)."""

    model_config = ConfigDict(extra="allow", populate_by_name=True)


class Bounds(_Open):
    open_loop_dlcc_kg: float | None = Field(None, description="Open-loop optimal DLCC (kg): bounds every controller.")
    static_dlcc_kg: float | None = Field(None, description="Static-holding bound along the path (kg).")


class Verification(_Open):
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
    tracking_error_per_joint: list[float] | None = None
    torque_violation_per_joint: list[float] | None = None
    tolerance: float | None = Field(None, description="Tracking tolerance checked against (rad).")
    torque_limit: float | None = Field(None, description="Allowed envelope violation (N m).")
    message: str | None = None


class RobustnessCase(Verification):
    case: str = Field(description="Which perturbed plant, e.g. 'payload +5%'.")


class NominalVerification(Verification):
    rtol: float | None = None
    method: str | None = None
    robustness: list[RobustnessCase] = Field(default_factory=list)


class BindingInterval(_Open):
    """A constraint active at the open-loop capacity over a time interval."""

    constraint: str
    joint: int = Field(description="1-based joint.")
    from_: float = Field(alias="from", description="Start of the interval (s).")
    to: float = Field(description="End of the interval (s).")


class BindingPoint(_Open):
    """Where a torque limit is exceeded most in the envelope-free minimum-effort solve."""

    constraint: str
    joint: int
    time: float
    needed_torque: float
    limit: float
    excess: float


class Infeasibility(_Open):
    reason: str
    binding: list[BindingPoint] = Field(default_factory=list)


class Stage(_Open):
    """One IPOPT solve of the pipeline."""

    stage: str
    family: str
    status: str
    iterations: int
    seconds: float
    payload_kg: float | None = None
    reason: str | None = Field(None, description="Why a stage that did not succeed stopped (e.g. its iteration cap).")


class Attempt(_Open):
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


class ResultDocument(_Open):
    """The result of one job; see the README's "The result document" for every field."""

    format: str = "dlcc-result/1"
    status: ResultStatus
    name: str | None = None
    controller: str
    payload_mode: str
    dlcc_kg: float | None = Field(None, description="Payload of the controller as verified (kg); null if it fails.")
    nlp_dlcc_kg: float | None = None
    design_payload_kg: float | None = None
    ratio_to_open_loop: float | None = None
    nominal_dlcc_kg: float | None = Field(
        None, description="With uncertainty: the nominal design's verified capacity (kg), beside the robust one."
    )
    robust_dlcc_kg: float | None = Field(
        None, description="With uncertainty: rated payload verified on every corner and sample of the set (kg)."
    )
    robust_bound_kg: float | None = Field(
        None, description="With uncertainty: min over the corner plants of their open-loop bound / (1 + p) (kg)."
    )
    robust: dict[str, Any] | None = Field(
        None, description="With uncertainty: the set, corner bounds, per-scenario figures, the design margins."
    )
    solve_seconds: float | None = None
    verify_seconds: float = 0.0
    verification: NominalVerification | None = None
    bounds: Bounds = Field(default_factory=Bounds)
    infeasibility: Infeasibility | None = None
    binding: list[BindingInterval] = Field(default_factory=list)
    message: str = ""
    notes: list[str] = Field(default_factory=list)
    stages: list[Stage] = Field(default_factory=list)
    attempts: list[Attempt] | None = None
    spec: dict[str, Any] = Field(default_factory=dict, description="The job document with defaults filled in.")
    series: dict[str, Any] | None = Field(None, description="Time series of the verification simulation.")
    gains: dict[str, Any] | None = Field(None, description="The gain table document (format dlcc-gain-table/1).")
    versions: dict[str, str] = Field(default_factory=dict)

    @property
    def verified(self) -> bool:
        """Whether the job's controller passed its independent verification: the only rule."""
        return self.status == ResultStatus.succeeded and self.verification is not None and self.verification.passed

    def to_json(self) -> dict[str, Any]:
        """The wire form (JSON-compatible dict; ``from`` keeps its name; nulls kept)."""
        return self.model_dump(mode="json", by_alias=True)

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> ResultDocument:
        return cls.model_validate(data)
