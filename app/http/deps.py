"""FastAPI dependencies: settings, store, queue, bearer-token auth, and page auth.

Two rules serve every caller: :func:`app.http.security.token_matches` (the one comparison with
``DLCC_API_TOKEN``, constant time; the public development default never matches) and
:func:`same_origin` (a browser's ``Origin``, when it sends one, must be an allowed host). API
writes need ``Authorization: Bearer <token>`` (:data:`WriteAuth`; checked first, before the body
is read, by :class:`app.http.write_gate.WriteGate`); reads are open unless
``DLCC_PROTECT_READS`` (:data:`ReadAuth`). A client address past its 401 budget
(:class:`app.http.security.AuthFailures`) is answered 429 with ``Retry-After``. Our own pages use
:class:`PageAuth` (per-session CSRF token), which never lets the browser hold the server's token.
"""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable, Callable
from typing import Annotated
from urllib.parse import urlsplit

from fastapi import Depends, HTTPException, Request, status
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from app.db.repo import JobStore
from app.http.security import (
    CSRF_FIELD,
    CSRF_HEADER,
    THROTTLED_DELAY_S,
    AuthFailures,
    client_address,
    csrf_ok,
    token_matches,
)
from app.http.write_gate import refusal_detail
from app.services.queue import JobQueue
from app.settings import Settings

_bearer = HTTPBearer(auto_error=False, description="DLCC_API_TOKEN")

TOKEN_REFUSED = "missing or wrong API token (DLCC_API_TOKEN)"


def get_settings_dep(request: Request) -> Settings:
    return request.app.state.settings


def get_store(request: Request) -> JobStore:
    return request.app.state.store


def get_queue(request: Request) -> JobQueue:
    return request.app.state.queue


SettingsDep = Annotated[Settings, Depends(get_settings_dep)]
StoreDep = Annotated[JobStore, Depends(get_store)]
QueueDep = Annotated[JobQueue, Depends(get_queue)]


def same_origin(request: Request) -> bool:
    """No ``Origin`` header (not a cross-site browser request), or one naming an allowed host
    that is also this request's ``Host``."""
    origin = request.headers.get("origin")
    if origin is None:
        return True
    if not origin or origin == "null":
        return False
    netloc = urlsplit(origin).netloc
    settings: Settings = request.app.state.settings
    return netloc == request.headers.get("host", "") and settings.host_allowed(netloc)


def _failures(request: Request) -> AuthFailures:
    return request.app.state.auth_failures


async def refuse_if_throttled(request: Request) -> None:
    """429 (with ``Retry-After``) for a client address past its budget of 401s, after
    :data:`THROTTLED_DELAY_S` (an idle wait on the event loop: it costs the server nothing)."""
    wait = _failures(request).retry_after(client_address(request))
    if wait:
        await asyncio.sleep(THROTTLED_DELAY_S)
        raise HTTPException(
            status_code=status.HTTP_429_TOO_MANY_REQUESTS,
            detail=f"too many requests with a wrong token; retry in {wait} s",
            headers={"Retry-After": str(wait)},
        )


async def refuse_if_throttled_unless(request: Request, passes: Callable[[], Awaitable[bool]]) -> None:
    """:func:`refuse_if_throttled`, except for a request that ``passes()`` (carries the right token)."""
    if _failures(request).retry_after(client_address(request)) and not await passes():
        await refuse_if_throttled(request)


def unauthorized(request: Request, detail: str, headers: dict[str, str] | None = None) -> HTTPException:
    """Count a 401 against the client address and build it."""
    _failures(request).record(client_address(request))
    return HTTPException(status_code=status.HTTP_401_UNAUTHORIZED, detail=detail, headers=headers)


async def _check(request: Request, creds: HTTPAuthorizationCredentials | None) -> None:
    """The right token always passes; a wrong one is 429 from a throttled address, else a 401."""
    settings: Settings = request.app.state.settings
    if token_matches(settings, None if creds is None else creds.credentials):
        return
    await refuse_if_throttled(request)
    raise unauthorized(request, refusal_detail(settings), {"WWW-Authenticate": "Bearer"})


async def require_token(
    request: Request, creds: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)]
) -> None:
    """Every write needs ``Authorization: Bearer <DLCC_API_TOKEN>``."""
    await _check(request, creds)


async def read_access(
    request: Request, creds: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)]
) -> None:
    """Reads are open unless ``DLCC_PROTECT_READS`` is set."""
    settings: Settings = request.app.state.settings
    if settings.protect_reads:
        await _check(request, creds)


class PageAuth:
    """Writes from our own pages: refused (403) unless same-origin and carrying the page's
    per-session CSRF token (:func:`app.http.security.csrf_ok`); the token is the server's own in
    development mode (it never reaches the browser), else the one the page's user typed.

    - ``script=True`` (the job page's ``fetch`` calls): the request must also carry
      ``X-DLCC-Page: 1`` and ``X-DLCC-CSRF``; the token comes in ``X-DLCC-Token``, and a wrong
      one is a 401 (counted against the client's 401 budget).
    - ``script=False`` (an HTML form post): CSRF in the form's ``csrf`` field, the token in its
      ``token`` field; the dependency answers whether the token matched, so the form can show
      the error next to the field.
    """

    def __init__(self, *, script: bool) -> None:
        self.script = script

    async def __call__(self, request: Request) -> bool:
        settings: Settings = request.app.state.settings
        if (self.script and request.headers.get("x-dlcc-page") != "1") or not same_origin(request):
            words = "cross-site request refused" if self.script else "cross-site form submission refused"
            raise HTTPException(status_code=status.HTTP_403_FORBIDDEN, detail=words)
        if self.script:
            if not settings.development and not token_matches(settings, request.headers.get("x-dlcc-token")):
                await refuse_if_throttled(request)
                raise unauthorized(request, TOKEN_REFUSED)
            self._require_csrf(request, request.headers.get(CSRF_HEADER))
            return True
        if not settings.development:  # a throttled address may still send the right token, in the form
            await refuse_if_throttled_unless(request, lambda: self._form_token_ok(request))
        form = await request.form()
        presented = form.get(CSRF_FIELD)
        self._require_csrf(request, presented if isinstance(presented, str) else None)
        if settings.development:
            return True
        ok = await self._form_token_ok(request)
        if not ok:
            _failures(request).record(client_address(request))
        return ok

    @staticmethod
    async def _form_token_ok(request: Request) -> bool:
        token = (await request.form()).get("token")
        return isinstance(token, str) and token_matches(request.app.state.settings, token)

    @staticmethod
    def _require_csrf(request: Request, presented: str | None) -> None:
        if not csrf_ok(request, presented):
            raise HTTPException(
                status_code=status.HTTP_403_FORBIDDEN,
                detail="missing or stale page token (CSRF); reload the page and try again",
            )


WriteAuth = Depends(require_token)
ReadAuth = Depends(read_access)
PageScriptAuth = Annotated[bool, Depends(PageAuth(script=True))]
PageFormAuth = Annotated[bool, Depends(PageAuth(script=False))]
