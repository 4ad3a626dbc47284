"""Pydantic models of the arm-gateway endpoints: requests (which device, deploy options) and
responses (upload report, deployment history, port listing, error bodies).

Units: baud rate in bit/s, durations in s, sizes in bytes; ``device_id`` is the Protocol 2.0 id.
"""

from __future__ import annotations

import enum
from datetime import datetime
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from app.schemas.ids import ID_PATTERN

DEFAULT_BAUDRATE = 1_000_000

_CONTROL = frozenset({chr(c) for c in range(0x20)} | {"\x7f"})


class DeploymentOutcome(enum.StrEnum):
    """How one attempt to deploy a controller ended."""

    verified = "verified"  # uploaded, CRC-32 read back and matching (and armed)
    failed = "failed"  # the device answered wrongly or the port could not be used (HTTP 502)
    timeout = "timeout"  # no answer / upload deadline passed (HTTP 504)
    refused = "refused"  # refused before any device was opened (no gains, unverified, ...)
    forbidden = "forbidden"  # the port is not on DLCC_SERIAL_ALLOWLIST (HTTP 403, nothing opened)


class GatewayTarget(BaseModel):
    """Which device: a serial port on the allowlist, its baud rate and the gateway's bus id."""

    model_config = ConfigDict(extra="forbid")

    port: str = Field(min_length=1, max_length=1024, description="Serial port path; must match DLCC_SERIAL_ALLOWLIST.")
    baudrate: int = Field(DEFAULT_BAUDRATE, ge=1200, le=20_000_000, description="Baud rate (bit/s).")
    device_id: int = Field(1, ge=0, le=252, description="Protocol 2.0 id of the gateway (0..252).")

    @field_validator("port")
    @classmethod
    def _printable(cls, v: str) -> str:
        if any(ch in _CONTROL for ch in v):
            raise ValueError("port must not contain control characters")
        return v


class DeployRequest(GatewayTarget):
    force: bool = Field(False, description="Deploy a controller whose verification did not pass.")
    reason: str | None = Field(
        None, max_length=2000, description="Why (required, non-empty, with force on an unverified job)."
    )


class RunRequest(GatewayTarget):
    realtime: bool | None = Field(
        None, description="Pace the run to wall-clock time (register 53); null leaves it unchanged."
    )


class GatewayRunRequest(RunRequest):
    """``POST /gateway/run``: optionally only if the armed slot holds a given controller."""

    expected_crc: int | None = Field(
        None,
        ge=0,
        le=0xFFFFFFFF,
        description="RUN only if the armed slot's CRC-32 (as the device computed it) is this one; else 409, "
        "nothing sent. The CRC of a deployment is `crc32` in its result and history.",
    )
    job_id: str | None = Field(
        None,
        pattern=ID_PATTERN,
        description="RUN only if the armed slot holds this job's gain table (its CRC-32); else 409, nothing "
        "sent. At most one of `expected_crc` and `job_id`; without either the slot is run as armed.",
    )

    @model_validator(mode="after")
    def _one_expectation(self) -> GatewayRunRequest:
        if self.expected_crc is not None and self.job_id is not None:
            raise ValueError("give expected_crc or job_id, not both")
        return self


class DeployResult(BaseModel):
    """A verified upload: the device computed the same CRC-32 as the host (and armed the slot)."""

    deployment_id: int | None = Field(description="Row in the job's deployment history (null if not stored).")
    job_id: str
    verified: bool
    armed: bool
    crc32: int
    crc32_hex: str
    bytes: int = Field(description="Slot size (bytes).")
    packets: int = Field(description="Instruction packets answered.")
    retries: int = Field(description="Failed exchanges that were resent.")
    attempts: int
    duration_s: float
    chunk_bytes: int
    port: str
    baudrate: int
    device_id: int
    forced: bool
    reason: str | None
    job_verified: bool
    device: dict[str, Any]


class DeploymentView(BaseModel):
    id: int
    job_id: str
    port: str
    baudrate: int
    device_id: int
    forced: bool
    reason: str | None
    job_verified: bool | None = Field(description="Whether the job's verification had passed.")
    outcome: DeploymentOutcome
    status_code: int = Field(description="HTTP status the attempt was answered with.")
    armed: bool | None
    crc32: int | None
    crc32_hex: str | None
    bytes: int | None
    packets: int | None
    retries: int | None
    duration_s: float | None
    error_type: str | None
    error: str | None
    created_at: datetime


class DeploymentList(BaseModel):
    items: list[DeploymentView]
    total: int
    limit: int
    offset: int


class PortView(BaseModel):
    port: str
    realpath: str
    patterns: list[str] = Field(description="Allowlist entries this port matches.")
    busy: bool = Field(description="Another gateway operation held the port; it was not probed.")
    answer: dict[str, Any] | None = Field(
        description="What answered a PING at device_id (model number, firmware, info and status of a "
        "DLCC gateway), or null if nothing did."
    )


class PortList(BaseModel):
    allowlist: list[str]
    baudrate: int
    device_id: int
    ports: list[PortView]


class GatewayErrorBody(BaseModel):
    detail: str
    error_type: str = Field(description="Gateway error class (NoAnswerError, WrongDofError, ...).")
    deployment_id: int | None = None
