"""HTML pages and the plot endpoint.

- ``GET /``: jobs list (newest first, select two or more to compare) and the submit form.
- ``POST /submit``: the form, handled server-side: checked by the API's own checks
  (:func:`app.services.validation.check`); on any problem the form comes back (422) with the
  reasons next to the fields and no job is created; otherwise it is submitted
  (:func:`app.services.jobs.submit`) and the browser is sent to its page (303). Same-origin posts
  only; token: the server's own in development mode, else the form's ``token`` field must equal
  ``DLCC_API_TOKEN`` (:class:`app.api.deps.PageAuth`).
- ``GET /jobs/{id}``: live progress (``static/job.js`` polls ``GET /api/v1/jobs/{id}``), then the
  summary, plots, animation and downloads.
- ``/jobs/{id}/deploy...``: the job page's "Deploy to arm" section, proxied server-side
  (:mod:`app.web.deploy`; the token never reaches the browser).
- ``GET /compare?ids=a,b``: jobs side by side.
- ``GET /api/v1/jobs/{id}/plots/{name}.png|svg``: see :mod:`app.web.plots`.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Annotated, Any

from fastapi import APIRouter, HTTPException, Query, Request
from fastapi import Path as PathParam
from fastapi.responses import FileResponse, HTMLResponse, RedirectResponse, Response
from fastapi.staticfiles import StaticFiles
from fastapi.templating import Jinja2Templates

from app.api.deps import PageFormAuth, QueueDep, ReadAuth, SettingsDep, StoreDep
from app.api.views import API_PREFIX, job_view, responses
from app.db.models import Job
from app.db.repo import JobStore
from app.services import deploy as deploy_service
from app.services import jobs, validation
from app.services.errors import Conflict
from app.web import as_deployed, deploy, explain, forms, plots

log = logging.getLogger("dlcc.web")

HERE = Path(__file__).resolve().parent
templates = Jinja2Templates(directory=str(HERE / "templates"))
templates.env.globals.update(
    kg=explain.kg,
    num=explain.num,
    robot_label=explain.robot_label,
    path_label=explain.path_label,
    PLOTS=plots.PLOTS,
    plot_size=plots.pixel_size,
    ROBOT_CHOICES=forms.ROBOT_CHOICES,
    field_label=forms.field_label,
    TRAJECTORY_TYPES=forms.TRAJECTORY_TYPES,
    CONTROLLERS=forms.CONTROLLERS,
    MAX_JOINTS=forms.MAX_JOINTS,
    LINK_FIELDS=forms.LINK_FIELDS,
    HARMONIC_FIELDS=forms.HARMONIC_FIELDS,
    API=API_PREFIX,
)
templates.env.globals.update(as_deployed.TEMPLATE_GLOBALS)

router = APIRouter(tags=["web"], include_in_schema=False)
router.include_router(deploy.router)
plots_router = APIRouter(prefix=f"{API_PREFIX}/jobs", tags=["plots"])
JobId = Annotated[str, PathParam(pattern=r"^[0-9A-Za-z-]{1,64}$")]


def static_files() -> StaticFiles:
    """The pages' scripts, styles and icon (mounted at ``/static`` by :func:`app.api.create_app`)."""
    return StaticFiles(directory=str(HERE / "static"))


def _job_context(job: Job) -> dict[str, Any]:
    result = job.result or None
    view = job_view(job)
    names = plots.available(result)
    anim = None
    if result and result.get("series") and "links" in ((result.get("gains") or {}).get("robot") or {}):  # planar
        s = result["series"]
        anim = {
            "time": s["time"],
            "q": s["q"],
            "tool_xy": s.get("tool_xy"),
            "tool_xy_d": s.get("tool_xy_d"),
            "lengths": [lk["length"] for lk in result["gains"]["robot"]["links"]],
        }
    binding = explain.binding_words((result or {}).get("binding") or []) if result else []
    return {
        "job": view,
        "doc": job.document or {},
        "result": result,
        "verdict": explain.verdict(str(job.status), result, job.error),
        "plot_names": names,
        "animation": anim,
        "binding": binding,
        "terminal": str(job.status) in explain.TERMINAL,
    }


