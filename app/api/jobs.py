"""``/api/v1/jobs``: submit, list, inspect, fetch result and gain table, cancel.

Thin adapters over :mod:`app.services.jobs`; its domain errors become responses in
:mod:`app.http.errors`."""

from __future__ import annotations

import asyncio
import time
from collections.abc import Iterator
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Body, Header, Path, Query, Request, Response
from fastapi.responses import FileResponse, StreamingResponse
from starlette.concurrency import run_in_threadpool

from app.api.offloop_body import OffLoopBodyRoute
from app.db.models import TERMINAL_STATUSES as TERMINAL
from app.http import urdf_upload
from app.http.deps import QueueDep, ReadAuth, SettingsDep, StoreDep, WriteAuth
from app.http.examples import JOB_EXAMPLES
from app.http.views import API_PREFIX, JobList, JobView, job_view, responses
from app.schemas import GainTableDocument, JobDocument, JobStatus, ResultDocument
from app.schemas.ids import ID_PATTERN
from app.services import controller_download, downloads, jobs
from app.services.errors import Conflict

router = APIRouter(prefix="/jobs", tags=["jobs"], route_class=OffLoopBodyRoute)

JobId = Annotated[str, Path(description="Job id (UUID).", pattern=ID_PATTERN)]


@router.post(
    "",
    status_code=202,
    response_model=JobView,
    dependencies=[WriteAuth],
    responses=responses(400, 401, 409, 413, 422, 429, 503),
    summary="Submit a job",
    description="Validates the job document, stores it, queues it and answers 202 with the job's URL in "
    "`Location`. With an `Idempotency-Key`, the same key and body return the same job (looked up before "
    "any check); the same key with a different body is a 409. The check runs off the event loop with a "
    "time cap (`DLCC_VALIDATION_TIMEOUT`); a saturated checker answers 503 with `Retry-After`. Instead of "
    "JSON, a `multipart/form-data` form: `document` (the job as JSON text) and `urdf` (the URDF file, "
    "read into robot.urdf).",
    openapi_extra=urdf_upload.OPENAPI,
)
async def submit_job(
    document: Annotated[JobDocument, Body(openapi_examples=JOB_EXAMPLES)],
    request: Request,
    response: Response,
    store: StoreDep,
    queue: QueueDep,
    settings: SettingsDep,
    idempotency_key: Annotated[
        str | None,
        Header(
            alias="Idempotency-Key",
            pattern=r"^[ -~]{1,200}$",
            description="Client-chosen key (<= 200 chars).",
        ),
    ] = None,
) -> Any:
    submitted = await run_in_threadpool(jobs.replay, store, document, idempotency_key)
    if submitted is None:
        checked = await request.app.state.checker.check(document)
        submitted = await run_in_threadpool(
            jobs.submit, store, queue, settings, checked, idempotency_key=idempotency_key
        )
    if not submitted.created:
        response.headers["Idempotent-Replayed"] = "true"
    response.headers["Location"] = f"{API_PREFIX}/jobs/{submitted.job.id}"
    return job_view(submitted.job)


@router.get(
    "", response_model=JobList, dependencies=[ReadAuth], responses=responses(401, 422), summary="List jobs"
)
def list_jobs(
    store: StoreDep,
    status: Annotated[JobStatus | None, Query(description="Only jobs in this state.")] = None,
    limit: Annotated[int, Query(ge=1, le=100)] = 20,
    offset: Annotated[int, Query(ge=0, le=1_000_000_000)] = 0,
) -> JobList:
    """Newest first."""
    items, total = jobs.page(store, limit=limit, offset=offset, status=status)
    nxt = None
    if offset + len(items) < total:
        nxt = f"{API_PREFIX}/jobs?limit={limit}&offset={offset + limit}" + (
            f"&status={status.value}" if status else ""
        )
    return JobList(items=[job_view(j) for j in items], total=total, limit=limit, offset=offset, next=nxt)


@router.get(
    "/{job_id}",
    response_model=JobView,
    dependencies=[ReadAuth],
    responses=responses(401, 404, 422),
    summary="One job",
)
def get_job(job_id: JobId, store: StoreDep) -> Response:
    """Status, progress (fraction, stage, IPOPT iteration), attempts, timestamps, error, summary."""
    # Serialised directly (skips a second validation pass): this is the hot polling endpoint.
    return Response(job_view(jobs.get(store, job_id)).model_dump_json(), media_type="application/json")


