"""What the ``dlcc`` commands share: reading a job document file (JSON, its URDF file) and
checking it as the service would, without its request limits."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

from app.services.numbers import out_of_range
from app.services.validation import check


class InputError(Exception):
    """A job document file the command cannot use; the message names the file or field."""


def load_json(path: Path) -> Any:
    """The JSON value in ``path``. Raises :class:`InputError` naming the file."""
    try:
        text = path.read_text()
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc.strerror})") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"{path}: not valid JSON: {exc.msg} at line {exc.lineno}, column {exc.colno}") from None
    except RecursionError:
        raise InputError(f"{path}: JSON nested too deeply") from None
    except ValueError:  # an integer literal over sys.get_int_max_str_digits() digits
        raise InputError(f"{path}: an integer longer than {sys.get_int_max_str_digits()} digits") from None


def document_errors(doc: Any) -> list[tuple[str, str]]:
    """Every problem with ``doc`` as ``(field, reason)``: numbers of no physical size first
    (:func:`app.services.numbers.out_of_range`), then the service's checks without its request
    limits (:func:`app.services.validation.check`: schema and single-field errors together, then
    the model). A check that crashes is reported as a problem of the document, never as a
    traceback."""
    big = out_of_range(doc)
    if big:
        return big
    try:
        return check(doc, None).problems
    except (OverflowError, ValueError, ArithmeticError, RecursionError) as exc:
        return [("(document)", f"could not be checked: {type(exc).__name__}")]


MAX_URDF_CHARS = 1_000_000  # as robot.urdf accepts


def read_urdf_file(doc: Any, folder: Path, urdf: Path | None = None) -> Any:
    """``doc`` with a urdf robot's ``urdf_file`` (relative to ``folder``, the job document's) or the
    ``--urdf`` file read into ``robot.urdf`` (``--urdf`` wins). Raises :class:`InputError`."""
    robot = doc.get("robot") if isinstance(doc, dict) else None
    if not isinstance(robot, dict) or (urdf is None and "urdf_file" not in robot):
        return doc
    if robot.get("type") != "urdf":
        raise InputError("--urdf / robot.urdf_file: only a robot of type urdf reads a URDF file")
    field = "--urdf" if urdf is not None else "robot.urdf_file"
    value = robot.get("urdf_file")
    if urdf is None and not isinstance(value, str):
        raise InputError("robot.urdf_file: expected a file path (a string)")
    path = urdf if urdf is not None else folder / str(value)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise InputError(f"{field}: cannot read {path} ({exc.strerror})") from None
    except UnicodeDecodeError:
        raise InputError(f"{field}: {path} is not UTF-8 text (a URDF is XML)") from None
    if len(text) > MAX_URDF_CHARS:
        raise InputError(f"{field}: {path} has {len(text)} characters; at most {MAX_URDF_CHARS} are accepted")
    robot = {k: v for k, v in robot.items() if k != "urdf_file"}
    robot["urdf"] = text
    return {**doc, "robot": robot}
