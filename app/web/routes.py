"""HTML pages and the plot endpoint.

- ``GET /``: jobs list (newest first, select two or more to compare) and the submit form.
- ``POST /submit``: the form, handled server-side: checked by the API's own checks
  (:func:`app.services.validation.check`); on any problem the form comes back (422) with the
  reasons next to the fields and no job is created; otherwise it is submitted
  (:func:`app.services.jobs.submit`) and the browser is sent to its page (303). Same-origin posts
  only; token: the server's own in development mode, else the form's ``token`` field must equal
  ``DLCC_API_TOKEN`` (:class:`app.http.deps.PageAuth`).
- ``GET /jobs/{id}``: live progress (``static/job.js`` polls ``GET /api/v1/jobs/{id}``), then the
  summary, plots, animation and downloads.
- ``/jobs/{id}/deploy...``: the job page's "Deploy to arm" section, proxied server-side
  (:mod:`app.web.deploy`; the token never reaches the browser).
- ``GET /jobs/{id}/animation.json``: the planar animation's series, fetched by the job page
  (pages themselves read result summaries only, never ``series`` or ``gains``).
- ``GET /compare?ids=a,b``: the jobs' summaries side by side, their plots overlaid one chart per
  plot (``GET /api/v1/compare/plots/{name}.png?ids=a,b``, :mod:`app.web.plot_overlay`).
- ``GET /api/v1/jobs/{id}/plots/{name}.png|svg``: see :mod:`app.web.plots`.
"""

from __future__ import annotations

import hashlib
import logging
from pathlib import Path
from typing import Annotated, Any

from fastapi import APIRouter, HTTPException, Query, Request
from fastapi import Path as PathParam
from fastapi.responses import FileResponse, HTMLResponse, JSONResponse, RedirectResponse, Response
from fastapi.staticfiles import StaticFiles
from fastapi.templating import Jinja2Templates
from starlette.concurrency import run_in_threadpool
from starlette.datastructures import UploadFile

from app.db.models import TERMINAL_STATUSES, Job
from app.db.repo import LARGE_PARTS, JobStore
from app.http import urdf_upload
from app.http.deps import TOKEN_REFUSED, PageFormAuth, QueueDep, ReadAuth, SettingsDep, StoreDep
from app.http.security import page_csrf, set_session_cookie
from app.http.views import API_PREFIX, form_body, job_view, page_responses, responses
from app.schemas.ids import ID_PATTERN, is_id
from app.schemas.verification import figures_of
from app.services import as_deployed, jobs
from app.services import deploy as deploy_service
from app.services.errors import Conflict, NotFound
from app.services.file_cache import cached_file
from app.settings import Settings
from app.web import deploy, explain, forms, plot_overlay, plots
from app.web.plot_data import PlotUnavailable, dof
from app.web.plot_layout import FORMATS

log = logging.getLogger("dlcc.web")

HERE = Path(__file__).resolve().parent
templates = Jinja2Templates(directory=str(HERE / "templates"))
templates.env.globals.update(
    kg=explain.kg,
    num=explain.num,
    share=explain.share,
    robot_label=explain.robot_label,
    path_label=explain.path_label,
    name_parts=explain.name_parts,
    PLOTS=plots.PLOTS,
    plot_size=plots.pixel_size,
    ROBOT_CHOICES=forms.ROBOT_CHOICES,
    field_label=forms.field_label,
    problem_count=forms.problem_count,
    summary_items=forms.summary_items,
    TRAJECTORY_TYPES=forms.TRAJECTORY_TYPES,
    CONTROLLERS=forms.CONTROLLERS,
    MAX_JOINTS=forms.MAX_JOINTS,
    LINK_FIELDS=forms.LINK_FIELDS,
    HARMONIC_FIELDS=forms.HARMONIC_FIELDS,
    API=API_PREFIX,
)
templates.env.globals.update(as_deployed.TEMPLATE_GLOBALS)

