"""A job submitted as a form with its URDF file (``multipart/form-data`` on ``POST /api/v1/jobs``).

Parts: ``document``, the job document as JSON text (a field or a file), and optionally ``urdf``,
the URDF file, whose text becomes ``robot.urdf`` (the robot must be of type ``urdf``; meshes are
ignored as for inline URDF). The upload is turned into the JSON request the route already
handles, so it is checked, stored and answered exactly like a JSON submission. Refusals are the
route's own 422s, naming ``document``, ``urdf`` or ``robot.type``.
"""

from __future__ import annotations

import json
from typing import Any

from fastapi.exceptions import RequestValidationError
from starlette.datastructures import UploadFile
from starlette.requests import Request

MAX_URDF_CHARS = 1_000_000  # as robot.urdf accepts
PARTS = ("document", "urdf")


class UploadRefused(ValueError):
    """An uploaded URDF that cannot go into the document: ``field`` and ``reason``."""

    def __init__(self, field: str, reason: str) -> None:
        super().__init__(f"{field}: {reason}")
        self.field, self.reason = field, reason


def with_urdf(document: Any, urdf: str) -> Any:
    """``document`` with the uploaded URDF text as ``robot.urdf`` (its ``urdf_file`` dropped);
    raises :class:`UploadRefused`."""
    if not urdf.strip():
        raise UploadRefused("urdf", "the URDF file is empty")
    if len(urdf) > MAX_URDF_CHARS:
        raise UploadRefused("urdf", f"{len(urdf)} characters; at most {MAX_URDF_CHARS} are accepted")
    robot = document.get("robot") if isinstance(document, dict) else None
    if not isinstance(robot, dict) or robot.get("type") != "urdf":
        raise UploadRefused("robot.type", "a URDF upload needs a robot of type urdf in the document")
    robot = {k: v for k, v in robot.items() if k != "urdf_file"}
    return {**document, "robot": {**robot, "urdf": urdf}}


def _refuse(part: str, reason: str, body: Any = None) -> RequestValidationError:
    error = {"type": "value_error", "loc": ("body", part), "msg": reason, "input": None, "ctx": {"error": reason}}
    return RequestValidationError([error], body=body)


async def _text(value: Any, part: str) -> str:
    raw = await value.read() if isinstance(value, UploadFile) else value
    if isinstance(raw, str):
        return raw
    try:
        return bytes(raw).decode("utf-8")
    except UnicodeDecodeError:
        raise _refuse(part, "not UTF-8 text") from None


async def json_request(request: Request) -> Request:
    """The upload as a JSON request to the same route (a new :class:`Request` on the same scope)."""
    try:
        form = await request.form(max_files=2, max_fields=len(PARTS))
    except Exception as exc:  # python-multipart / Starlette refusals of a malformed form
        raise _refuse("document", f"not a readable multipart form ({type(exc).__name__})") from None
    unknown = sorted(set(form.keys()) - set(PARTS))
    if unknown:
        raise _refuse(unknown[0], f"unknown form part; the parts are {', '.join(PARTS)}")
    if "document" not in form:
        raise _refuse("document", "the job document (JSON) is required as the form part `document`")
    text = await _text(form["document"], "document")
    try:
        document = json.loads(text)
    except (ValueError, RecursionError):
        raise _refuse("document", "not valid JSON") from None
    if "urdf" in form:
        try:
            document = with_urdf(document, await _text(form["urdf"], "urdf"))
        except UploadRefused as exc:
            raise _refuse(exc.field, exc.reason, document) from None
    body = json.dumps(document).encode()
    headers = [(k, v) for k, v in request.scope["headers"] if k not in (b"content-type", b"content-length")]
    headers += [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())]
    sent = False

    async def receive() -> dict[str, Any]:
        nonlocal sent
        if sent:
            return {"type": "http.disconnect"}
        sent = True
        return {"type": "http.request", "body": body, "more_body": False}

    return Request({**request.scope, "headers": headers}, receive)


OPENAPI = {
    "requestBody": {
        "content": {
            "multipart/form-data": {
                "schema": {
                    "type": "object",
                    "required": ["document"],
                    "properties": {
                        "document": {"type": "string", "description": "The job document as JSON text."},
                        "urdf": {
                            "type": "string",
                            "format": "binary",
                            "description": "The URDF file; its text becomes robot.urdf (robot type urdf).",
                        },
                    },
                }
            }
        }
    }
}