# ---------------------------------------------------------------------------- pages
def _index(
    request: Request,
    store: JobStore,
    settings: Any,
    values: dict[str, str] | None = None,
    errors: dict[str, list[str]] | None = None,
    offset: int = 0,
    status_code: int = 200,
) -> HTMLResponse:
    listed, total = jobs.listing(store, limit=50, offset=offset)
    rows = [{"job": job_view(item.job), "doc": item.document} for item in listed]
    robust = store.robust_capacities([r["job"].id for r in rows if r["doc"].get("uncertainty")])
    for row in rows:
        row["robust_kg"] = robust.get(row["job"].id)
    done = [r["job"].id for r in rows if r["job"].status.value == "succeeded"][:2]
    return templates.TemplateResponse(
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


@router.get("/", response_class=HTMLResponse, dependencies=[ReadAuth])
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


@router.post("/submit", response_class=HTMLResponse)
async def submit(
    request: Request, store: StoreDep, queue: QueueDep, settings: SettingsDep, token_ok: PageFormAuth
) -> Response:
    """The submit form, checked server-side; a malformed submission creates no job."""
    raw_form = await request.form()
    form = {k: str(v) for k, v in raw_form.items() if isinstance(v, str)}
    read = (
        forms.document_from_json(form.get("document", ""))
        if form.get("mode") == "json"
        else forms.document_from_guided(form)
    )
    errors = dict(read.errors)
    document = read.document
    checked = None
    if document is not None:  # all problems at once, token or not
        checked = validation.check(document, settings)
        known = forms.known_fields()
        for path, reason in checked.problems:
            key = forms.field_for(path, form, known)
            errors.setdefault(key, []).append(reason if key == path else f"{path}: {reason}")
    if not token_ok:
        errors.setdefault("token", []).append("missing or wrong API token (DLCC_API_TOKEN)")
    if errors or checked is None:
        values = {k: v for k, v in form.items() if k != "token"}  # never echo the token back
        values.setdefault("document", forms.values_from_document(document)["document"] if document else "")
        return _index(request, store, settings, values, errors, status_code=422)
    job = jobs.submit(store, queue, settings, checked).job
    return RedirectResponse(f"/jobs/{job.id}", status_code=303)


@router.get("/jobs/{job_id}", response_class=HTMLResponse, dependencies=[ReadAuth])
def job_page(request: Request, job_id: JobId, store: StoreDep, settings: SettingsDep) -> HTMLResponse:
    """One job: live progress, then summary, plots, animation, downloads, deploy to arm."""
    job = jobs.get(store, job_id, full=True)
    ctx = _job_context(job)
    result = jobs.result_document(job)
    verification = result.verification if result is not None else None
    ctx["deploy"] = {
        "has_gains": bool(result is not None and result.gains),
        "verified": result is not None and result.verified,
        "figure": verification.max_tracking_error if verification is not None else None,
        "tolerance": verification.tolerance if verification is not None else None,
        "ask_token": not settings.development,
        "allowlist": list(settings.serial_allowlist),
        "history": deploy_service.recent(store, job.id) if ctx["terminal"] else [],
    }
    return templates.TemplateResponse(request, "job.html", ctx)


@router.get("/compare", response_class=HTMLResponse, dependencies=[ReadAuth])
def compare(
    request: Request,
    store: StoreDep,
    ids: Annotated[list[str] | None, Query(max_length=2000)] = None,
) -> HTMLResponse:
    """Jobs side by side: ``?ids=a,b`` (or ``?ids=a&ids=b`` from the list's checkboxes)."""
    wanted = [i.strip() for chunk in ids or [] for i in chunk.split(",") if i.strip()][:6]
    jobs = []
    missing = []
    for i in dict.fromkeys(wanted):
        job = store.get(i, full=True) if len(i) <= 64 else None
        if job is None:
            missing.append(i)
        else:
            jobs.append(_job_context(job))
    shared = [n for n in plots.PLOTS if any(n in j["plot_names"] for j in jobs)]
    return templates.TemplateResponse(
        request,
        "compare.html",
        {"jobs": jobs, "missing": missing, "plot_names": shared},
        status_code=200 if len(jobs) >= 1 else 404,
    )


# ---------------------------------------------------------------------------- plots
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
        job = jobs.get(store, job_id, full=True)
        if job.result is None:
            raise Conflict(f"job is {job.status}; no result to plot yet")
        try:
            path = plots.cached_plot(settings.data_dir, job_id, job.result, name, fmt)
        except plots.PlotUnavailable as exc:
            raise Conflict(str(exc)) from exc
    return FileResponse(
        path,
        media_type=plots.FORMATS[fmt],
        headers={"Cache-Control": "public, max-age=86400"},
        filename=None,
    )