router = APIRouter(tags=["web"])
router.include_router(deploy.router)
plots_router = APIRouter(prefix=f"{API_PREFIX}/jobs", tags=["plots"])
compare_router = APIRouter(prefix=f"{API_PREFIX}/compare", tags=["plots"])
JobId = Annotated[str, PathParam(pattern=ID_PATTERN)]
# ``ids`` parameters accepted (a list page's checkboxes, at most 100 rows; six are used): 2000
# allowed a refused URL of 160 kB, and the server closed such connections before the client had
# read the 422 (a reset, seen by the fuzz test under load).
MAX_IDS_PARAMS = 100


def static_files() -> StaticFiles:
    """The pages' scripts, styles and icon (mounted at ``/static`` by :func:`app.main.create_app`)."""
    return StaticFiles(directory=str(HERE / "static"))


def _job_context(job: Job) -> dict[str, Any]:
    """What the job and compare pages show, from the job's summary columns, its result summary
    and ``result_parts`` (read by :meth:`JobStore.get_summary`): never ``series`` or ``gains``.
    The planar animation fetches its series from :func:`animation` after the page loads."""
    result = job.result_summary or None
    parts = job.result_parts or {}
    view = job_view(job)
    series, gains = parts.get("series") or {}, parts.get("gains") or {}
    anim = None
    if result and series.get("samples") and series.get("planar") and gains.get("link_lengths"):
        anim = {"src": f"/jobs/{job.id}/animation.json", "samples": int(series["samples"])}
    binding = explain.binding_words((result or {}).get("binding") or []) if result else []
    ver = figures_of((result or {}).get("verification"))
    return {
        "job": view,
        "doc": job.document or {},
        "result": result,
        "parts": {"series": parts.get("series"), "gains": parts.get("gains")},
        "verdict": explain.verdict(str(job.status), result, job.error),
        "plot_names": plots.available(result, parts),
        "plot_size": lambda name, n=dof(result or {}): plots.pixel_size(name, n),
        "no_robustness": ver is not None and ver.max_tracking_error is not None and not ver.robustness,
        "animation": anim,
        "binding": binding,
        "terminal": str(job.status) in explain.TERMINAL,
    }


# ---------------------------------------------------------------------------- pages
def page(request: Request, name: str, context: dict[str, Any], status_code: int = 200) -> HTMLResponse:
    """A page with its per-session CSRF token (``csrf``); sets the session cookie when new."""
    csrf, new_session = page_csrf(request)
    response = templates.TemplateResponse(request, name, {**context, "csrf": csrf}, status_code=status_code)
    set_session_cookie(response, new_session)
    return response


def _index(
    request: Request,
    store: JobStore,
    settings: Any,
    values: dict[str, str] | None = None,
    errors: dict[str, list[str]] | None = None,
    offset: int = 0,
    status_code: int = 200,
    show_jobs: bool = True,
) -> HTMLResponse:
    listed, total = jobs.listing(store, limit=50, offset=offset) if show_jobs else ([], 0)
    rows = [{"job": job_view(item.job), "doc": item.document} for item in listed]
    robust = store.robust_capacities([r["job"].id for r in rows if r["doc"].get("uncertainty")])
    for row in rows:
        row["robust_kg"] = robust.get(row["job"].id)
    done = [r["job"].id for r in rows if r["job"].status.value == "succeeded"][:2]
    return page(
        request,
        "index.html",
        {
            "rows": rows,
            "total": total,
            "offset": offset,
            "newest_pair": done if len(done) == 2 else None,
            "v": values or forms.values_from_document(forms.default_document()),
            "errors": errors or {},
            "examples": forms.examples(),
            "ask_token": not settings.development,
        },
        status_code=status_code,
    )


@router.get("/", response_class=HTMLResponse, dependencies=[ReadAuth], responses=page_responses(401, 429))
def index(
    request: Request,
    store: StoreDep,
    settings: SettingsDep,
    example: Annotated[str | None, Query(max_length=100)] = None,
    offset: Annotated[int, Query(ge=0, le=1_000_000_000)] = 0,
) -> HTMLResponse:
    """Jobs list and submit form (``?example=<name>`` prefills it)."""
    values = None
    if example:
        doc = forms.examples().get(example)
        if doc is not None:
            values = forms.values_from_document(doc)
    return _index(request, store, settings, values, offset=offset)


