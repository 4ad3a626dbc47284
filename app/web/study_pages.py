"""The studies list, the study page and its plot.

- ``GET /studies``: every study, newest first (50 a page, ``?offset=``), with its status,
  progress, axes and points by outcome, each linking to its page.
- ``GET /studies/{id}``: live progress (``static/study.js`` polls ``GET /api/v1/studies/{id}``
  and redraws the plot as points end), the plot (:mod:`app.web.study_plots`: capacity against
  the parameter, a load diagram against the payload's centre-of-mass offset, or a map over the
  workspace for a goal grid) and the table with what binds at each point, each point linking to
  its job's page.
- ``GET /api/v1/studies/{id}/plot.png``: that plot.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, HTTPException, Query, Request
from fastapi import Path as PathParam
from fastapi.responses import HTMLResponse, Response
from starlette.concurrency import run_in_threadpool

from app.db.studies import StudyStore
from app.http.deps import ReadAuth, StoreDep
from app.http.views import API_PREFIX, page_responses, responses
from app.schemas.ids import ID_PATTERN
from app.schemas.study import axis_label, is_load_diagram
from app.services import studies
from app.web import study_plots
from app.web.routes import page

router = APIRouter(tags=["web"])
plot_router = APIRouter(prefix=f"{API_PREFIX}/studies", tags=["studies"])
StudyId = Annotated[str, PathParam(pattern=ID_PATTERN)]
PAGE_SIZE = 50


@router.get("/studies", response_class=HTMLResponse, dependencies=[ReadAuth], responses=page_responses(401, 429))
def studies_page(
    request: Request, store: StoreDep, offset: Annotated[int, Query(ge=0, le=1_000_000_000)] = 0
) -> HTMLResponse:
    """Every study, newest first: status, points done, axes and outcomes."""
    items, total = studies.listing(StudyStore(store), limit=PAGE_SIZE, offset=offset)
    context = {"items": items, "total": total, "offset": offset, "page_size": PAGE_SIZE, "axis_label": axis_label}
    return page(request, "studies.html", context)


@router.get(
    "/studies/{study_id}",
    response_class=HTMLResponse,
    dependencies=[ReadAuth],
    responses=page_responses(401, 404, 429),
)
def study_page(request: Request, study_id: StudyId, store: StoreDep) -> HTMLResponse:
    """One study: progress, its curve or map, and its table."""
    study_store = StudyStore(store)
    view = studies.view(study_store, study_id)
    base = studies.get(study_store, study_id).spec.get("base", {})
    paths = [a.path for a in view.axes]
    context = {
        "study": view,
        "paths": paths,
        "labels": [axis_label(p) for p in paths],
        "load_diagram": is_load_diagram(paths),
        "plot": study_plots.kind(view, base),
        "terminal": view.status in ("finished", "cancelled"),
    }
    return page(request, "study.html", context)


@plot_router.get(
    "/{study_id}/plot.png",
    dependencies=[ReadAuth],
    summary="The plot of a study (PNG)",
    description="Capacity and bound against the parameter (one axis), or the capacity over the workspace "
    "(a goal grid) or over the two parameters; points still running are drawn as pending.",
    responses={**responses(401, 404, 409, 422), 200: {"description": "The plot.", "content": {"image/png": {}}}},
)
async def study_plot(study_id: StudyId, store: StoreDep) -> Response:
    study_store = StudyStore(store)
    view = await run_in_threadpool(studies.view, study_store, study_id)
    base = studies.get(study_store, study_id).spec.get("base", {})
    try:
        png = await run_in_threadpool(study_plots.render, view, base)
    except study_plots.NoPlot as exc:
        raise HTTPException(status_code=409, detail=str(exc)) from exc
    return Response(png, media_type="image/png", headers={"Cache-Control": "no-store"})
