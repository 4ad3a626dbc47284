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

from pydantic import Field, ValidationError

from app.schemas.fields import Open
from app.schemas.gains import GainTableDocument
from app.schemas.robust import RobustReport
from app.schemas.series import Series
from app.schemas.verification import Attempt, NominalVerification, RobustnessCase, Verification

__all__ = [
    "Attempt",
    "BindingInterval",
    "BindingPoint",
    "Bounds",
    "Infeasibility",
    "JobStatus",
    "NominalVerification",
    "ResultDocument",
    "ResultStatus",
    "RobustnessCase",
    "Stage",
    "Verification",
    "is_verified",
    "read_summary",
]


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


class Bounds(Open):
    open_loop_dlcc_kg: float | None = Field(None, description="Open-loop optimal DLCC (kg): bounds every controller.")
    static_dlcc_kg: float | None = Field(None, description="Static-holding bound along the path (kg).")


class BindingInterval(Open):
    """A constraint active at the open-loop capacity over a time interval."""

    constraint: str
    joint: int = Field(description="1-based joint.")
    from_: float = Field(alias="from", description="Start of the interval (s).")
    to: float = Field(description="End of the interval (s).")


class BindingPoint(Open):
    """Where a torque limit is exceeded most in the envelope-free minimum-effort solve."""

    constraint: str
    joint: int
    time: float
    needed_torque: float
    limit: float
    excess: float


class Infeasibility(Open):
    reason: str
    binding: list[BindingPoint] = Field(default_factory=list)


class Stage(Open):
    """One IPOPT solve of the pipeline."""

    stage: str
    family: str
    status: str
    iterations: int
    seconds: float
    payload_kg: float | None = None
    reason: str | None = Field(None, description="Why a stage that did not succeed stopped (e.g. its iteration cap).")
    function_seconds: float | None = Field(
        None, description="Of `seconds`, the wall time in the NLP functions (constraints, Jacobian, Hessian; s)."
    )
    kkt_seconds: float | None = Field(
        None, description="Of `seconds`, the wall time in IPOPT's KKT solves (factorisations, back-solves; s)."
    )


class ResultDocument(Open):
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
    robust: RobustReport | None = Field(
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
    series: Series | None = Field(None, description="Time series of the verification simulation.")
    gains: GainTableDocument | None = Field(None, description="The gain table document (format dlcc-gain-table/1).")
    versions: dict[str, str] = Field(default_factory=dict)

    @property
    def verified(self) -> bool:
        """Whether the job's controller passed its independent verification: the only rule
        (:func:`is_verified` applies it to a stored document)."""
        return self.status == ResultStatus.succeeded and self.verification is not None and self.verification.passed

    def to_json(self) -> dict[str, Any]:
        """The wire form (JSON-compatible dict; ``from`` keeps its name; nulls kept)."""
        return self.model_dump(mode="json", by_alias=True)

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> ResultDocument:
        return cls.model_validate(data)


LARGE_PARTS = ("series", "gains")  # megabytes each; what a summary leaves out


def read_summary(result: dict[str, Any] | None) -> ResultDocument | None:
    """A stored result document (or its summary, without :data:`LARGE_PARTS`) typed, without its
    large parts; None when there is none or it is not a well-formed ``dlcc-result/1``."""
    if not isinstance(result, dict):
        return None
    try:
        return ResultDocument.from_json({k: v for k, v in result.items() if k not in LARGE_PARTS})
    except ValidationError:
        return None


def is_verified(result: ResultDocument | dict[str, Any] | None) -> bool:
    """:attr:`ResultDocument.verified` of a typed or stored document; False for a malformed one."""
    doc = result if isinstance(result, ResultDocument) else read_summary(result)
    return doc is not None and doc.verified
