"""The service's application: ``create_app()`` composes the FastAPI application from the JSON
API's routers under ``/api/v1`` (:mod:`app.api`: jobs, studies, system, gateway, robots), then the
browser pages (:mod:`app.web.routes`: the pages, the plot endpoint and ``/static``), with the
middleware and error handlers both share (:mod:`app.http`).
``uvicorn --factory app.main:create_app`` serves it.

Handlers reach the state through ``request.app.state.settings`` (``data_dir``), ``.store``
(:class:`app.db.repo.JobStore`) and ``.queue`` (:class:`app.services.queue.JobQueue`), or the
dependencies in :mod:`app.http.deps` (``SettingsDep``, ``StoreDep``, ``QueueDep``, ``WriteAuth``);
the work itself is done by :mod:`app.services`.
"""

from __future__ import annotations

import asyncio
import gc
import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI
from fastapi.routing import APIRoute

from app.api import gateway, jobs, robots, studies, system
from app.api.checking import DocumentChecker
from app.api.health import HealthMonitor
from app.api.limits import BodySizeLimit
from app.db.engine import is_sqlite
from app.db.repo import JobStore
from app.http.errors import install_error_handlers
from app.http.security import AuthFailures, HttpGuard, session_secret
from app.http.views import API_PREFIX
from app.http.write_gate import WriteGate
from app.services.file_cache import HeavyReads
from app.services.queue import JobQueue
from app.settings import Settings, get_settings
from app.web import job_actions, study_pages
from app.web import routes as web

log = logging.getLogger("dlcc.api")

DESCRIPTION = """Dynamic load carrying capacity (DLCC) jobs.

Submit a job document (`POST /api/v1/jobs`), watch `GET /api/v1/jobs/{id}`, then fetch
`/result` and `/gains` (`?format=csv`). Writes need `Authorization: Bearer <DLCC_API_TOKEN>`.
"""


def _import_solver() -> None:
    import app.solver.robots.models  # noqa: F401


def operation_id(route: APIRoute) -> str:
    """OpenAPI operation ids are the handlers' names (``submit_job``, ``get_result``), so
    generated clients get readable functions; routes outside ``/api/v1`` (pages, the root
    health check) are prefixed ``web_``."""
    return route.name if route.path.startswith(API_PREFIX) else f"web_{route.name}"


def create_app(settings: Settings | None = None) -> FastAPI:
    """The application. ``settings`` defaults to the environment's (``DLCC_*``)."""
    settings = settings or get_settings()
    settings.check_secrets()
    settings.ensure_data_dir()
    url = settings.resolved_database_url

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        if is_sqlite(url):  # one file, no concurrent migrators to fear: keep it current
            from app.db.migrate import upgrade

            upgrade(url)
        # CasADi (the pages' presets, gain tables) is imported now, not under the first request:
        # an extension module's import holds the GIL and would stall every request meanwhile.
        await asyncio.to_thread(_import_solver)
        app.state.checker.warm()
        app.state.store = JobStore.from_url(url)
        app.state.queue = JobQueue(settings)
        app.state.health = HealthMonitor(app.state.store, app.state.queue)
        await asyncio.to_thread(app.state.health.start)
        # Everything loaded so far lives as long as the process: out of the collector's sight
        # (gc.freeze), a full collection need not walk CasADi's and the pages' ~170 k objects,
        # which took ~150 ms on the event loop thread, now and then, under load.
        gc.collect()
        gc.freeze()
        if not settings.api_token_accepted:
            log.warning("development mode without DLCC_API_TOKEN: the JSON API refuses every write")
        try:
            yield
        finally:
            app.state.health.close()
            app.state.checker.close()
            app.state.store.dispose()

    app = FastAPI(
        title="dlcc",
        version="0.1.0",
        description=DESCRIPTION,
        lifespan=lifespan,
        openapi_url=f"{API_PREFIX}/openapi.json",
        docs_url=None,
        redoc_url=None,
        generate_unique_id_function=operation_id,
    )
    app.state.settings = settings
    app.state.checker = DocumentChecker(settings)
    app.state.auth_failures = AuthFailures(settings.auth_failures_per_minute)
    app.state.session_secret = session_secret(settings)
    app.state.heavy_reads = HeavyReads(settings.max_heavy_reads)
    install_error_handlers(app)
    app.add_middleware(BodySizeLimit, max_bytes=settings.max_body_bytes)
    app.add_middleware(WriteGate, settings=settings, failures=app.state.auth_failures)  # before any body is read
    app.add_middleware(HttpGuard, settings=settings)

    app.include_router(jobs.router, prefix=API_PREFIX)
    app.include_router(studies.router, prefix=API_PREFIX)
    app.include_router(system.router, prefix=API_PREFIX)
    app.include_router(system.root_router)
    app.include_router(gateway.router, prefix=API_PREFIX)
    app.include_router(robots.router, prefix=API_PREFIX)
    app.include_router(web.router)
    app.include_router(job_actions.router)
    app.include_router(web.plots_router)
    app.include_router(study_pages.router)
    app.include_router(study_pages.plot_router)
    app.include_router(web.compare_router)
    app.add_api_route(
        f"{API_PREFIX}/docs", lambda: system.docs_page(f"{API_PREFIX}/openapi.json"), include_in_schema=False
    )
    app.mount(system.SWAGGER_STATIC, system.swagger_static(), name="swagger")
    app.mount("/static", web.static_files(), name="static")
    return app
