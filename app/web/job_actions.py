"""Actions on a job from its page: ``POST /jobs/{id}/cancel`` (the progress box's "Cancel job").

A form post, checked like the submit form (:class:`app.http.deps.PageAuth`: same origin, the
session's CSRF token, and the server's own token in development mode or the one typed in the
form otherwise), so a job can be cancelled from the page in development mode too, where the
JSON API never accepts the public default token. Answers: 303 back to the job page; the page
with the reason at the top when refused (422 wrong token, 409 already finished); 404 unknown.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, HTTPException, Request
from fastapi import Path as PathParam
from fastapi.responses import RedirectResponse, Response
from starlette.concurrency import run_in_threadpool

from app.http.deps import TOKEN_REFUSED, PageFormAuth, SettingsDep, StoreDep
from app.http.views import form_body, page_responses
from app.schemas.ids import ID_PATTERN
from app.services import jobs
from app.services.errors import Conflict, NotFound
from app.web.routes import render_job_page

router = APIRouter(tags=["web"])
JobId = Annotated[str, PathParam(pattern=ID_PATTERN)]


@router.post(
    "/jobs/{job_id}/cancel",
    status_code=303,
    responses=page_responses(200, 403, 404, 409, 422, 429),
    openapi_extra=form_body({"csrf": "The page's CSRF token.", "token": "DLCC_API_TOKEN (outside development mode)."}),
)
async def cancel_from_page(
    request: Request, job_id: JobId, store: StoreDep, settings: SettingsDep, token_ok: PageFormAuth
) -> Response:
    """Cancel a queued or running job (a finished one: 409, as ``POST /api/v1/jobs/{id}/cancel``)."""
    if not token_ok:
        return await run_in_threadpool(render_job_page, request, job_id, store, settings, 422, TOKEN_REFUSED)
    try:
        await run_in_threadpool(jobs.cancel, store, job_id)
    except NotFound as exc:
        raise HTTPException(status_code=404, detail=str(exc)) from exc
    except Conflict as exc:
        notice = f"not cancelled: {exc}"
        return await run_in_threadpool(render_job_page, request, job_id, store, settings, 409, notice)
    return RedirectResponse(f"/jobs/{job_id}", status_code=303)
