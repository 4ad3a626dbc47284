"""pydantic validation errors as the ``(field path, reason)`` pairs a 422 answer carries: the
tags of discriminated unions dropped from the path, an unknown field answered with the closest
known one (:mod:`app.schemas.suggest`)."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel

from app.schemas.suggest import suggestion


def format_validation_errors(
    errors: list[dict[str, Any]], model: type[BaseModel] | None = None
) -> list[tuple[str, str]]:
    """pydantic ``errors()`` -> ``[(dotted field path, reason)]`` with union tags removed. With the
    ``model`` the errors are of, an unknown field is answered with the closest known one at its
    place (:mod:`app.schemas.suggest`)."""
    out = []
    for e in errors:
        raw = tuple(e.get("loc", ()))
        loc = _field_path(raw)
        msg = str(e.get("msg", "invalid"))
        for prefix in ("Value error, ", "Assertion failed, "):
            if msg.startswith(prefix):
                msg = msg[len(prefix) :]
        if e.get("type") == "extra_forbidden":
            meant = suggestion(model, raw) if model is not None else None
            msg = f"unknown field; did you mean `{meant}`?" if meant else "unknown field"
        out.append((".".join(loc) or "(document)", msg))
    return out


_UNION_TAGS = {
    "planar",
    "preset",
    "urdf",
    "library",
    "expression",
    "polynomial",
    "harmonic",
    "point-to-point",
    "waypoints",
    "hjb-tracking",
    "hjb-galerkin",
    "open-loop",
    "maximize",
    "fixed",
    "box",
    "cylinder",
    "sphere",
    "function-after",
}


def _field_path(raw: tuple[Any, ...]) -> list[str]:
    """The field names of a pydantic location: union tags dropped, but a field spelt like a tag
    right after one kept (``robot.urdf`` of a urdf robot: location ``robot, urdf, urdf``), and so is
    a first part (a tag follows the field of its union)."""
    out: list[str] = []
    after_tag = True
    for p in raw:
        if isinstance(p, str) and p.startswith("function-"):
            continue
        if _is_union_tag(p) and not after_tag:
            after_tag = True
            continue
        out.append(str(p))
        after_tag = False
    return out


def _is_union_tag(p: Any) -> bool:
    return isinstance(p, str) and (p in _UNION_TAGS or p.startswith("function-"))
