"""FastAPI dependencies: settings, store, queue, bearer-token auth, and page auth.

Two rules serve every caller: :func:`token_matches` (the one comparison with
``DLCC_API_TOKEN``, constant time) and :func:`same_origin` (a browser's ``Origin``, when it sends
one, must name this host). API writes need ``Authorization: Bearer <token>`` (:data:`WriteAuth`);
reads are open unless ``DLCC_PROTECT_READS`` (:data:`ReadAuth`). Our own pages use
:class:`PageAuth`, which never lets the browser hold the server's token.
"""

from __future__ import annotations

import hmac
from typing import Annotated
from urllib.parse import urlsplit

from fastapi import Depends, HTTPException, Request, status
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from app.db.repo import JobStore
from app.settings import Settings
from worker.queue import JobQueue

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


def token_matches(settings: Settings, presented: str | None) -> bool:
    """Whether ``presented`` is the server's token (never true when either is empty)."""
    token = settings.api_token
    return bool(presented) and bool(token) and hmac.compare_digest(str(presented).encode(), token.encode())


def same_origin(request: Request) -> bool:
    """No ``Origin`` header (not a cross-site browser request), or one naming this host."""
    origin = request.headers.get("origin")
    if origin is None:
        return True
    if not origin or origin == "null":
        return False
    return urlsplit(origin).netloc == request.headers.get("host", "")


def _check(settings: Settings, creds: HTTPAuthorizationCredentials | None) -> None:
    if not token_matches(settings, None if creds is None else creds.credentials):
        raise HTTPException(
            status_code=status.HTTP_401_UNAUTHORIZED,
            detail="missing or invalid bearer token (Authorization: Bearer <DLCC_API_TOKEN>)",
            headers={"WWW-Authenticate": "Bearer"},
        )


def require_token(request: Request, creds: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)]) -> None:
    """Every write needs ``Authorization: Bearer <DLCC_API_TOKEN>``."""
    _check(request.app.state.settings, creds)


def read_access(request: Request, creds: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)]) -> None:
    """Reads are open unless ``DLCC_PROTECT_READS`` is set."""
    settings: Settings = request.app.state.settings
    if settings.protect_reads:
        _check(settings, creds)


class PageAuth:
    """Writes from our own pages: refused (403) unless same-origin; the token is the server's
    own in development mode (it never reaches the browser), else the one the page's user typed.

    - ``script=True`` (the job page's ``fetch`` calls): the request must also carry
      ``X-DLCC-Page: 1`` (a cross-site page cannot send it without a CORS preflight, which is
      never granted); the token comes in ``X-DLCC-Token``, and a wrong one is a 401.
    - ``script=False`` (an HTML form post): the token is the form's ``token`` field; the
      dependency answers whether it matched, so the form can show the error next to the field.
    """

    def __init__(self, *, script: bool) -> None:
        self.script = script

    async def __call__(self, request: Request) -> bool:
        settings: Settings = request.app.state.settings
        if (self.script and request.headers.get("x-dlcc-page") != "1") or not same_origin(request):
            words = "cross-site request refused" if self.script else "cross-site form submission refused"
            raise HTTPException(status_code=status.HTTP_403_FORBIDDEN, detail=words)
        if settings.development:
            return True
        if self.script:
            if not token_matches(settings, request.headers.get("x-dlcc-token")):
                raise HTTPException(status_code=status.HTTP_401_UNAUTHORIZED, detail=TOKEN_REFUSED)
            return True
        token = (await request.form()).get("token")
        return isinstance(token, str) and token_matches(settings, token)


WriteAuth = Depends(require_token)
ReadAuth = Depends(read_access)
PageScriptAuth = Annotated[bool, Depends(PageAuth(script=True))]
PageFormAuth = Annotated[bool, Depends(PageAuth(script=False))]
