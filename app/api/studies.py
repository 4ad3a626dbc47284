"""``/api/v1/studies``: submit a study (a base job document and one or two axes), list, inspect,
read the table (JSON or CSV), cancel.

Thin adapters over :mod:`app.services.studies`; its domain errors become responses in
:mod:`app.http.errors` (a bad axis or point is a 422 naming ``axes.N.path`` or
``points.N.<field>``)."""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Path, Query, Request, Response
from starlette.concurrency import run_in_threadpool

from app.api.offloop_body import OffLoopBodyRoute
from app.db.studies import StudyStore
from app.http.deps import QueueDep, ReadAuth, SettingsDep, StoreDep, WriteAuth
from app.http.views import API_PREFIX, responses
from app.schemas.ids import ID_PATTERN
from app.schemas.study import StudyList, StudyRequest, StudyView
from app.services import studies
from app.services.errors import DocumentRejected

router = APIRouter(prefix="/studies", tags=["studies"], route_class=OffLoopBodyRoute)

StudyId = Annotated[str, Path(description="Study id (UUID).", pattern=ID_PATTERN)]


def _store(store: StoreDep) -> StudyStore:
    return StudyStore(store)


@router.post(
    "",
    status_code=201,
    response_model=StudyView,
    dependencies=[WriteAuth],
    responses=responses(400, 401, 413, 422, 429, 503),
    summary="Submit a study",
    description="Expands the base document over the axes (every combination; the first axis varies slowest), "
    "checks every point like a job, stores the study and one job per point in one transaction, and queues "
    "the jobs. Answers 201 with the study and its URL in `Location`. A bad axis path or an invalid point is "
    "a 422 naming `axes.N.path` or `points.N.<field>` and the values of that point. The points are checked off "
    "the event loop within one time cap (`DLCC_VALIDATION_TIMEOUT`); a saturated checker answers 503 with "
    "`Retry-After`.",
)
async def submit_study(
    body: StudyRequest, request: Request, response: Response, store: StoreDep, queue: QueueDep, settings: SettingsDep
) -> StudyView:
    study_store = _store(store)
    points = await run_in_threadpool(studies.points_of, body, settings)
    # the points are checked as jobs are: in the checker's processes, within its time cap
    found = await request.app.state.checker.check_many([p.document for p in points])
    problems = studies.point_problems(points, found) or await run_in_threadpool(studies.work_problems, points, settings)
    if problems:
        raise DocumentRejected(problems)
    study = await run_in_threadpool(studies.create, study_store, queue, settings, body, points)
    response.headers["Location"] = f"{API_PREFIX}/studies/{study.id}"
    return await run_in_threadpool(studies.view, study_store, study.id)


@router.get(
    "", response_model=StudyList, dependencies=[ReadAuth], responses=responses(401, 422), summary="List studies"
)
def list_studies(
    store: StoreDep,
    limit: Annotated[int, Query(ge=1, le=100)] = 20,
    offset: Annotated[int, Query(ge=0, le=1_000_000_000)] = 0,
) -> StudyList:
    """Newest first, without their points."""
    items, total = studies.listing(_store(store), limit=limit, offset=offset)
    return StudyList(items=items, total=total, limit=limit, offset=offset)


@router.get(
    "/{study_id}",
    response_model=StudyView,
    dependencies=[ReadAuth],
    responses=responses(401, 404, 422),
    summary="One study: status, done/total and its points",
)
def get_study(study_id: StudyId, store: StoreDep) -> StudyView:
    return studies.view(_store(store), study_id)


@router.get(
    "/{study_id}/table",
    dependencies=[ReadAuth],
    response_model=StudyView,
    responses={
        **responses(401, 404, 422),
        200: {
            "description": "The table: the study (JSON), or CSV with `?format=csv` (index, one column per axis, "
            "job_id, status, dlcc_kg, open_loop_dlcc_kg, verified, binding: what limits the payload, the one "
            "active longest first, joined by '; ').",
            "content": {"application/json": {}, "text/csv": {"schema": {"type": "string"}}},
        },
    },
    summary="The table of a study (JSON or CSV)",
)
def get_table(
    study_id: StudyId, store: StoreDep, format: Annotated[Literal["json", "csv"], Query()] = "json"
) -> Response:
    table = studies.view(_store(store), study_id)
    if format == "csv":
        return Response(
            studies.table_csv(table),
            media_type="text/csv; charset=utf-8",
            headers={"Content-Disposition": f'attachment; filename="study-{study_id}.csv"'},
        )
    return Response(table.model_dump_json(), media_type="application/json")


@router.post(
    "/{study_id}/cancel",
    status_code=202,
    response_model=StudyView,
    dependencies=[WriteAuth],
    responses=responses(401, 404, 409, 422),
    summary="Cancel a study (every queued or running point)",
)
def cancel_study(study_id: StudyId, request: Request, store: StoreDep) -> StudyView:
    """Queued points are cancelled at once; running ones are stopped within about a second;
    finished points keep their results. A study whose points have all ended answers 409."""
    return studies.cancel(_store(store), study_id)
