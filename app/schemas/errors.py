"""The one error type whose words a client may read, and the words for any other failure.

:class:`PublicError` is raised on purpose: its ``reason`` is written for the user and is what an
API answer, a page or a stored job carries (the services' errors are its subclasses). Any other
exception escaping a solve is a bug: the client reads :func:`internal_reason` (its class name at
most), the exception's text and traceback go to the worker's log."""

from __future__ import annotations

import re


class PublicError(Exception):
    """An error raised on purpose; ``reason`` names no internals and may be shown as it is."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


def internal_reason(kind: str = "") -> str:
    """What a client reads for an exception nobody raised on purpose; ``kind`` its class name."""
    where = f" ({kind.rsplit('.', 1)[-1]})" if kind else ""
    return f"internal error in the solver{where}; the details are in the worker's log"


_EXCEPTION_TEXT = re.compile(r"^\s*([A-Za-z_][\w.]*(?:Error|Exception|Exit|Interrupt|Warning))\b\s*(?::|$)")


def public_error(text: str | None) -> str | None:
    """Stored failure text as a client may read it. The worker stores public reasons; what can
    still hold an exception's own words is a result the solver's pipeline marked failed
    (``"KeyError: ..."`` of the exception it caught) and rows written before the worker did so:
    those become :func:`internal_reason` of the class; any other text is kept."""
    if not text:
        return text
    if "Traceback (most recent call last)" in text:
        return internal_reason()
    match = _EXCEPTION_TEXT.match(text)
    return text if match is None else internal_reason(match.group(1))
