"""Checks of single fields that need no valid whole document, so they are reported together
with the schema's errors (a ``^`` in a formula is named in the same answer as a negative mass,
not after it is fixed).

Today: every formula of an ``expression`` trajectory is parsed on its own
(:func:`app.solver.problem.expressions.parse_expression`: syntax tree only, never evaluated), one
problem per bad formula. Each check reads the raw JSON object defensively: a field of the wrong
type is the schema's to report, not ours.
"""

from __future__ import annotations

import math
from typing import Any

from app.solver.errors import SpecError


def _parameters(trajectory: dict[str, Any]) -> dict[str, float]:
    """The trajectory's numeric parameters (others are the schema's to refuse)."""
    raw = trajectory.get("parameters")
    if not isinstance(raw, dict):
        return {}
    return {
        str(k): float(v)
        for k, v in raw.items()
        if isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(float(v))
    }


def _formula_problems(trajectory: dict[str, Any]) -> list[tuple[str, str]]:
    joints = trajectory.get("joints")
    if trajectory.get("type") != "expression" or not isinstance(joints, list):
        return []
    import casadi as ca

    from app.solver.problem.expressions import parse_expression

    t = ca.SX.sym("t")
    params = _parameters(trajectory)
    problems = []
    for i, text in enumerate(joints):
        if not isinstance(text, str):
            continue
        try:
            parse_expression(text, t, params, f"trajectory.joints.{i}")
        except SpecError as exc:
            problems.append((exc.field, exc.reason))
    return problems


def has_local_checks(document: Any) -> bool:
    """Whether :func:`local_problems` has anything to check in ``document`` (cheap: no parsing),
    so a caller can skip handing a schema-refused document to the checker processes."""
    trajectory = document.get("trajectory") if isinstance(document, dict) else None
    return isinstance(trajectory, dict) and trajectory.get("type") == "expression"


def local_problems(document: Any) -> list[tuple[str, str]]:
    """Problems of single fields of a raw job document (a JSON object), as ``(field, reason)``."""
    if not isinstance(document, dict):
        return []
    trajectory = document.get("trajectory")
    return _formula_problems(trajectory) if isinstance(trajectory, dict) else []


def merge(first: list[tuple[str, str]], more: list[tuple[str, str]]) -> list[tuple[str, str]]:
    """``first`` then the problems of ``more`` whose field ``first`` does not name already."""
    named = {f for f, _ in first}
    return first + [(f, r) for f, r in more if f not in named]