@router.post(
    "/submit",
    response_class=HTMLResponse,
    status_code=303,
    responses=page_responses(200, 400, 403, 413, 422, 429, 503),
    openapi_extra=form_body(
        {
            "csrf": "The page's CSRF token.",
            "token": "DLCC_API_TOKEN (outside development mode).",
            "mode": "guided or json.",
            "document": "The job document (JSON), in json mode.",
        }
    ),
)
async def submit(
    request: Request, store: StoreDep, queue: QueueDep, settings: SettingsDep, token_ok: PageFormAuth
) -> Response:
    """The submit form, checked server-side; a malformed submission creates no job.

    Same origin, CSRF and token come first (:class:`app.http.deps.PageAuth`): a submission
    without the token is answered before its document is even read. The check itself runs off
    the event loop (:class:`app.api.checking.DocumentChecker`)."""
    raw_form = await request.form()
    form = {k: str(v) for k, v in raw_form.items() if isinstance(v, str)}
    values = {k: v for k, v in form.items() if k not in ("token", "csrf")}  # never echo the token back
    if not token_ok:  # the form and its one error; no job listing (reads may need the token)
        values.setdefault("document", "")
        errors = {"token": [TOKEN_REFUSED]}
        return await run_in_threadpool(
            _index, request, store, settings, values, errors, status_code=422, show_jobs=False
        )
    read = (
        forms.document_from_json(form.get("document", ""), settings.max_json_depth)
        if form.get("mode") == "json"
        else forms.document_from_guided(form)
    )
    errors = dict(read.errors)
    document = read.document
    upload = raw_form.get("urdf")
    if document is not None and isinstance(upload, UploadFile) and upload.filename:
        try:
            document = urdf_upload.with_urdf(document, (await upload.read()).decode("utf-8"))
        except UnicodeDecodeError:
            errors.setdefault("urdf", []).append("not UTF-8 text (a URDF is XML)")
        except urdf_upload.UploadRefused as exc:
            errors.setdefault("urdf", []).append(exc.reason if exc.field == "urdf" else f"{exc.field}: {exc.reason}")
    checked = None
    if document is not None:
        checked = await request.app.state.checker.check(document)
        known = forms.known_fields()
        unreadable = set(read.errors)  # their None values draw schema errors: the read error says it
        for path, reason in checked.problems:
            key = forms.field_for(path, form, known)
            if key in unreadable:
                continue
            errors.setdefault(key, []).append(reason if key == path else f"{path}: {reason}")
    if errors or checked is None:
        values.setdefault("document", forms.values_from_document(document)["document"] if document else "")
        return await run_in_threadpool(_index, request, store, settings, values, errors, status_code=422)
    job = (await run_in_threadpool(jobs.submit, store, queue, settings, checked)).job
    return RedirectResponse(f"/jobs/{job.id}", status_code=303)


@router.get(
    "/jobs/{job_id}", response_class=HTMLResponse, dependencies=[ReadAuth], responses=page_responses(401, 404, 429)
)
def job_page(request: Request, job_id: JobId, store: StoreDep, settings: SettingsDep) -> HTMLResponse:
    """One job: live progress, then summary, plots, animation, downloads, deploy to arm."""
    return render_job_page(request, job_id, store, settings)


def render_job_page(
    request: Request, job_id: str, store: JobStore, settings: Settings, status_code: int = 200, notice: str = ""
) -> HTMLResponse:
    """The job page; ``notice``: why an action from it (cancel) was refused, shown at the top."""
    job = _summary(store, job_id)
    ctx = _job_context(job)
    result = jobs.result_document(job)
    verification = result.verification if result is not None else None
    ctx["deploy"] = {
        "has_gains": bool(ctx["parts"]["gains"]),
        "verified": result is not None and result.verified,
        "figure": verification.max_tracking_error if verification is not None else None,
        "tolerance": verification.tolerance if verification is not None else None,
        "ask_token": not settings.development,
        "allowlist": list(settings.serial_allowlist),
        "history": deploy_service.recent(store, job.id) if ctx["terminal"] else [],
    }
    ctx["notice"] = notice
    return page(request, "job.html", ctx, status_code=status_code)


