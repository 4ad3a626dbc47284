"""Response models of the jobs API."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from pydantic import BaseModel, Field

from app.db.models import Job, JobStatus
from app.services.errors import public_error

API_PREFIX = "/api/v1"


class JobSummary(BaseModel):
    """The headline numbers of a finished job (null until then)."""

    dlcc_kg: float | None = Field(None, description="Capacity of the controller as verified (kg).")
    open_loop_dlcc_kg: float | None = Field(None, description="Open-loop optimal capacity: the upper bound (kg).")
    verified: bool | None = Field(None, description="Whether the independent simulation passed.")
    solve_seconds: float | None = Field(None, description="Time inside the solver pipeline (s).")


class JobView(BaseModel):
    """State of one job: status, live progress, attempts, timestamps, error, result summary."""

    id: str
    name: str
    status: JobStatus
    progress: float = Field(description="0..1 over the whole pipeline.")
    stage: str = Field(description="Pipeline stage (bound, design, verify, ...).")
    iteration: int = Field(description="IPOPT iteration within the current stage.")
    message: str
    attempts: int
    worker_id: str | None
    cancel_requested: bool
    error: str | None = Field(description="Why the job failed (or the infeasibility reason).")
    infeasibility_reason: str | None
    dlcc_kg: float | None = Field(description="Same as summary.dlcc_kg.")
    summary: JobSummary
    created_at: datetime
    updated_at: datetime
    started_at: datetime | None
    finished_at: datetime | None
    heartbeat_at: datetime | None
    links: dict[str, str]


class JobList(BaseModel):
    items: list[JobView]
    total: int
    limit: int
    offset: int
    next: str | None = Field(description="URL of the next page, or null.")


def job_view(job: Job) -> JobView:
    base = f"{API_PREFIX}/jobs/{job.id}"
    return JobView(
        id=job.id,
        name=job.name or "",
        status=JobStatus(job.status),
        progress=float(job.progress or 0.0),
        stage=job.stage or "",
        iteration=int(job.iteration or 0),
        message=public_error(job.message) or "",
        attempts=int(job.attempts or 0),
        worker_id=job.worker_id,
        cancel_requested=bool(job.cancel_requested),
        error=public_error(job.error),
        infeasibility_reason=public_error(job.error) if job.status == JobStatus.infeasible else None,
        dlcc_kg=job.dlcc_kg,
        summary=JobSummary(
            dlcc_kg=job.dlcc_kg,
            open_loop_dlcc_kg=job.open_loop_dlcc_kg,
            verified=job.verified,
            solve_seconds=job.solve_seconds,
        ),
        created_at=job.created_at,
        updated_at=job.updated_at,
        started_at=job.started_at,
        finished_at=job.finished_at,
        heartbeat_at=job.heartbeat_at,
        links={
            "self": base,
            "result": f"{base}/result",
            "gains": f"{base}/gains",
            "cancel": f"{base}/cancel",
        },
    )


def responses(*codes: int) -> dict[int | str, dict[str, Any]]:
    from app.http.errors import ErrorBody, ValidationErrorBody

    text = {
        400: "The body could not be decoded (not UTF-8 JSON).",
        401: "Missing or invalid bearer token.",
        404: "No such job.",
        409: "Not possible in the job's current state.",
        413: "Request body too large.",
        422: "Invalid request: each entry names the field and the reason.",
        429: "Too many requests with a wrong token from this address (see Retry-After).",
        503: "Busy (document checks saturated) or database unavailable; see Retry-After.",
    }
    out: dict[int | str, dict[str, Any]] = {}
    if 401 in codes and 429 not in codes:  # every token check is rate limited
        codes = (*codes, 429)
    for c in codes:
        out[c] = {"description": text[c], "model": ValidationErrorBody if c == 422 else ErrorBody}
    return out


PAGE_TEXT = {
    200: "The page.",
    303: "Submitted: the job's page (Location).",
    400: "Malformed request, or a Host this service does not answer for.",
    401: "Missing or invalid token.",
    403: "Cross-site request, or a missing or stale page (CSRF) token.",
    404: "No such job.",
    409: "Not possible in the job's or device's current state.",
    413: "Request body too large.",
    422: "The form comes back with the reasons next to the fields.",
    429: "Too many requests with a wrong token from this address (see Retry-After).",
    502: "The device answered wrongly, or the port cannot be used.",
    503: "Busy checking other documents (see Retry-After).",
    504: "No answer from the device.",
}


def page_responses(*codes: int, media: str = "text/html") -> dict[int | str, dict[str, Any]]:
    """OpenAPI ``responses`` of a browser route: pages answer HTML (a form re-rendered with its
    errors, a "not found" page) or JSON (refusals raised before the page: auth, CSRF, limits)."""
    kinds = ("text/html", "application/json") if media == "text/html" else (media,)
    content = {kind: {"schema": {"type": "string"} if kind == "text/html" else {}} for kind in kinds}
    return {c: {"description": PAGE_TEXT[c], "content": content} for c in codes}


def form_body(fields: dict[str, str]) -> dict[str, Any]:
    """``openapi_extra`` declaring a url-encoded form body with string ``fields`` (name -> description)."""
    props = {name: {"type": "string", "description": text} for name, text in fields.items()}
    schema = {"type": "object", "properties": props, "additionalProperties": {"type": "string"}}
    return {"requestBody": {"required": True, "content": {"application/x-www-form-urlencoded": {"schema": schema}}}}


def json_body(model: type[BaseModel]) -> dict[str, Any]:
    """``openapi_extra`` declaring a JSON body shaped like ``model`` (read by the route itself)."""
    return {"requestBody": {"required": True, "content": {"application/json": {"schema": model.model_json_schema()}}}}
