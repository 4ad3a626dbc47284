"""Large JSON bodies are decoded and validated in a worker thread, not on the event loop.

FastAPI decodes a route's JSON body with ``json.loads`` and validates it with pydantic on the
event loop thread: for a document of several hundred kB that is tens of milliseconds in which no
other request is served. Routers built with ``route_class=OffLoopBodyRoute`` hand a body of
:data:`OFF_LOOP_BYTES` or more to a thread (``asyncio.to_thread``) that decodes it and validates
it against the route's body model; FastAPI then receives the validated model instance, whose
re-validation is a type check. A body the model refuses is answered with the same
``RequestValidationError`` (``loc`` starting with ``"body"``) that FastAPI raises itself, so the
422 reads as before. Smaller bodies take FastAPI's own path. A job document may also come as a
form with its URDF file (:mod:`app.http.urdf_upload`), turned into the JSON request first.
"""

from __future__ import annotations

import asyncio
import json
from collections.abc import Callable, Coroutine
from typing import Any

from fastapi import HTTPException
from fastapi.exceptions import RequestValidationError
from fastapi.routing import APIRoute
from pydantic import BaseModel, ValidationError
from starlette.requests import Request
from starlette.responses import Response

from app.http import urdf_upload
from app.schemas import JobDocument

OFF_LOOP_BYTES = 32 * 1024


def _decode(body: bytes, model: type[BaseModel]) -> tuple[Any, list[dict[str, Any]] | None]:
    """``(model instance, None)``, or ``(the decoded JSON, FastAPI-style errors)`` if the model
    refuses it. A body that is not JSON raises ``json.JSONDecodeError`` (FastAPI's 422)."""
    raw = json.loads(body)
    try:
        return model.model_validate(raw), None
    except ValidationError as exc:
        return raw, [{**e, "loc": ("body", *e["loc"])} for e in exc.errors(include_url=False)]


def _body_model(route: APIRoute) -> type[BaseModel] | None:
    """The route's JSON body model, when it has exactly one body parameter that is a model."""
    params = route.dependant.body_params
    if len(params) != 1:
        return None
    annotation = params[0].field_info.annotation
    return annotation if isinstance(annotation, type) and issubclass(annotation, BaseModel) else None


class OffLoopBodyRoute(APIRoute):
    """An ``APIRoute`` whose large JSON body is decoded and validated off the event loop."""

    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        handler = super().get_route_handler()
        model = _body_model(self)
        if model is None:
            return handler

        uploads = model is JobDocument  # POST /api/v1/jobs also takes a form with the URDF file

        async def off_loop_handler(request: Request) -> Response:
            if uploads and request.headers.get("content-type", "").startswith("multipart/form-data"):
                request = await urdf_upload.json_request(request)
            body = await request.body()  # cached on the request: FastAPI and the error handlers read it again
            if len(body) >= OFF_LOOP_BYTES and request.headers.get("content-type", "").startswith("application/json"):
                try:
                    decoded, refused = await asyncio.to_thread(_decode, body, model)
                except json.JSONDecodeError as exc:  # FastAPI's own answer to a body that is not JSON
                    error = {"type": "json_invalid", "loc": ("body", exc.pos), "msg": "JSON decode error"}
                    errors = [{**error, "input": {}, "ctx": {"error": exc.msg}}]
                    raise RequestValidationError(errors, body=exc.doc) from exc
                except (UnicodeDecodeError, RecursionError, ValueError) as exc:  # as FastAPI answers them
                    raise HTTPException(status_code=400, detail="There was an error parsing the body") from exc
                if refused is not None:
                    raise RequestValidationError(refused, body=decoded)
                request._json = decoded  # Starlette's cache of request.json(), which FastAPI reads next
            return await handler(request)

        return off_loop_handler