MAX_WAIT_S = 60.0  # longest ?wait= on the result route: a held request holds a connection
WAIT_POLL_S = 0.25


@router.get(
    "/{job_id}/result",
    dependencies=[ReadAuth],
    responses=responses(401, 404, 409, 422),
    response_model=ResultDocument,
    summary="Full result document",
)
async def get_result(
    job_id: JobId,
    store: StoreDep,
    wait: Annotated[
        float,
        Query(
            ge=0,
            le=MAX_WAIT_S,
            description=f"Seconds to wait for a queued or running job to end before answering 409 (at most "
            f"{MAX_WAIT_S:g}; 0 = answer at once).",
        ),
    ] = 0.0,
) -> Response:
    """The result document of a finished job (README, "The result document"), as stored: its
    JSON text is sent in chunks as read from the database, never parsed per request. With
    ``?wait=s`` the answer waits until the job has a result or ``s`` seconds have passed."""
    deadline = time.monotonic() + wait
    while True:
        try:
            text = await run_in_threadpool(jobs.result_text, store, job_id)
            return StreamingResponse(_chunks(text), media_type="application/json")
        except Conflict:
            if time.monotonic() >= deadline or (await run_in_threadpool(jobs.get, store, job_id)).status in TERMINAL:
                raise
        await asyncio.sleep(min(WAIT_POLL_S, max(0.0, deadline - time.monotonic())))


CHUNK = 1 << 20  # characters per piece of a streamed result document


def _chunks(text: str) -> Iterator[bytes]:
    for i in range(0, len(text), CHUNK):
        yield text[i : i + CHUNK].encode()


@router.get(
    "/{job_id}/gains",
    dependencies=[ReadAuth],
    response_model=GainTableDocument,
    responses={
        **responses(401, 404, 409, 422, 503),
        200: {
            "description": "The gain table (JSON, `dlcc-gain-table/1`), or CSV with `?format=csv`.",
            "content": {"application/json": {}, "text/csv": {"schema": {"type": "string"}}},
        },
    },
    summary="Gain table (JSON or CSV)",
)
def get_gains(
    job_id: JobId,
    request: Request,
    store: StoreDep,
    settings: SettingsDep,
    format: Annotated[Literal["json", "csv"], Query()] = "json",
) -> Response:
    """Streamed from a file rendered once per job (:mod:`app.services.downloads`), never parsed
    per request."""
    path = downloads.gains_file(store, settings.data_dir, request.app.state.heavy_reads, job_id, format)
    if format == "csv":
        return FileResponse(
            path,
            media_type="text/csv; charset=utf-8",
            headers={"Content-Disposition": f'attachment; filename="gains-{job_id}.csv"'},
        )
    return FileResponse(path, media_type="application/json")


@router.get(
    "/{job_id}/controller.zip",
    dependencies=[ReadAuth],
    responses={
        **responses(401, 404, 409, 422, 503),
        200: {"description": "The C99 controller library (zip).", "content": {"application/zip": {}}},
    },
    summary="Controller as C99 firmware (zip)",
)
def get_controller_zip(
    job_id: JobId,
    request: Request,
    store: StoreDep,
    settings: SettingsDep,
    force: Annotated[bool, Query(description="Export a controller that did not pass verification.")] = False,
) -> Response:
    """``dlcc export --c`` as a download (docs/firmware.md); 409 for an unverified controller
    unless ``force``."""
    path = controller_download.controller_file(store, settings.data_dir, request.app.state.heavy_reads, job_id, force)
    return FileResponse(
        path,
        media_type="application/zip",
        headers={"Content-Disposition": f'attachment; filename="controller-{job_id}.zip"'},
    )


@router.post(
    "/{job_id}/cancel",
    status_code=202,
    response_model=JobView,
    dependencies=[WriteAuth],
    responses=responses(401, 404, 409, 422),
    summary="Cancel a queued or running job",
)
def cancel_job(job_id: JobId, store: StoreDep) -> JobView:
    """Queued jobs are cancelled at once; running solves are stopped within about a second."""
    return job_view(jobs.cancel(store, job_id))
