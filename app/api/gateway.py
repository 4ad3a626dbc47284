"""Arm-gateway endpoints: deploy a job's controller, list the deployment history, list the
allowlisted serial ports (and what answers a PING on each), run, stop, telemetry.

Thin adapters over :mod:`app.services.deploy` and :mod:`app.services.devices` (port policy in
:mod:`app.gateway.ports`). Every operation that touches a serial port first checks it against
``DLCC_SERIAL_ALLOWLIST``: a port off the list is answered 403 before anything is opened; a port
busy with another operation is a 409. Gateway failures never surface as 500: no answer /
deadline passed -> 504, a device that answered wrongly or a port that cannot be used -> 502; the
body names the error class (``error_type``).
"""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Body, Query

from app.api.jobs import JobId
from app.api.offloop_body import OffLoopBodyRoute
from app.http.deps import ReadAuth, SettingsDep, StoreDep, WriteAuth
from app.http.errors import ErrorBody, ValidationErrorBody, validation_response
from app.schemas.gateway import (
    DEFAULT_BAUDRATE,
    DeploymentList,
    DeployRequest,
    DeployResult,
    GatewayErrorBody,
    GatewayRunRequest,
    GatewayTarget,
    PortList,
    RunRequest,
)
from app.services import deploy, devices

router = APIRouter(tags=["gateway"], route_class=OffLoopBodyRoute)

Baudrate = Annotated[int, Query(ge=1200, le=20_000_000)]
DeviceId = Annotated[int, Query(ge=0, le=252)]

_TEXT = {
    400: ("The body could not be decoded (not UTF-8 JSON).", ErrorBody),
    401: ("Missing or invalid bearer token.", ErrorBody),
    403: ("The port is not on DLCC_SERIAL_ALLOWLIST (nothing was opened).", ErrorBody),
    413: ("Request body too large.", ErrorBody),
    429: ("Too many requests with a wrong token from this address (see Retry-After).", ErrorBody),
    404: ("No such job.", ErrorBody),
    409: ("The job has no gain table, its controller is unverified, or the port is busy.", ErrorBody),
    422: ("Invalid request: each entry names the field and the reason.", ValidationErrorBody),
    502: ("The device answered wrongly, or the port cannot be used.", GatewayErrorBody),
    504: ("No answer from the device (or the upload deadline passed).", GatewayErrorBody),
}


def _responses(*codes: int) -> dict[int | str, dict[str, Any]]:
    if 401 in codes:  # every token check is rate limited
        codes = (*codes, 429)
    return {c: {"description": _TEXT[c][0], "model": _TEXT[c][1]} for c in codes}


@router.post(
    "/jobs/{job_id}/deploy",
    response_model=DeployResult,
    dependencies=[WriteAuth],
    responses=_responses(400, 401, 403, 404, 409, 413, 422, 502, 504),
    summary="Push a job's controller to an arm gateway",
    description="Uploads the job's gain table to the gateway at `port` (on `DLCC_SERIAL_ALLOWLIST`, else 403 "
    "before anything is opened), verifies it by reading back the slot's CRC-32 and arms it. A controller "
    "whose verification did not pass is refused (409) unless `force` is true and a `reason` is given; so is "
    "a device that is running a controller (an upload would halt the arm). Every attempt on an existing job "
    "is recorded in its deployment history (the newest 200 are kept).",
)
def deploy_job(job_id: JobId, body: Annotated[DeployRequest, Body()], store: StoreDep, settings: SettingsDep) -> Any:
    return deploy.deploy(store, settings, job_id, body)


@router.get(
    "/jobs/{job_id}/deployments",
    response_model=DeploymentList,
    dependencies=[ReadAuth],
    responses=_responses(401, 404, 422),
    summary="A job's deployment history",
)
def job_deployments(
    job_id: JobId,
    store: StoreDep,
    limit: Annotated[int, Query(ge=1, le=200)] = 50,
    offset: Annotated[int, Query(ge=0, le=1_000_000_000)] = 0,
) -> Any:
    """Every attempt to deploy the job (successful or not), newest first."""
    return deploy.history(store, job_id, limit=limit, offset=offset)


