"""Slow and crowding clients: uvicorn's h11 protocol with request deadlines and a per-address cap.

uvicorn closes an idle keep-alive connection after ``timeout_keep_alive`` but sets no deadline
on a request in flight: a client that sends half a request head (or a body slower than a byte
every few seconds) holds its connection, and its memory, for as long as it likes. This protocol
(``uvicorn --http app.api.connection_guard:GuardedH11Protocol``, what ``dlcc serve`` runs) adds:

* **head deadline** (``DLCC_HEADER_TIMEOUT``, s): from the moment a connection opens, or a
  response ends on a kept-alive one, the next request head must be complete within it;
* **body deadline** (``DLCC_BODY_TIMEOUT``, s): once the head is in, the whole body must arrive
  within it;
* **connections per client address** (``DLCC_MAX_CONNECTIONS_PER_CLIENT``): a connection beyond it
  is closed at once. Behind a reverse proxy every client shares the proxy's address: set the
  limit there (README, Security) and raise this one.

A missed deadline is answered ``408 Request Timeout`` with ``Connection: close`` when no response
has started, then the connection is closed. The total number of connections is capped by
uvicorn's own ``--limit-concurrency`` (503 beyond it), which ``dlcc serve`` sets from
``DLCC_MAX_CONNECTIONS``.
"""

from __future__ import annotations

import asyncio
import logging
from collections import Counter
from typing import Any

import h11
from uvicorn.protocols.http.h11_impl import H11Protocol

from app.settings import get_settings

log = logging.getLogger("dlcc.api")

_BY_ADDRESS: Counter[str] = Counter()  # open connections per client address, this process
_TIMEOUT_BODY = b"request not received in time; send the whole request at once\n"


class GuardedH11Protocol(H11Protocol):
    """:class:`H11Protocol` with a head deadline, a body deadline and a per-address cap."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        s = get_settings()
        self._head_timeout = float(s.header_timeout)
        self._body_timeout = float(s.body_timeout)
        self._per_client = int(s.max_connections_per_client)
        self._deadline: asyncio.TimerHandle | None = None
        self._waiting_for: str = ""  # "head", "body" or "" (nothing awaited from the client)
        self._address: str | None = None

    # ------------------------------------------------------------------ asyncio.Protocol
    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        super().connection_made(transport)
        self._address = self.client[0] if self.client else None
        if self._address is not None:
            _BY_ADDRESS[self._address] += 1
            if _BY_ADDRESS[self._address] > self._per_client:
                log.warning("closing a connection from %s: over %d open connections", self._address, self._per_client)
                transport.close()
                return
        self._arm("head")

    def connection_lost(self, exc: Exception | None) -> None:
        self._disarm()
        if self._address is not None:
            _BY_ADDRESS[self._address] -= 1
            if _BY_ADDRESS[self._address] <= 0:
                del _BY_ADDRESS[self._address]
            self._address = None
        super().connection_lost(exc)

    def data_received(self, data: bytes) -> None:
        super().data_received(data)
        self._follow_state()

    def on_response_complete(self) -> None:
        super().on_response_complete()
        self._follow_state()

    # ------------------------------------------------------------------ deadlines
    def _follow_state(self) -> None:
        """Arm the deadline of what the client still owes (a head or the rest of a body)."""
        if self.transport.is_closing():
            self._disarm()
            return
        state = self.conn.their_state
        if state is h11.IDLE:
            wanted = "head"
        elif state is h11.SEND_BODY:
            wanted = "body"
        else:
            wanted = ""
        if wanted != self._waiting_for:
            self._disarm()
            if wanted:
                self._arm(wanted)

    def _arm(self, what: str) -> None:
        timeout = self._head_timeout if what == "head" else self._body_timeout
        self._waiting_for = what
        self._deadline = self.loop.call_later(timeout, self._expired, what)

    def _disarm(self) -> None:
        if self._deadline is not None:
            self._deadline.cancel()
        self._deadline = None
        self._waiting_for = ""

    def _expired(self, what: str) -> None:
        self._deadline = None
        self._waiting_for = ""
        if self.transport.is_closing():
            return
        started = self.cycle is not None and self.cycle.response_started
        partial = what == "body" or bool(self.conn.trailing_data[0])  # an idle kept-alive one just closes
        if partial and not started:
            head = (
                b"HTTP/1.1 408 Request Timeout\r\ncontent-type: text/plain; charset=utf-8\r\nconnection: close\r\n"
                b"content-length: %d\r\n\r\n" % len(_TIMEOUT_BODY)
            )
            self.transport.write(head + _TIMEOUT_BODY)
        if self.cycle is not None and not self.cycle.response_complete:
            self.cycle.disconnected = True  # the app's receive() sees a disconnect, not a hang
            self.cycle.message_event.set()
        self.transport.close()
