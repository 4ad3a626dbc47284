"""The one rule for a job's or a study's id, wherever an id arrives from outside: the API's and
the pages' path parameters, the gateway's ``job_id``, the compare pages' ``ids`` and the queue's
messages. The store writes ``uuid.uuid4()`` text; the rule admits any 1 to 64 letters, digits and
hyphens, so that a well-formed id the store does not hold is a 404 everywhere, never a 422 in one
place and a 404 in another."""

from __future__ import annotations

import re

ID_PATTERN = r"^[0-9A-Za-z-]{1,64}$"
_ID = re.compile(ID_PATTERN)


def is_id(text: object) -> bool:
    """Is ``text`` a string of the id form (:data:`ID_PATTERN`)?"""
    return isinstance(text, str) and _ID.fullmatch(text) is not None
