"""The job page's "Deploy to arm" section (``static/deploy.js``), served server-side.

The browser never holds the server's token: these endpoints call the gateway services
(:mod:`app.services.deploy`, :mod:`app.services.devices`) in-process, behind
:class:`app.http.deps.PageAuth` (``X-DLCC-Page: 1``, same origin, and outside development mode
the token the user typed, sent as ``X-DLCC-Token``).

- ``GET  /jobs/{id}/deploy/ports?device_id=&baudrate=``: allowlisted ports and what answers.
- ``POST /jobs/{id}/deploy`` ``{port, device_id, baudrate, force, reason}``: upload, verify, arm.
- ``GET  /jobs/{id}/deploy/history``: the job's deployment history (newest first).
- ``POST /jobs/{id}/deploy/run`` ``{port, device_id, baudrate, realtime}`` (refused, 409, unless
  the device's slot holds this job's controller: CRC-32 compared first), ``POST .../stop``.
- ``GET  /jobs/{id}/deploy/telemetry?port=&device_id=&baudrate=``.

Answers are the API's own (status code and JSON body), so the page shows the API's words.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import Annotated, Any, TypeVar

from fastapi import APIRouter, Query, Request
from fastapi import Path as PathParam
from fastapi.responses import JSONResponse, Response
from pydantic import BaseModel, ValidationError
from starlette.concurrency import run_in_threadpool

from app.http.deps import PageScriptAuth, ReadAuth, SettingsDep, StoreDep
from app.http.errors import validation_response
from app.http.views import json_body, page_responses
from app.schemas import format_validation_errors
from app.schemas.gateway import DEFAULT_BAUDRATE, DeployRequest, GatewayTarget, RunRequest
from app.schemas.ids import ID_PATTERN
from app.services import deploy as deploy_service
from app.services import devices

router = APIRouter(tags=["web"])
SCRIPT = page_responses(200, 400, 401, 403, 404, 409, 413, 422, 429, 502, 504, media="application/json")
JobId = Annotated[str, PathParam(pattern=ID_PATTERN)]
Baud = Annotated[int, Query(ge=1200, le=20_000_000)]
DeviceId = Annotated[int, Query(ge=0, le=252)]

Body = TypeVar("Body", bound=BaseModel)


def _answer(out: Any) -> Response:
    if isinstance(out, BaseModel):
        return JSONResponse(out.model_dump(mode="json"))
    return JSONResponse(out)


async def _body(request: Request, model: type[Body]) -> Body | JSONResponse:
    """The JSON body as ``model`` (keys the model does not know are dropped), or the error answer."""
    try:
        raw = json.loads(await request.body() or b"{}")
    except (ValueError, UnicodeDecodeError):
        return JSONResponse({"detail": "the body is not JSON"}, status_code=400)
    except RecursionError:  # the decoder's own depth limit: an answer, not a 500
        return JSONResponse({"detail": "the body is nested too deeply to be a request"}, status_code=400)
    if not isinstance(raw, dict):
        return JSONResponse({"detail": "the body must be a JSON object"}, status_code=400)
    raw = {k: v for k, v in raw.items() if k in model.model_fields}
    try:
        return model.model_validate(raw)
    except ValidationError as exc:
        return validation_response(format_validation_errors(exc.errors()))


async def _post(request: Request, model: type[Body], call: Callable[[Body], Any]) -> Response:
    """Parse the body into ``model``, then run the (blocking, serial-port) service in a thread."""
    body = await _body(request, model)
    if isinstance(body, Response):
        return body
    return _answer(await run_in_threadpool(call, body))


@router.get("/jobs/{job_id}/deploy/ports", responses=SCRIPT)
def deploy_ports(
    job_id: JobId,
    settings: SettingsDep,
    _auth: PageScriptAuth,
    baudrate: Baud = DEFAULT_BAUDRATE,
    device_id: DeviceId = 1,
    probe: bool = False,
) -> Response:
    return _answer(devices.ports(settings, baudrate, device_id, probe))


@router.post("/jobs/{job_id}/deploy", responses=SCRIPT, openapi_extra=json_body(DeployRequest))
async def deploy(
    request: Request, job_id: JobId, store: StoreDep, settings: SettingsDep, _auth: PageScriptAuth
) -> Response:
    return await _post(request, DeployRequest, lambda body: deploy_service.deploy(store, settings, job_id, body))


@router.get("/jobs/{job_id}/deploy/history", dependencies=[ReadAuth], responses=SCRIPT)
def deploy_history(job_id: JobId, store: StoreDep) -> Response:
    return _answer(deploy_service.history(store, job_id))


@router.post("/jobs/{job_id}/deploy/run", responses=SCRIPT, openapi_extra=json_body(RunRequest))
async def deploy_run(
    request: Request, job_id: JobId, store: StoreDep, settings: SettingsDep, _auth: PageScriptAuth
) -> Response:
    """RUN, refused (409) unless the device's slot holds this job's controller (CRC-32)."""
    return await _post(
        request,
        RunRequest,
        lambda body: devices.run(settings, body, deploy_service.slot_crc(store, job_id), "this job's"),
    )


@router.post("/jobs/{job_id}/deploy/stop", responses=SCRIPT, openapi_extra=json_body(GatewayTarget))
async def deploy_stop(request: Request, job_id: JobId, settings: SettingsDep, _auth: PageScriptAuth) -> Response:
    return await _post(request, GatewayTarget, lambda body: devices.stop(settings, body))


@router.get("/jobs/{job_id}/deploy/telemetry", responses=SCRIPT)
def deploy_telemetry(
    job_id: JobId,
    settings: SettingsDep,
    _auth: PageScriptAuth,
    port: Annotated[str, Query(min_length=1, max_length=1024)],
    baudrate: Baud = DEFAULT_BAUDRATE,
    device_id: DeviceId = 1,
) -> Response:
    try:
        target = GatewayTarget(port=port, baudrate=baudrate, device_id=device_id)
    except ValueError:
        return validation_response([("port", "port must not contain control characters")], prefix="query")
    return _answer(devices.telemetry(settings, target))
