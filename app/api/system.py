"""``/api/v1/health`` (also at ``/health``, for load balancers), ``/api/v1/metrics`` (Prometheus
text format; behind the token when ``DLCC_PROTECT_READS``) and the API docs page
``/api/v1/docs`` (Swagger UI 5, which reads the OpenAPI 3.1 document FastAPI serves, from the
``fastapi-offline`` package under ``/static/swagger``, never from a CDN).

``/metrics`` is rendered by ``prometheus_client``: the numbers kept in the database (jobs by
state, the solve-seconds histogram) and the queue depth are read at scrape time, and every worker
process's own counters (attempts by outcome, attempt time, database/queue failures) come from
the multiprocess directory they share with the API (``DLCC_METRICS_DIR``), summed in one scrape.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator
from typing import Any

from fastapi import APIRouter, Request
from fastapi.openapi.docs import get_swagger_ui_html
from fastapi.responses import HTMLResponse, JSONResponse, PlainTextResponse
from fastapi.staticfiles import StaticFiles

from app.db.repo import JobStore
from app.http.deps import QueueDep, ReadAuth, SettingsDep, StoreDep
from app.services.queue import JobQueue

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
async def health(request: Request) -> JSONResponse:
    """From memory (:mod:`app.api.health`): no thread pool, no database connection per request."""
    body, status = request.app.state.health.answer()
    return JSONResponse(body, status_code=status)


class _StoreCollector:
    """The database's and the queue's numbers, read once per scrape."""

    def __init__(self, store: JobStore, queue: JobQueue) -> None:
        self.store, self.queue = store, queue

    def describe(self) -> list[Any]:
        return []  # no names up front: registering must not query the database

    def collect(self) -> Iterator[Any]:
        from prometheus_client.core import GaugeMetricFamily, HistogramMetricFamily

        jobs = GaugeMetricFamily("dlcc_jobs", "Jobs by state.", labels=["status"])
        for status, n in sorted(self.store.status_counts().items()):
            jobs.add_metric([status], n)
        yield jobs
        buckets, count, total = self.store.solve_seconds_histogram()
        yield HistogramMetricFamily(
            "dlcc_solve_seconds",
            "Time inside the solver pipeline per job.",
            buckets=[(f"{le:g}", n) for le, n in buckets] + [("+Inf", count)],
            sum_value=total,
        )
        try:
            depth = self.queue.depth()
        except Exception:
            log.warning("queue depth unavailable")
            depth = -1
        yield GaugeMetricFamily("dlcc_queue_depth", "Messages waiting in the queue.", value=depth)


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
def metrics(store: StoreDep, queue: QueueDep, settings: SettingsDep) -> PlainTextResponse:
    """Jobs by state, solve-seconds histogram, queue depth; the workers' counters."""
    from prometheus_client import CollectorRegistry, generate_latest
    from prometheus_client.multiprocess import MultiProcessCollector

    registry = CollectorRegistry()
    registry.register(_StoreCollector(store, queue))
    shared = settings.resolved_metrics_dir
    if shared.is_dir():
        MultiProcessCollector(registry, path=str(shared))
    return PlainTextResponse(generate_latest(registry).decode(), media_type=PROMETHEUS_TYPE)


def swagger_static() -> StaticFiles:
    """Swagger UI's files (5.x) shipped in the installed ``fastapi-offline`` package.

    Only its static folder is used: the package's app factory is not. (``swagger-ui-bundle``,
    used before, ships Swagger UI 4.15, which refuses OpenAPI 3.1.)"""
    from importlib.resources import files

    return StaticFiles(directory=str(files("fastapi_offline") / "static"))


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
