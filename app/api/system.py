"""``/api/v1/health`` (also at ``/health``, for load balancers), ``/api/v1/metrics`` (Prometheus
text format; behind the token when ``DLCC_PROTECT_READS``) and the API docs page
``/api/v1/docs`` (Swagger UI served from the ``swagger-ui-bundle`` package under
``/static/swagger``, never from a CDN)."""

from __future__ import annotations

import logging
from typing import Any

from fastapi import APIRouter
from fastapi.openapi.docs import get_swagger_ui_html
from fastapi.responses import HTMLResponse, JSONResponse, PlainTextResponse
from fastapi.staticfiles import StaticFiles

from app.api.deps import QueueDep, ReadAuth, StoreDep

log = logging.getLogger("dlcc.api")
router = APIRouter(tags=["service"])
root_router = APIRouter(tags=["service"])
SWAGGER_STATIC = "/static/swagger"

PROMETHEUS_TYPE = "text/plain; version=0.0.4; charset=utf-8"


@root_router.get(
    "/health",
    summary="Liveness and dependencies (same as /api/v1/health)",
    response_model=dict[str, Any],
    responses={503: {"description": "Database or queue unavailable."}},
)
@router.get(
    "/health",
    summary="Liveness and dependencies",
    response_model=dict[str, Any],
    responses={503: {"description": "Database or queue unavailable."}},
)
def health(store: StoreDep, queue: QueueDep) -> JSONResponse:
    body: dict[str, Any] = {"status": "ok", "database": "ok", "queue": "ok"}
    try:
        store.ping()
    except Exception as exc:
        body.update(status="unavailable", database=f"error: {type(exc).__name__}")
    try:
        body["queue_depth"] = queue.depth()
    except Exception as exc:
        body.update(status="unavailable", queue=f"error: {type(exc).__name__}")
    return JSONResponse(body, status_code=200 if body["status"] == "ok" else 503)


@router.get(
    "/metrics",
    summary="Prometheus metrics",
    response_class=PlainTextResponse,
    dependencies=[ReadAuth],
    responses={
        200: {"content": {"text/plain": {"schema": {"type": "string"}}}},
        401: {"description": "Missing or invalid bearer token (with DLCC_PROTECT_READS)."},
        429: {"description": "Too many requests with a wrong token from this address."},
    },
)
def metrics(store: StoreDep, queue: QueueDep) -> PlainTextResponse:
    """Jobs by state, solve-seconds histogram, queue depth."""
    lines = ["# HELP dlcc_jobs Jobs by state.", "# TYPE dlcc_jobs gauge"]
    for status, n in sorted(store.status_counts().items()):
        lines.append(f'dlcc_jobs{{status="{status}"}} {n}')
    buckets, count, total = store.solve_seconds_histogram()
    lines += [
        "# HELP dlcc_solve_seconds Time inside the solver pipeline per job.",
        "# TYPE dlcc_solve_seconds histogram",
    ]
    for le, n in buckets:
        lines.append(f'dlcc_solve_seconds_bucket{{le="{le:g}"}} {n}')
    lines += [
        f'dlcc_solve_seconds_bucket{{le="+Inf"}} {count}',
        f"dlcc_solve_seconds_sum {total:.6f}",
        f"dlcc_solve_seconds_count {count}",
    ]
    try:
        depth = queue.depth()
    except Exception:
        log.exception("queue depth unavailable")
        depth = -1
    lines += ["# HELP dlcc_queue_depth Messages waiting in the queue.", "# TYPE dlcc_queue_depth gauge"]
    lines.append(f"dlcc_queue_depth {depth}")
    return PlainTextResponse("\n".join(lines) + "\n", media_type=PROMETHEUS_TYPE)


def swagger_static() -> StaticFiles:
    """Swagger UI's files from the installed ``swagger-ui-bundle`` package."""
    from swagger_ui_bundle import swagger_ui_path

    return StaticFiles(directory=str(swagger_ui_path))


def docs_page(openapi_url: str) -> HTMLResponse:
    """The API docs page, with every asset served by this service."""
    return get_swagger_ui_html(
        openapi_url=openapi_url,
        title="dlcc API",
        swagger_js_url=f"{SWAGGER_STATIC}/swagger-ui-bundle.js",
        swagger_css_url=f"{SWAGGER_STATIC}/swagger-ui.css",
        swagger_favicon_url="/static/favicon.svg",
        swagger_ui_parameters={"validatorUrl": None},  # no badge fetched from validator.swagger.io
    )
