"""HTTP hardening shared by the API and the pages.

- :class:`HttpGuard` (ASGI middleware): a request whose ``Host`` is not on
  ``DLCC_ALLOWED_HOSTS`` is answered 400 before routing (DNS rebinding); development mode answers
  403 on a non-loopback listening address; every answer gets ``X-Frame-Options: DENY``,
  ``Content-Security-Policy: frame-ancestors 'none'``, ``X-Content-Type-Options: nosniff`` and
  ``Referrer-Policy: same-origin``.
- :class:`AuthFailures`: at most ``DLCC_AUTH_FAILURES_PER_MINUTE`` 401s per client address per
  minute; beyond that the address is answered 429 with ``Retry-After`` (s) without checking.
- Page sessions: a random ``dlcc_session`` cookie (HttpOnly, SameSite=Strict) and its CSRF
  token, an HMAC-SHA256 of the session under a secret kept in ``<data_dir>/session-secret``;
  page forms carry it as ``csrf``, page scripts as ``X-DLCC-CSRF``.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import secrets
import threading
import time
from collections import OrderedDict, deque

from starlette.requests import Request
from starlette.responses import Response
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from app.settings import Settings, is_loopback, read_or_create_token

SESSION_COOKIE = "dlcc_session"
CSRF_HEADER = "x-dlcc-csrf"
CSRF_FIELD = "csrf"
SECURITY_HEADERS = [
    (b"x-frame-options", b"DENY"),
    (b"content-security-policy", b"frame-ancestors 'none'"),
    (b"x-content-type-options", b"nosniff"),
    (b"referrer-policy", b"same-origin"),
]


THROTTLED_DELAY_S = 1.0  # a throttled client waits this long for its 429: a guessing loop slows down


async def send_json(send: Send, status: int, detail: str, extra: list[tuple[bytes, str]] | None = None) -> None:
    """Answer ``{"detail": detail}`` with ``status`` straight from ASGI (the security headers
    included, ``extra`` headers added)."""
    raw = json.dumps({"detail": detail}).encode()
    headers = [(b"content-type", b"application/json"), (b"content-length", str(len(raw)).encode())]
    headers += [(name, value.encode("latin-1")) for name, value in extra or []]
    await send({"type": "http.response.start", "status": status, "headers": headers + SECURITY_HEADERS})
    await send({"type": "http.response.body", "body": raw})


def token_matches(settings: Settings, presented: str | None) -> bool:
    """Whether ``presented`` is the server's token (never true when either is empty); constant time."""
    if not settings.api_token_accepted or not presented:
        return False
    return hmac.compare_digest(str(presented).encode(), settings.api_token.encode())


class HttpGuard:
    """Host check, development-mode loopback check and security headers (see module)."""

    def __init__(self, app: ASGIApp, settings: Settings) -> None:
        self.app = app
        self.settings = settings

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        host = dict(scope.get("headers") or []).get(b"host", b"").decode("latin-1")
        if not self.settings.host_allowed(host):
            await send_json(send, 400, "this service does not answer for that Host (DLCC_ALLOWED_HOSTS)")
            return
        server = scope.get("server")
        if self.settings.development and server and server[0] and not is_loopback(str(server[0])):
            await send_json(send, 403, "development mode serves loopback addresses only")
            return

        async def send_with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                present = {k.lower() for k, _ in message.get("headers", [])}
                extra = [(k, v) for k, v in SECURITY_HEADERS if k not in present]
                message = {**message, "headers": list(message.get("headers", [])) + extra}
            await send(message)

        await self.app(scope, receive, send_with_headers)


class AuthFailures:
    """Sliding one-minute window of 401s per client address (bounded memory)."""

    WINDOW_S = 60.0
    MAX_CLIENTS = 10_000

    def __init__(self, per_minute: int) -> None:
        self.per_minute = per_minute
        self._seen: OrderedDict[str, deque[float]] = OrderedDict()
        self._lock = threading.Lock()

    def _recent(self, client: str, now: float) -> deque[float]:
        times = self._seen.setdefault(client, deque())
        while times and now - times[0] > self.WINDOW_S:
            times.popleft()
        return times

    def retry_after(self, client: str) -> int:
        """Seconds until ``client`` may try again (0: it may now)."""
        now = time.monotonic()
        with self._lock:
            times = self._recent(client, now)
            if len(times) < self.per_minute:
                return 0
            return max(1, int(self.WINDOW_S - (now - times[0])) + 1)

    def record(self, client: str) -> None:
        now = time.monotonic()
        with self._lock:
            self._recent(client, now).append(now)
            self._seen.move_to_end(client)
            while len(self._seen) > self.MAX_CLIENTS:
                self._seen.popitem(last=False)


def client_address(request: Request) -> str:
    return request.client.host if request.client else "unknown"


# ---------------------------------------------------------------------------- page sessions
def session_secret(settings: Settings) -> bytes:
    """The CSRF secret of this data directory (created on first use, mode 0600)."""
    return read_or_create_token(settings.data_dir / "session-secret").encode()


def csrf_for(secret: bytes, session: str) -> str:
    return hmac.new(secret, session.encode(), hashlib.sha256).hexdigest()


def page_session(request: Request) -> tuple[str, bool]:
    """The browser's session id and whether it is new (the cookie must then be set)."""
    current = request.cookies.get(SESSION_COOKIE, "")
    if 20 <= len(current) <= 100 and current.isascii():
        return current, False
    return secrets.token_urlsafe(32), True


def page_csrf(request: Request) -> tuple[str, str | None]:
    """``(csrf token for the page, session cookie to set or None)``."""
    session, new = page_session(request)
    return csrf_for(request.app.state.session_secret, session), session if new else None


def set_session_cookie(response: Response, session: str | None) -> Response:
    if session is not None:
        response.set_cookie(SESSION_COOKIE, session, httponly=True, samesite="strict", path="/")
    return response


def csrf_ok(request: Request, presented: str | None) -> bool:
    """Whether ``presented`` is the CSRF token of the request's session cookie."""
    session = request.cookies.get(SESSION_COOKIE, "")
    if not session or not presented:
        return False
    expected = csrf_for(request.app.state.session_secret, session)
    return hmac.compare_digest(expected.encode(), str(presented).encode())
