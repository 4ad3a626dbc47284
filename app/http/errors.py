"""Error responses: 422 bodies name the field path and the reason; the services' domain errors
(:mod:`app.services.errors`) become responses here, and only here."""

from __future__ import annotations

import logging
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel
from sqlalchemy.exc import DBAPIError
from sqlalchemy.exc import TimeoutError as PoolTimeout

from app.schemas import format_validation_errors
from app.services.errors import DeployRefused, DocumentRejected, GatewayFailure, ServiceError
from app.services.local_checks import has_local_checks

log = logging.getLogger("dlcc.api")
RETRY_AFTER_S = 2


class FieldError(BaseModel):
    """One problem with the request: ``field`` is a dotted path (``robot.links.0.length``)."""

    field: str
    reason: str
    loc: list[str | int]
    msg: str
    type: str


class ValidationErrorBody(BaseModel):
    detail: list[FieldError]


class ErrorBody(BaseModel):
    detail: str


def field_errors(
    pairs: list[tuple[str, str]], prefix: str = "body", kind: str = "value_error"
) -> dict[str, Any]:
    detail = []
    for field, reason in pairs:
        loc: list[str | int] = [prefix] + [p for p in field.split(".") if p and not p.startswith("(")]
        detail.append({"field": field, "reason": reason, "loc": loc, "msg": reason, "type": kind})
    return {"detail": detail}


def validation_response(pairs: list[tuple[str, str]], prefix: str = "body") -> JSONResponse:
    return JSONResponse(status_code=422, content=field_errors(pairs, prefix))


def json_position(body: bytes, position: int) -> tuple[int, int]:
    """Line and column (both from 1) of character offset ``position`` in ``body``."""
    head = body[: max(0, position)].decode("utf-8", errors="replace")
    line = head.count("\n") + 1
    return line, len(head) - (head.rfind("\n") + 1) + 1


async def _invalid_json(request: Request, error: dict[str, Any]) -> tuple[str, str]:
    """A body that is not JSON: the decoder's reason with its line and column (not the offset)."""
    loc = tuple(error.get("loc", ()))
    position = loc[1] if len(loc) > 1 and isinstance(loc[1], int) else 0
    line, column = json_position(await request.body(), position)
    reason = str((error.get("ctx") or {}).get("error") or "not valid JSON")
    return ("body", f"not valid JSON: {reason} at line {line}, column {column}")


JOB_SUBMISSION_PATH = "/api/v1/jobs"


def _is_job_submission(request: Request) -> bool:
    return request.method == "POST" and request.url.path.rstrip("/") == JOB_SUBMISSION_PATH


def _body_model(request: Request) -> type[BaseModel] | None:
    """The pydantic model of the matched route's body (for "did you mean" answers), if any."""
    field = getattr(request.scope.get("route"), "body_field", None)
    tp = getattr(field, "type_", None) or getattr(getattr(field, "field_info", None), "annotation", None)
    return tp if isinstance(tp, type) and issubclass(tp, BaseModel) else None


async def _on_request_validation(request: Request, exc: RequestValidationError) -> JSONResponse:
    errors = list(exc.errors())
    body_errors = [e for e in errors if tuple(e.get("loc", ()))[:1] == ("body",)]
    other = [e for e in errors if e not in body_errors]
    pairs: list[tuple[str, str]] = []
    for e in body_errors:
        if e.get("type") == "json_invalid":
            pairs.append(await _invalid_json(request, e))
            continue
        e = {**e, "loc": tuple(e.get("loc", ()))[1:]}
        pairs.extend(format_validation_errors([e], _body_model(request)))
    if _is_job_submission(request) and has_local_checks(exc.body) and not other:
        # a job document the schema refused, with fields the single-field checks read (formulas):
        # the checker (in its processes, not on the event loop) names those in the same answer
        try:
            checked = await request.app.state.checker.check(exc.body)
        except ServiceError as busy:
            return service_error_response(busy)
        pairs = checked.problems or pairs
    content = field_errors(pairs, "body")
    for e in other:
        loc = [p if isinstance(p, int) else str(p) for p in e.get("loc", ())]
        field = ".".join(str(p) for p in loc[1:]) or ".".join(str(p) for p in loc)
        content["detail"].append(
            {
                "field": field,
                "reason": e.get("msg", "invalid"),
                "loc": loc,
                "msg": e.get("msg", ""),
                "type": e.get("type", ""),
            }
        )
    return JSONResponse(status_code=422, content=content)


def service_error_response(exc: ServiceError) -> JSONResponse:
    """The answer to a domain error: its status, and a body naming the field(s) on a 422."""
    if isinstance(exc, DocumentRejected):
        return validation_response(exc.problems)
    if isinstance(exc, DeployRefused) and exc.status == 422:
        return validation_response([(exc.field or "body", exc.reason)])
    body: dict[str, Any] = {"detail": exc.detail}
    if isinstance(exc, GatewayFailure):
        body["error_type"] = exc.error_type
        if exc.deployment_id is not None:
            body["deployment_id"] = exc.deployment_id
    headers = {"Retry-After": str(RETRY_AFTER_S)} if exc.status == 503 else None
    return JSONResponse(body, status_code=exc.status, headers=headers)


async def _on_service_error(_request: Request, exc: ServiceError) -> JSONResponse:
    return service_error_response(exc)


DATABASE_RETRY_AFTER_S = 5


async def _on_database_unavailable(request: Request, exc: Exception) -> JSONResponse:
    """The database did not answer (down, restarting, pool exhausted): 503 with Retry-After, so
    clients retry instead of taking a 500 for a broken request; ``/health`` says so at once."""
    logging.getLogger("dlcc.api").warning("database unavailable: %s", type(exc).__name__)
    health = getattr(request.app.state, "health", None)
    if health is not None:
        health.failed("database", exc)
    return JSONResponse(
        {"detail": "the database is unavailable; retry shortly (see /health)"},
        status_code=503,
        headers={"Retry-After": str(DATABASE_RETRY_AFTER_S)},
    )


async def _on_unexpected(request: Request, exc: Exception) -> JSONResponse:
    """Any other exception: logged with its traceback; the client sees a reason, never its text."""
    log.error("unhandled %s on %s %s", type(exc).__name__, request.method, request.url.path, exc_info=exc)
    return JSONResponse({"detail": "internal error; it was logged on the server"}, status_code=500)


def install_error_handlers(app: FastAPI) -> None:
    app.add_exception_handler(RequestValidationError, _on_request_validation)  # type: ignore[arg-type]
    app.add_exception_handler(ServiceError, _on_service_error)  # type: ignore[arg-type]
    app.add_exception_handler(DBAPIError, _on_database_unavailable)
    app.add_exception_handler(PoolTimeout, _on_database_unavailable)
    app.add_exception_handler(Exception, _on_unexpected)
