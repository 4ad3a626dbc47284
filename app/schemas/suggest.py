"""The closest known field name for a misspelt one ("did you mean `tolerance`?").

:func:`field_names_at` walks a pydantic model along an error location (as pydantic reports it:
field names, list indices and the tags of discriminated unions such as ``planar``) and returns
the field names a document may use at that place; :func:`closest` picks the nearest by
``difflib``'s ratio (at least :data:`CUTOFF`), so an unknown field is answered with the one the
writer most likely meant, or nothing when no name is close.
"""

from __future__ import annotations

import difflib
import types
from collections.abc import Iterable, Sequence
from typing import Annotated, Any, Literal, Union, get_args, get_origin

from pydantic import BaseModel

CUTOFF = 0.7


def _members(tp: Any) -> list[Any]:
    """``tp`` with ``Annotated``, ``Optional`` and unions flattened into their member types."""
    origin = get_origin(tp)
    if origin is Annotated:
        return _members(get_args(tp)[0])
    if origin in (Union, types.UnionType):
        return [m for a in get_args(tp) for m in _members(a)]
    return [tp]


def _is_model(tp: Any) -> bool:
    return isinstance(tp, type) and issubclass(tp, BaseModel)


def _tagged(model: type[BaseModel], tag: str) -> bool:
    """Whether one of ``model``'s fields is a ``Literal`` that admits ``tag`` (a union's tag)."""
    for f in model.model_fields.values():
        if any(get_origin(m) is Literal and tag in get_args(m) for m in _members(f.annotation)):
            return True
    return False


def field_names_at(model: type[BaseModel], loc: Sequence[Any]) -> list[str]:
    """The field names of every model that can stand at ``loc`` inside ``model`` (sorted)."""
    current: list[Any] = [model]
    for part in loc:
        following: list[Any] = []
        for tp in current:
            members = _members(tp)
            models = [m for m in members if _is_model(m)]
            if isinstance(part, str) and len(models) > 1:  # a union: the part may be its tag
                tagged = [m for m in models if _tagged(m, part)]
                if tagged:
                    following += tagged
                    continue
            for m in members:
                if isinstance(part, int):
                    if get_origin(m) in (list, tuple):
                        following += [a for a in get_args(m) if a is not Ellipsis]
                elif _is_model(m) and part in m.model_fields:
                    following.append(m.model_fields[part].annotation)
        current = following
    names: set[str] = set()
    for tp in current:
        names.update(*(m.model_fields for m in _members(tp) if _is_model(m)))
    return sorted(names)


def closest(name: str, candidates: Iterable[str]) -> str | None:
    """The candidate nearest to ``name`` (case-insensitive), or None when none is close."""
    pool = {c.lower(): c for c in candidates}
    found = difflib.get_close_matches(name.lower(), list(pool), n=1, cutoff=CUTOFF)
    return pool[found[0]] if found else None


def suggestion(model: type[BaseModel], loc: Sequence[Any]) -> str | None:
    """For an unknown field at ``loc`` (its last part the unknown name): the field meant, if any."""
    if not loc or not isinstance(loc[-1], str):
        return None
    return closest(loc[-1], field_names_at(model, loc[:-1]))
