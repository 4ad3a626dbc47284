"""Writes to the JSON API are authenticated before their body is read.

FastAPI reads and decodes a route's JSON body before it resolves the route's dependencies, so a
token check written as a dependency (:data:`app.http.deps.WriteAuth`) runs only after the whole
body was received and parsed on the event loop: tokenless clients posting large bodies could
stall every other request. :class:`WriteGate` is an ASGI middleware in front of the routes: a
``POST``/``PUT``/``PATCH``/``DELETE`` under ``/api/v1/`` without the server's bearer token is
answered 429 (a client address past its budget of 401s) or 401 from its headers alone; its body
is never read. The right token always passes, whatever the address's count of wrong ones (a
client behind the same address as a guesser is not locked out). The route's own ``WriteAuth``
dependency stays (it documents the security scheme in the OpenAPI and guards a route mounted
elsewhere).

The pages' writes (``/submit``, ``/jobs/{id}/deploy``) are outside ``/api/v1/``: they carry a
CSRF token in the form or a header and are checked by :class:`app.http.deps.PageAuth`.
"""

from __future__ import annotations

import asyncio

from starlette.types import ASGIApp, Receive, Scope, Send

from app.http.security import THROTTLED_DELAY_S, AuthFailures, send_json, token_matches
from app.http.views import API_PREFIX
from app.settings import Settings

WRITE_METHODS = frozenset({"POST", "PUT", "PATCH", "DELETE"})
TOKEN_MISSING = "missing or invalid bearer token (Authorization: Bearer <DLCC_API_TOKEN>)"
NO_TOKEN_SET = "; the JSON API accepts no token until DLCC_API_TOKEN is set to a secret"


def bearer_token(authorization: str | None) -> str | None:
    """The credentials of an ``Authorization: Bearer <token>`` header (None for any other)."""
    if not authorization:
        return None
    scheme, _, credentials = authorization.partition(" ")
    if scheme.lower() != "bearer" or not credentials.strip():
        return None
    return credentials.strip()


def refusal_detail(settings: Settings) -> str:
    """The 401's words: what is missing, and in development mode why no token can work."""
    return TOKEN_MISSING + ("" if settings.api_token_accepted else NO_TOKEN_SET)


class WriteGate:
    """401/429 for API writes without the server's token, before the body is read (see module)."""

    def __init__(self, app: ASGIApp, settings: Settings, failures: AuthFailures) -> None:
        self.app = app
        self.settings = settings
        self.failures = failures

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if (
            scope["type"] != "http"
            or scope.get("method") not in WRITE_METHODS
            or not str(scope.get("path", "")).startswith(API_PREFIX + "/")
        ):
            await self.app(scope, receive, send)
            return
        headers = dict(scope.get("headers") or [])
        presented = bearer_token(headers.get(b"authorization", b"").decode("latin-1"))
        if token_matches(self.settings, presented):  # the right token is never throttled
            await self.app(scope, receive, send)
            return
        client = scope.get("client")
        address = client[0] if client else "unknown"
        wait = self.failures.retry_after(address)
        if wait:
            await asyncio.sleep(THROTTLED_DELAY_S)
            await send_json(
                send, 429, f"too many requests with a wrong token; retry in {wait} s", [(b"retry-after", str(wait))]
            )
            return
        self.failures.record(address)
        await send_json(send, 401, refusal_detail(self.settings), [(b"www-authenticate", "Bearer")])
