"""Numbers in a job document must be of a physical size: every number's magnitude is at most
:data:`MAX_MAGNITUDE`. Far larger ones (``gear_ratio: 1e300``, a 400-digit integer) are not
values any robot has, and they overflow floating point inside the model (``1e300 ** 2`` raises
``OverflowError`` in Python), so they are refused up front with the field named.
"""

from __future__ import annotations

import math
from typing import Any

MAX_MAGNITUDE = 1e12


def _describe(value: int | float) -> str:
    if isinstance(value, int) and len(str(abs(value))) > 15:
        return f"an integer of {len(str(abs(value)))} digits"
    return f"{float(value):g}"


def out_of_range(document: Any) -> list[tuple[str, str]]:
    """``[(dotted field path, reason)]`` for every number in ``document`` (a parsed JSON value)
    whose magnitude exceeds :data:`MAX_MAGNITUDE` (non-finite numbers are left to the schema)."""
    problems: list[tuple[str, str]] = []
    stack: list[tuple[str, Any]] = [("", document)]
    while stack:
        path, value = stack.pop()
        if isinstance(value, dict):
            stack.extend((f"{path}.{k}" if path else str(k), v) for k, v in value.items())
        elif isinstance(value, list):
            stack.extend((f"{path}.{i}" if path else str(i), v) for i, v in enumerate(value))
        elif isinstance(value, bool) or not isinstance(value, int | float):
            continue
        elif isinstance(value, int) and abs(value) <= MAX_MAGNITUDE:
            continue
        elif isinstance(value, float) and (not math.isfinite(value) or abs(value) <= MAX_MAGNITUDE):
            continue  # nan and inf: the schema names them ("Input should be a finite number")
        else:
            problems.append(
                (path or "(document)", f"{_describe(value)} is out of range (|x| <= {MAX_MAGNITUDE:g} accepted)")
            )
    return sorted(problems)
