"""Binding intervals: where a constraint of the NLP binds, as [t_first, t_last] runs per joint (the
result document's ``binding``; read by the limit rows and the report)."""

from __future__ import annotations

import numpy as np

from app.schemas.result import BindingInterval

MAX_BINDING_INTERVALS = 20


def intervals(t: np.ndarray, active: np.ndarray, name: str, joint: int) -> list[BindingInterval]:
    """Maximal runs of consecutive ``True`` in ``active`` as [t_first, t_last] intervals of the
    0-based ``joint`` (reported 1-based)."""
    out = []
    i = 0
    while i < len(t):
        if active[i]:
            j = i
            while j + 1 < len(t) and active[j + 1]:
                j += 1
            out.append(BindingInterval(constraint=name, joint=joint + 1, from_=float(t[i]), to=float(t[j])))
            i = j + 1
        else:
            i += 1
    return out