@router.get("/compare", response_class=HTMLResponse, dependencies=[ReadAuth], responses=page_responses(401, 404, 429))
def compare(
    request: Request,
    store: StoreDep,
    ids: Annotated[list[str] | None, Query(max_length=MAX_IDS_PARAMS)] = None,
) -> HTMLResponse:
    """Jobs compared: ``?ids=a,b`` (or ``?ids=a&ids=b`` from the list's checkboxes). Summaries side
    by side; path, angles, velocities, error and torques overlaid, one chart each."""
    wanted = _wanted(ids)
    jobs = []
    missing = 0
    for i in dict.fromkeys(wanted):
        job = store.get_summary(i, document=True) if is_id(i) else None
        if job is None:
            missing += 1  # counted, never echoed: the page shows no text of the caller's choosing
        else:
            jobs.append(_job_context(job))
    shared = [n for n in plots.PLOTS if any(n in j["plot_names"] for j in jobs)]
    overlaid = [n for n in shared if n in plot_overlay.OVERLAYS]
    # the labels and joints get_overlay_plot draws with: the img tags state each PNG's size
    labels = plot_overlay.labels([c["job"].name or "" for c in jobs], [c["job"].id for c in jobs])
    drawn = [(label, c) for label, c in zip(labels, jobs, strict=True) if "angles" in c["plot_names"]]
    joints = max((dof(c["result"] or {}) for _label, c in drawn), default=2)
    return page(
        request,
        "compare.html",
        {
            "jobs": jobs,
            "missing": missing,
            "overlay_names": overlaid,
            "overlay_size": {n: plot_overlay.pixel_size(n, [label for label, _c in drawn], joints) for n in overlaid},
            "plot_names": [n for n in shared if n not in overlaid],
            "overlay_ids": ",".join(c["job"].id for c in jobs),
        },
        status_code=200 if len(jobs) >= 1 else 404,
    )


def _wanted(ids: list[str] | None) -> list[str]:
    """The requested job ids (comma lists or repeated parameters), at most six."""
    return [i.strip() for chunk in ids or [] for i in chunk.split(",") if i.strip()][: plot_overlay.MAX_JOBS]


# ---------------------------------------------------------------------------- plots
@compare_router.get(
    "/plots/{filename}",
    dependencies=[ReadAuth],
    summary="One plot with several finished jobs overlaid (PNG or SVG)",
    description="`filename` is `<name>.png` or `<name>.svg` with name one of: "
    + ", ".join(plot_overlay.OVERLAYS)
    + "; `ids` lists up to six job ids (comma-separated or repeated). One chart, one colour and legend "
    "entry per job.",
    responses={
        **responses(401, 404, 409, 422),
        200: {"description": "The plot.", "content": {"image/png": {}, "image/svg+xml": {}}},
    },
)
def get_overlay_plot(
    filename: Annotated[str, PathParam(pattern=r"^[a-z]+\.(png|svg)$")],
    request: Request,
    store: StoreDep,
    settings: SettingsDep,
    ids: Annotated[list[str] | None, Query(max_length=MAX_IDS_PARAMS)] = None,
) -> Response:
    """Drawn from each job's result summary and series (never its gain table); rendered once and kept on disk
    when every job named has ended (their results can no longer change)."""
    name, _, fmt = filename.partition(".")
    if name not in plot_overlay.OVERLAYS:
        known = ", ".join(plot_overlay.OVERLAYS)
        raise HTTPException(status_code=404, detail=f"no overlay plot '{name}'; plots: {known}")
    wanted = [i for i in dict.fromkeys(_wanted(ids)) if is_id(i)]
    found = [job for i in wanted if (job := store.get_summary(i))]
    if not found:
        raise HTTPException(status_code=404, detail="none of the requested jobs was found")
    names = plot_overlay.labels([j.name or "" for j in found], [j.id for j in found])
    heavy = request.app.state.heavy_reads

    def draw() -> bytes:
        runs = [
            (n, {**j.result_summary, "series": store.result_part(j.id, "series")} if j.result_summary else {})
            for n, j in zip(names, found, strict=True)
        ]
        try:
            return plot_overlay.render_overlay(runs, name, fmt)
        except PlotUnavailable as exc:
            raise Conflict(str(exc)) from exc

    if all(j.status in TERMINAL_STATUSES for j in found):
        key = hashlib.sha256("\n".join([name, fmt, *(j.id for j in found)]).encode()).hexdigest()[:32]
        path = settings.data_dir / "plots" / "compare" / f"{plots.VERSION}-{plot_overlay.VERSION}-{key}.{fmt}"
        return FileResponse(
            cached_file(path, draw, heavy),
            media_type=FORMATS[fmt],
            headers={"Cache-Control": "private, max-age=60"},
        )
    with heavy.slot():
        data = draw()
    return Response(data, media_type=FORMATS[fmt], headers={"Cache-Control": "private, max-age=60"})


