"""Pydantic models of studies: the request of ``POST /api/v1/studies`` and ``dlcc study FILE``,
and the study as read back (``GET /api/v1/studies/{id}``).

A study is a base job document and one or two axes. An axis is a field path into the job
document (dots between keys, a number for a list element: ``trajectory.goal.0``, ``*`` for every
element: ``actuators.*.stall_torque``) and its values: a list, or ``start``/``stop``/``num``
(``num`` evenly spaced values, both ends included). The study's points are every combination of
the axes' values, the first axis varying slowest; each point is an ordinary job.

A load diagram is a study over components of the payload's centre of mass (``payload.com.0``
...; the base document carries a ``payload.com`` list); :func:`axis_label` names such an axis in
words (``payload centre of mass along tool x (m)``).
"""

from __future__ import annotations

import re
from datetime import datetime
from enum import StrEnum
from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field, StrictBool, model_validator

from app.schemas.fields import Finite
from app.schemas.job import JobDocument
from app.schemas.result import JobStatus

MAX_AXES = 2
MAX_AXIS_VALUES = 1000
COM_PATH = "payload.com"  # the payload's centre of mass (m, tool frame): the axes of a load diagram
_COM_AXIS = re.compile(r"^payload\.com\.([0-2])$")

AxisValue = StrictBool | int | float | str | list[float]
AxisPath = Annotated[
    str,
    Field(
        min_length=1,
        max_length=200,
        pattern=r"^[A-Za-z_*0-9][A-Za-z0-9_*]*(\.[A-Za-z0-9_*]+)*$",
        description="Field path into the job document: keys and list indices separated by dots; `*` addresses "
        "every element of a list (`actuators.*.stall_torque`).",
        examples=["trajectory.duration", "trajectory.goal.0", "actuators.*.stall_torque"],
    ),
]


def com_axis(path: str) -> int | None:
    """The tool-frame component (0 x, 1 y, 2 z) a ``payload.com.N`` path sweeps, else None."""
    match = _COM_AXIS.match(path)
    return int(match.group(1)) if match else None


def is_load_diagram(paths: list[str] | tuple[str, ...]) -> bool:
    """Whether every axis sweeps a component of the payload's centre of mass."""
    return bool(paths) and all(com_axis(p) is not None for p in paths)


def axis_label(path: str) -> str:
    """An axis path in words with its unit, for plots and tables: ``payload.com.0`` is ``payload
    centre of mass along tool x (m)`` (offset from the tool point, tool frame); other paths as
    given."""
    k = com_axis(path)
    return f"payload centre of mass along tool {'xyz'[k]} (m)" if k is not None else path


class StudyAxis(BaseModel):
    """One axis: a field path and either ``values`` or ``start``, ``stop`` and ``num``."""

    model_config = ConfigDict(extra="forbid")

    path: AxisPath
    values: list[AxisValue] | None = Field(
        None, min_length=1, max_length=MAX_AXIS_VALUES, description="The values, in table order."
    )
    start: Finite | None = Field(None, description="First value of an evenly spaced range.")
    stop: Finite | None = Field(None, description="Last value of the range (included).")
    num: int | None = Field(None, ge=1, le=MAX_AXIS_VALUES, description="Number of values in the range.")

    @model_validator(mode="after")
    def _one_way(self) -> StudyAxis:
        ranged = (self.start, self.stop, self.num)
        if self.values is not None and any(v is not None for v in ranged):
            raise ValueError("give either values or start, stop and num, not both")
        if self.values is None and any(v is None for v in ranged):
            raise ValueError("give values, or all of start, stop and num")
        return self


class StudyRequest(BaseModel):
    """The body of ``POST /api/v1/studies`` (and the file of ``dlcc study``)."""

    model_config = ConfigDict(extra="forbid")

    name: str = Field("", max_length=200)
    base: JobDocument = Field(description="The job document every point starts from.")
    axes: list[StudyAxis] = Field(min_length=1, max_length=MAX_AXES, description="One or two axes.")


class StudyStatus(StrEnum):
    """``queued``: no point started; ``running``; ``finished``: every point ended (each with its
    own status); ``cancelled``: the study was cancelled (its unfinished points were cancelled)."""

    queued = "queued"
    running = "running"
    finished = "finished"
    cancelled = "cancelled"


class StudyPointView(BaseModel):
    """One row of the table: the axis values of the point, its job and the job's figures (kg)."""

    index: int
    values: dict[str, AxisValue]
    job_id: str
    status: JobStatus
    dlcc_kg: float | None = Field(None, description="Verified capacity of the point's controller (kg).")
    open_loop_dlcc_kg: float | None = Field(None, description="Open-loop bound of the point (kg).")
    verified: bool | None = None
    error: str | None = None
    binding: list[str] = Field(
        default_factory=list,
        description="What limits the payload at this point, one entry per constraint and joint, e.g. "
        "'torque upper limit joint 2', the one active longest first: the constraints active at the open-loop "
        "capacity (the result's binding), or for an infeasible point where the needed torque leaves the envelope "
        "(largest excess first); empty while pending.",
    )


class StudySummary(BaseModel):
    """A study without its points (listings)."""

    id: str
    name: str
    status: StudyStatus
    done: int = Field(description="Points whose job has ended (any final status).")
    total: int
    counts: dict[str, int] = Field(description="Points per job status.")
    axes: list[StudyAxis]
    created_at: datetime
    updated_at: datetime


class StudyView(StudySummary):
    """A study with its table (``points``)."""

    points: list[StudyPointView]


class StudyList(BaseModel):
    items: list[StudySummary]
    total: int
    limit: int
    offset: int
