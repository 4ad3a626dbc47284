"""The submit form: form fields <-> job document, and validation errors keyed by form field.

Form field names mirror the document's dotted paths (``robot.links.0.mass``,
``discretization.elements``); trajectory fields carry their type
(``traj.harmonic.joints.0.amplitude``) because the types share document paths. A problem
reported by :func:`app.services.validation.check_document` for a document path is shown next to the
closest form field (:func:`field_for`).
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from app.web import library_form
from app.web.form_fields import HARMONIC_FIELDS, LINK_FIELDS, MAX_JOINTS
from app.web.form_fields import field_for as field_for
from app.web.form_fields import field_label as field_label
from app.web.form_fields import known_fields as known_fields

ROBOT_CHOICES = {
    "seed-2r": "Seed arm, Table I (preset seed-2r)",
    "seed-experimental-2r": "Experimental arm, Table IV as printed (preset, flagged)",
    "seed-experimental-2r-datasheet": "Experimental arm, AX-12A datasheet actuators (preset)",
    "planar": "Planar arm: enter links and actuators",
    **library_form.CHOICES,
}
TRAJECTORY_TYPES = {  # short enough for a phone's select; each type's fields say the rest
    "harmonic": "Harmonic (a sine per joint)",
    "polynomial": "Polynomial in t per joint",
    "expression": "Expression: a formula in t",
    "point-to-point": "Point to point, at rest",
    "waypoints": "Waypoints (smooth spline)",
}
CONTROLLERS = {  # short enough for a phone's select; the README says more
    "hjb-tracking": "hjb-tracking (verified, default)",
    "hjb-galerkin": "hjb-galerkin (paper's Algorithm 1)",
    "open-loop": "open-loop (the upper bound)",
}
EXAMPLES_DIR = Path(__file__).resolve().parents[2] / "examples"


_TRAJECTORY_DEFAULTS = {
    "traj.harmonic.joints.0.amplitude": "1",
    "traj.harmonic.joints.0.frequency": "1",
    "traj.harmonic.joints.0.phase": "0",
    "traj.harmonic.joints.0.offset": "0",
    "traj.harmonic.joints.1.amplitude": "1",
    "traj.harmonic.joints.1.frequency": "1",
    "traj.harmonic.joints.1.phase": "1.5707963267948966",
    "traj.harmonic.joints.1.offset": "0",
    "traj.harmonic.joints.2.amplitude": "0.5",
    "traj.harmonic.joints.2.frequency": "1",
    "traj.harmonic.joints.2.phase": "0",
    "traj.harmonic.joints.2.offset": "0",
    "traj.polynomial.coefficients.0": "0, 0, 1",
    "traj.polynomial.coefficients.1": "1, 0, -1",
    "traj.polynomial.coefficients.2": "0, 0.5",
    "traj.expression.joints.0": "t**2",
    "traj.expression.joints.1": "1 - t**2",
    "traj.expression.joints.2": "0.5*t",
    "traj.point-to-point.start.0": "1.1",
    "traj.point-to-point.start.1": "0",
    "traj.point-to-point.goal.0": "0",
    "traj.point-to-point.goal.1": "1.6",
    "traj.point-to-point.start.2": "0.3",
    "traj.point-to-point.goal.2": "0.35",
    "traj.point-to-point.elbow": "positive",
    "traj.waypoints.space": "joint",
    "traj.waypoints.times": "0, 0.5, 1",
    "traj.waypoints.points": "0, 1\n0.5, 0.5\n1, 0",
    "traj.waypoints.elbow": "positive",
}


@dataclass
class FormResult:
    """Outcome of reading a submitted form: the document read (``None`` when there is none to
    check, e.g. pasted text that is not JSON) and the errors keyed by form field. A guided form
    with unreadable fields still gives a document (those values are ``None``), so the document
    checks report every other problem in the same answer."""

    document: dict[str, Any] | None
    errors: dict[str, list[str]] = field(default_factory=dict)

    def add(self, key: str, reason: str) -> None:
        self.errors.setdefault(key, []).append(reason)


# ---------------------------------------------------------------------------- examples
def examples() -> dict[str, dict[str, Any]]:
    """Example documents shipped in ``examples/*.json`` (stem -> document), else the API's."""
    out: dict[str, dict[str, Any]] = {}
    if EXAMPLES_DIR.is_dir():
        for p in sorted(EXAMPLES_DIR.glob("*.json")):
            try:
                out[p.stem] = json.loads(p.read_text())
            except (OSError, ValueError):
                continue
    if not out:
        from app.http.examples import SEED_DOCUMENT, SEED_HARMONIC_SMALL

        out = {"seed-polynomial": SEED_DOCUMENT, "seed-harmonic": SEED_HARMONIC_SMALL}
    return out


def default_document() -> dict[str, Any]:
    ex = examples()
    return ex.get("seed-harmonic") or next(iter(ex.values()))


# ---------------------------------------------------------------------------- document -> form
def _num(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float) and v.is_integer() and abs(v) < 1e15:
        return str(int(v))
    return str(v)


def _list(v: Any) -> str:
    return ", ".join(_num(x) for x in v) if isinstance(v, list) else _num(v)


def values_from_document(doc: Mapping[str, Any]) -> dict[str, str]:
    """Form values that reproduce ``doc`` (as far as the guided form can express it)."""
    v: dict[str, str] = {"mode": "guided", "name": str(doc.get("name", ""))}
    robot = doc.get("robot") or {}
    from app.solver.robots.models import PRESETS

    spatial = robot.get("type") == "library"
    if spatial:
        v["robot_choice"] = library_form.choice_of(robot)
        links, gravity, acts = [], 9.81, []
    elif robot.get("type") == "preset":
        v["robot_choice"] = str(robot.get("name", "seed-2r"))
        base = PRESETS.get(v["robot_choice"], PRESETS["seed-2r"])
        links, gravity, acts = base["robot"]["links"], base["robot"].get("gravity", 9.81), base["actuators"]
    else:
        v["robot_choice"] = "planar"
        links, gravity = robot.get("links", []), robot.get("gravity", 9.81)
        acts = doc.get("actuators") or []
    v["n_links"] = str(min(max(len(links), 1), MAX_JOINTS))
    v["robot.gravity"] = _num(gravity)
    for i, lk in enumerate(links[:MAX_JOINTS]):
        for f in LINK_FIELDS:
            if f in lk:
                v[f"robot.links.{i}.{f}"] = _num(lk[f])
    for i, a in enumerate(acts[:MAX_JOINTS]):
        for f in ("stall_torque", "no_load_speed"):
            if f in a:
                v[f"actuators.{i}.{f}"] = _num(a[f])
    v.update(_TRAJECTORY_DEFAULTS)  # every type's fields filled, so switching type starts from sense
    tr = doc.get("trajectory") or {}
    kind = str(tr.get("type", "harmonic"))
    v["trajectory.type"] = kind
    if "duration" in tr:
        v["trajectory.duration"] = _num(tr["duration"])
    p = f"traj.{kind}"
    if kind == "harmonic":
        for i, j in enumerate(tr.get("joints", [])[:MAX_JOINTS]):
            for f in HARMONIC_FIELDS:
                if f in j:
                    v[f"{p}.joints.{i}.{f}"] = _num(j[f])
    elif kind == "polynomial":
        for i, c in enumerate(tr.get("coefficients", [])[:MAX_JOINTS]):
            v[f"{p}.coefficients.{i}"] = _list(c)
    elif kind == "expression":
        for i, e in enumerate(tr.get("joints", [])[:MAX_JOINTS]):
            v[f"{p}.joints.{i}"] = str(e)
        v[f"{p}.parameters"] = ", ".join(f"{k}={_num(x)}" for k, x in (tr.get("parameters") or {}).items())
    elif kind == "point-to-point":
        for key in ("start", "goal"):
            for i, x in enumerate(tr.get(key, [])[:3]):
                v[f"{p}.{key}.{i}"] = _num(x)
        v[f"{p}.elbow"] = str(tr.get("elbow", "positive"))
    elif kind == "waypoints":
        v[f"{p}.space"] = str(tr.get("space", "joint"))
        v[f"{p}.times"] = _list(tr.get("times", []))
        v[f"{p}.points"] = "\n".join(_list(pt) for pt in tr.get("points", []))
        v[f"{p}.elbow"] = str(tr.get("elbow", "positive"))
    v["tolerance"] = _num(doc.get("tolerance", 0.1))
    v["final_state"] = str(doc.get("final_state") or "")
    w = doc.get("weights") or {}
    v["weights.Q"] = _list(w.get("Q", 0.1))
    v["weights.R"] = _list(w.get("R", 1.0))
    v["controller.type"] = str((doc.get("controller") or {}).get("type", "hjb-tracking"))
    pay = doc.get("payload") or {}
    v["payload.mode"] = str(pay.get("mode", "maximize"))
    v["payload.mass"] = _num(pay["mass"]) if "mass" in pay else ""
    v["payload.method"] = str(pay.get("method", "nlp"))
    d = doc.get("discretization") or {}
    v["discretization.elements"] = _num(d.get("elements", 40))
    v["discretization.degree"] = _num(d.get("degree", 3))
    v["discretization.scheme"] = str(d.get("scheme", "radau"))
    v["verification.robustness"] = "on" if (doc.get("verification") or {}).get("robustness", True) else ""
    v["document"] = json.dumps(doc, indent=2)
    if robot.get("type") not in ("preset", "planar", "library") or len(links) > MAX_JOINTS:
        v["mode"] = "json"  # beyond the guided form (URDF, many links): edit the document itself
    return v


# ---------------------------------------------------------------------------- form -> document
class _Reader:
    """Typed reads of form strings, recording a reason per bad field."""

    def __init__(self, form: Mapping[str, str], out: FormResult) -> None:
        self.form = form
        self.out = out

    def text(self, key: str) -> str:
        return str(self.form.get(key, "") or "").strip()

    def number(self, key: str, required: bool = True, integer: bool = False) -> float | int | None:
        raw = self.text(key)
        if not raw:
            if required:
                self.out.add(key, "required: enter a number")
            return None
        try:
            val = float(raw)
        except ValueError:
            self.out.add(key, f"'{raw}' is not a number")
            return None
        if not math.isfinite(val):
            self.out.add(key, "must be a finite number")
            return None
        if integer:
            if not val.is_integer():
                self.out.add(key, "must be a whole number")
                return None
            return int(val)
        return val

    def numbers(self, key: str, raw: str | None = None, required: bool = True) -> list[float] | None:
        raw = self.text(key) if raw is None else raw
        parts = [p for p in raw.replace(";", ",").replace(" ", ",").split(",") if p.strip()]
        if not parts:
            if required:
                self.out.add(key, "required: enter numbers separated by commas")
            return None
        vals = []
        for p in parts:
            try:
                x = float(p)
            except ValueError:
                self.out.add(key, f"'{p.strip()}' is not a number")
                return None
            if not math.isfinite(x):
                self.out.add(key, "numbers must be finite")
                return None
            vals.append(x)
        return vals

    def scalar_or_list(self, key: str) -> float | list[float] | None:
        vals = self.numbers(key)
        if vals is None:
            return None
        return vals[0] if len(vals) == 1 else vals


def _trajectory(r: _Reader, kind: str, n: int, spatial: bool = False) -> dict[str, Any]:
    p = f"traj.{kind}"
    tr: dict[str, Any] = {"type": kind}
    if kind == "harmonic":
        joints = []
        for i in range(n):
            j = {}
            for f in HARMONIC_FIELDS:
                val = r.number(f"{p}.joints.{i}.{f}")  # a cleared field is an error, not a default
                if val is not None:
                    j[f] = val
            joints.append(j)
        tr["joints"] = joints
    elif kind == "polynomial":
        tr["coefficients"] = [r.numbers(f"{p}.coefficients.{i}") for i in range(n)]
    elif kind == "expression":
        joints = []
        for i in range(n):
            e = r.text(f"{p}.joints.{i}")
            if not e:
                r.out.add(f"{p}.joints.{i}", "required: a formula in t, e.g. sin(t)")
            joints.append(e)
        tr["joints"] = joints
        params: dict[str, float] = {}
        for item in [s for s in r.text(f"{p}.parameters").split(",") if s.strip()]:
            name, eq, val = item.partition("=")
            try:
                if not eq or not name.strip().isidentifier():
                    raise ValueError
                params[name.strip()] = float(val)
            except ValueError:
                r.out.add(f"{p}.parameters", f"'{item.strip()}' is not name=number")
        if params:
            tr["parameters"] = params
    elif kind == "point-to-point":
        for key in ("start", "goal"):
            tr[key] = [r.number(f"{p}.{key}.{i}") for i in range(3 if spatial else 2)]
        tr["elbow"] = r.text(f"{p}.elbow") or "positive"
    elif kind == "waypoints":
        tr["space"] = r.text(f"{p}.space") or "joint"
        tr["times"] = r.numbers(f"{p}.times")
        lines = [ln for ln in r.text(f"{p}.points").splitlines() if ln.strip()]
        if not lines:
            r.out.add(f"{p}.points", "required: one point per line, coordinates separated by commas")
        tr["points"] = [r.numbers(f"{p}.points", raw=ln) for ln in lines]
        tr["elbow"] = r.text(f"{p}.elbow") or "positive"
    if kind != "waypoints":
        dur = r.number("trajectory.duration")
        if dur is not None:
            tr["duration"] = dur
    return tr


def document_from_guided(form: Mapping[str, str]) -> FormResult:
    """The job document described by the guided form, or the fields that could not be read."""
    out = FormResult(None)
    r = _Reader(form, out)
    doc: dict[str, Any] = {"name": r.text("name")}
    choice = r.text("robot_choice") or "seed-2r"
    if choice == "planar":
        n = int(r.number("n_links", integer=True) or 2)
        if not 1 <= n <= MAX_JOINTS:
            out.add("n_links", f"the guided form takes 1 to {MAX_JOINTS} links; paste JSON for more")
            n = max(1, min(n, MAX_JOINTS))
        links = [{f: r.number(f"robot.links.{i}.{f}") for f in LINK_FIELDS} for i in range(n)]
        doc["robot"] = {"type": "planar", "links": links}
        g = r.number("robot.gravity")
        if g is not None:
            doc["robot"]["gravity"] = g
        doc["actuators"] = [
            {f: r.number(f"actuators.{i}.{f}") for f in ("stall_torque", "no_load_speed")} for i in range(n)
        ]
    elif library_form.is_library(choice):
        doc["robot"], n = library_form.robot(choice)
    elif choice in ROBOT_CHOICES:
        from app.solver.robots.models import PRESETS

        doc["robot"] = {"type": "preset", "name": choice}
        n = len(PRESETS[choice]["robot"]["links"])
    else:
        out.add("robot_choice", "choose a preset or 'planar'")
        n = 2
    kind = r.text("trajectory.type") or "harmonic"
    spatial = library_form.is_library(choice)
    if kind not in TRAJECTORY_TYPES:
        out.add("trajectory.type", f"unknown trajectory type '{kind}'")
    elif spatial and kind not in library_form.TRAJECTORIES:
        out.add("trajectory.type", "library robots take a point-to-point move or waypoints here; paste JSON for others")
    else:
        doc["trajectory"] = _trajectory(r, kind, n, spatial)
    tol = r.number("tolerance")
    if tol is not None:
        doc["tolerance"] = tol
    fs = r.text("final_state")
    if fs:
        doc["final_state"] = fs
    doc["weights"] = {"Q": r.scalar_or_list("weights.Q"), "R": r.scalar_or_list("weights.R")}
    doc["controller"] = {"type": r.text("controller.type") or "hjb-tracking"}
    mode = r.text("payload.mode") or "maximize"
    if mode == "fixed":
        doc["payload"] = {"mode": "fixed", "mass": r.number("payload.mass")}
    else:
        doc["payload"] = {"mode": "maximize", "method": r.text("payload.method") or "nlp"}
    doc["discretization"] = {
        "elements": r.number("discretization.elements", integer=True),
        "degree": r.number("discretization.degree", integer=True),
        "scheme": r.text("discretization.scheme") or "radau",
    }
    doc["verification"] = {"robustness": bool(r.text("verification.robustness"))}
    out.document = doc  # even with unreadable fields: the checks still name every other problem
    return out


def summary_items(errors: Mapping[str, list[str]]) -> list[tuple[str, str, list[str]]]:
    """The error summary's bullets, ``(form field key, label, reasons)``: one per form field, and
    in JSON mode one per document path reported (``"tolerance: must be > 0"`` is the bullet
    ``tolerance`` with reason ``must be > 0``), in the order first reported."""
    items: list[tuple[str, str, list[str]]] = []
    for key, reasons in errors.items():
        if key != "document":
            items.append((key, field_label(key), list(reasons)))
            continue
        by_path: dict[str, list[str]] = {}
        for reason in reasons:
            path, sep, why = reason.partition(": ")
            if sep:
                by_path.setdefault(path, []).append(why)
            else:
                by_path.setdefault(field_label(key), []).append(reason)
        items.extend((key, path, whys) for path, whys in by_path.items())
    return items


def problem_count(errors: Mapping[str, list[str]]) -> int:
    """Fields to fix: one per bullet of :func:`summary_items`."""
    return len(summary_items(errors))


def json_depth(value: Any) -> int:
    """Nesting depth of a parsed JSON value (a scalar is 0, ``[]`` is 1), without recursion."""
    deepest, stack = 0, [(value, 0)]
    while stack:
        item, depth = stack.pop()
        deepest = max(deepest, depth)
        children = item.values() if isinstance(item, dict) else item if isinstance(item, list) else ()
        stack.extend((v, depth + 1) for v in children)
    return deepest


def document_from_json(text: str, max_depth: int = 64) -> FormResult:
    """A pasted JSON document, or the syntax error with its line and column; nesting deeper
    than ``max_depth`` and integers of more than 4300 digits are refused with a reason."""
    out = FormResult(None)
    if not text.strip():
        out.add("document", "paste a job document (JSON)")
        return out
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        out.add("document", f"not valid JSON: {exc.msg} at line {exc.lineno}, column {exc.colno}")
        return out
    except ValueError:  # int() refuses integer literals over sys.get_int_max_str_digits() digits
        out.add("document", f"not accepted: an integer longer than {sys.get_int_max_str_digits()} digits")
        return out
    except RecursionError:
        depth = max_depth + 1
    else:
        depth = json_depth(doc)
    if depth > max_depth:
        out.add("document", f"not accepted: JSON nested deeper than {max_depth} levels")
        return out
    if not isinstance(doc, dict):
        out.add("document", "the job document must be a JSON object")
        return out
    out.document = doc
    return out