@router.get(
    "/gateway/ports",
    response_model=PortList,
    dependencies=[WriteAuth],
    responses=_responses(401, 422),
    summary="Allowlisted serial ports and what answers on each",
)
def gateway_ports(
    settings: SettingsDep,
    baudrate: Baudrate = DEFAULT_BAUDRATE,
    device_id: DeviceId = 1,
    probe: Annotated[bool, Query(description="Send each device a PING (nothing is opened otherwise).")] = False,
) -> PortList:
    """The existing character devices named by `DLCC_SERIAL_ALLOWLIST` (globs expanded, at most 64). Only
    with `probe=true` is each sent a PING at `device_id`: names of the same device (symlinks) share one
    probe, sent through an exact allowlist entry when one names it; a device busy with another operation is
    not probed (`busy: true`)."""
    return devices.ports(settings, baudrate, device_id, probe)


_STATUS_DOC = "Device status: state, flags, last_command, last_result (plus port, baudrate, device_id)."


@router.post(
    "/gateway/run",
    response_model=dict[str, Any],
    dependencies=[WriteAuth],
    responses=_responses(400, 401, 403, 404, 409, 413, 422, 502, 504),
    summary="Start the armed controller",
    description="Command RUN on the gateway (it re-checks the slot's CRC). With `expected_crc`, or `job_id` "
    "(the CRC-32 of that job's gain table, as deployed), RUN is sent only if the armed slot holds that "
    "controller: else 409 naming the armed CRC-32 and the expected one, and nothing is sent. Without either, "
    "whatever slot is armed runs (as before). " + _STATUS_DOC,
)
def gateway_run(body: Annotated[GatewayRunRequest, Body()], settings: SettingsDep, store: StoreDep) -> Any:
    expected, whose = body.expected_crc, ""
    if body.job_id is not None:
        expected, whose = deploy.slot_crc(store, body.job_id), f"job {body.job_id}'s"
    target = RunRequest.model_validate(body.model_dump(include=set(RunRequest.model_fields)))
    return devices.run(settings, target, expected, whose)


@router.post(
    "/gateway/stop",
    response_model=dict[str, Any],
    dependencies=[WriteAuth],
    responses=_responses(400, 401, 403, 409, 413, 422, 502, 504),
    summary="Stop a run",
    description="Command STOP on the gateway. " + _STATUS_DOC,
)
def gateway_stop(body: Annotated[GatewayTarget, Body()], settings: SettingsDep) -> Any:
    return devices.stop(settings, body)


def telemetry_target(port: str, baudrate: int, device_id: int) -> GatewayTarget | None:
    """The device named by telemetry's query parameters, or None if ``port`` is not printable."""
    try:
        return GatewayTarget(port=port, baudrate=baudrate, device_id=device_id)
    except ValueError:
        return None


@router.get(
    "/gateway/telemetry",
    response_model=dict[str, Any],
    dependencies=[WriteAuth],
    responses=_responses(401, 403, 409, 422, 502, 504),
    summary="Current telemetry of a gateway",
    description="tick, time (s), q (rad), qdot (rad/s), torque (N m), q_ref, q_d (rad), tracking, "
    "worst_tracking_error (rad), worst_torque_violation (N m), state, flags.",
)
def gateway_telemetry(
    settings: SettingsDep,
    port: Annotated[str, Query(min_length=1, max_length=1024)],
    baudrate: Baudrate = DEFAULT_BAUDRATE,
    device_id: DeviceId = 1,
) -> Any:
    target = telemetry_target(port, baudrate, device_id)
    if target is None:
        return validation_response([("port", "port must not contain control characters")], prefix="query")
    return devices.telemetry(settings, target)