@plots_router.get(
    "/{job_id}/plots/{filename}",
    dependencies=[ReadAuth],
    summary="One plot of a finished job (PNG or SVG)",
    description="`filename` is `<name>.png` or `<name>.svg` with name one of: " + ", ".join(plots.PLOTS) + ".",
    responses={
        **responses(401, 404, 409, 422),
        200: {"description": "The plot.", "content": {"image/png": {}, "image/svg+xml": {}}},
    },
)
def get_plot(
    job_id: JobId,
    filename: Annotated[str, PathParam(pattern=r"^[a-z]+\.(png|svg)$")],
    store: StoreDep,
    settings: SettingsDep,
) -> FileResponse:
    name, _, fmt = filename.partition(".")
    if name not in plots.PLOTS:
        raise HTTPException(status_code=404, detail=f"no plot '{name}'; plots: {', '.join(plots.PLOTS)}")
    path = plots.cache_path(settings.data_dir, job_id, name, fmt)
    if not path.exists():
        result = _plot_data(store, job_id)
        try:
            path = plots.cached_plot(settings.data_dir, job_id, result, name, fmt)
        except PlotUnavailable as exc:
            raise Conflict(str(exc)) from exc
    cache = "private, max-age=86400" if settings.protect_reads else "public, max-age=86400"
    return FileResponse(
        path,
        media_type=FORMATS[fmt],
        headers={"Cache-Control": cache},
        filename=None,
    )


def _plot_data(store: JobStore, job_id: str) -> dict[str, Any]:
    """What a plot is drawn from: the result summary and its two large parts, each read alone.
    Raises NotFound, or Conflict while the job has no result."""
    row = store.get_summary(job_id)
    if row is None:
        raise NotFound(f"no job {job_id}")
    if row.result_summary is None:
        raise Conflict(f"job is {row.status}; no result to plot yet")
    return {**row.result_summary, **{part: store.result_part(job_id, part) for part in LARGE_PARTS}}


def _summary(store: JobStore, job_id: str) -> Job:
    """The job for its page: document and result summary, not the result. Raises NotFound."""
    job = store.get_summary(job_id, document=True)
    if job is None:
        raise NotFound(f"no job {job_id}")
    return job


@router.get("/jobs/{job_id}/animation.json", dependencies=[ReadAuth], responses=page_responses(401, 404, 409, 429))
def animation(job_id: JobId, store: StoreDep) -> JSONResponse:
    """The planar arm's animation data: time (s), joint angles ``q`` (rad, one row per sample),
    simulated and desired tool positions (m) and link lengths (m); read from the series alone."""
    job = store.get_summary(job_id)
    if job is None:
        raise NotFound(f"no job {job_id}")
    lengths = ((job.result_parts or {}).get("gains") or {}).get("link_lengths")
    series = store.result_part(job_id, "series") if lengths else None
    if not isinstance(series, dict) or not series.get("time") or not series.get("q"):
        raise Conflict("this job has no planar arm to animate")
    keys = ("time", "q", "tool_xy", "tool_xy_d")
    return JSONResponse({**{k: series.get(k) for k in keys}, "lengths": lengths})
