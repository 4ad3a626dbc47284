"""Results and failures in words, for the job and compare pages (reads result documents only)."""

from __future__ import annotations

import re
from typing import Any

from app.schemas.result import ResultDocument, read_summary
from app.services.as_deployed import check_how, spectral_words, verified_how
from app.services.errors import public_error

TERMINAL = {"succeeded", "infeasible", "failed", "cancelled"}


def kg(v: Any) -> str:
    """A mass for display: ``1.5725 kg`` or an en dash."""
    return "–" if v is None else f"{float(v):.4g} kg"


def num(v: Any, unit: str = "", digits: int = 4) -> str:
    if v is None:
        return "–"
    return f"{float(v):.{digits}g}{' ' + unit if unit else ''}"


def share(part: Any, whole: Any) -> str:
    """``part`` as a percentage of ``whole`` (``74 %``), or an en dash when either is missing
    (a stage record from before the profile, a summary IPOPT did not write)."""
    if part is None or not whole:
        return "–"
    return f"{100.0 * float(part) / float(whole):.0f} %"


_POINT = re.compile(r"^(?P<head>.+?)\s+(?P<point>\[[^\[\]]*\])$")


def name_parts(name: str) -> tuple[str, str]:
    """A job name split into its head and a study point's trailing ``[path=value, ...]`` (empty
    for other names), so the list can cut each to one line and keep the point's values in view."""
    m = _POINT.match(name)
    return (m["head"], m["point"]) if m else (name, "")


def robot_label(doc: dict[str, Any] | None) -> str:
    robot = (doc or {}).get("robot") or {}
    if robot.get("type") == "preset":
        return str(robot.get("name", "preset"))
    if robot.get("type") == "planar":
        return f"planar {len(robot.get('links', []))}R"
    return str(robot.get("type", "–"))


def path_label(doc: dict[str, Any] | None) -> str:
    tr = (doc or {}).get("trajectory") or {}
    kind = str(tr.get("type", "–"))
    if kind == "harmonic":
        w = sorted({j.get("frequency", 1.0) for j in tr.get("joints", [])})
        return f"harmonic (w = {', '.join(f'{x:g}' for x in w)} rad/s)"
    if kind == "point-to-point":
        return f"point-to-point {tuple(tr.get('start', ()))} → {tuple(tr.get('goal', ()))}"
    return kind


def binding_words(rows: list[dict[str, Any]]) -> list[str]:
    """One sentence per binding constraint (infeasibility diagnosis or active at capacity)."""
    out = []
    for b in rows:
        # a flange limit belongs to the tool link, not to a joint
        joint = "tool" if str(b.get("constraint", "")).startswith("flange") else f"joint {b.get('joint')}"
        if "needed_torque" in b:
            out.append(
                f"{joint}, {b['constraint']}: needs {b['needed_torque']:.4g} N m at t = {b['time']:.3f} s, "
                f"the envelope allows {b['limit']:.4g} N m (short by {b['excess']:.3g} N m)"
            )
        elif "from" in b:
            span = (
                f"at t = {b['from']:.3f} s"
                if abs(b["to"] - b["from"]) < 1e-9
                else f"from t = {b['from']:.3f} s to {b['to']:.3f} s"
            )
            out.append(f"{joint}, {b['constraint']} active {span}")
        else:
            out.append(f"{joint}: {b.get('constraint', '?')}")
    return out


def _deployed_details(doc: ResultDocument) -> list[str]:
    """The sampled loop's spectral radius and, with an uncertainty set, the robust capacity."""
    ver = doc.verification
    out = [f"{w[0].upper()}{w[1:]}." for w in [spectral_words(ver)] if w]
    if doc.robust_dlcc_kg is not None:
        bound = doc.robust_bound_kg
        share = f" ({100 * doc.robust_dlcc_kg / bound:.1f}% of its bound {kg(bound)})" if bound else ""
        out.append(
            f"Robust capacity {kg(doc.robust_dlcc_kg)}{share}: verified {check_how(ver) or ''} on every plant of "
            f"the uncertainty set; nominal capacity {kg(doc.nominal_dlcc_kg)}."
        )
    return out


def _verified_words(doc: ResultDocument) -> dict[str, Any]:
    """The headline of a controller that passed (:attr:`ResultDocument.verified`)."""
    ver = doc.verification
    assert ver is not None  # verified implies figures
    how = verified_how(ver)
    title = f"{how[0].upper() + how[1:] if how else 'Verified'}: DLCC {kg(doc.dlcc_kg)}"
    details = [
        f"The {doc.controller} controller carries {kg(doc.dlcc_kg)} and stays within the "
        f"tolerance ({num(ver.max_tracking_error, 'rad')} worst error against "
        f"{num(ver.tolerance, 'rad')}) and the torque envelope (worst violation "
        f"{num(ver.max_torque_violation, 'N m', 3)}) in an independent simulation" + (f", {how}." if how else ".")
    ]
    details += _deployed_details(doc)
    bound, ratio = doc.bounds.open_loop_dlcc_kg, doc.ratio_to_open_loop
    if bound is not None and ratio is not None:
        details.append(f"The open-loop bound is {kg(bound)}: closing the loop costs {100 * (1 - ratio):.2g}% of it.")
    return {"tone": "ok", "title": title, "details": details}


def verdict(job_status: str, result: dict[str, Any] | None, error: str | None) -> dict[str, Any]:
    """Headline of a job: ``{"tone": ok|warn|bad|info, "title": ..., "details": [...]}``.
    Exception text (from the worker or the result's message) is shown as a reason only."""
    r = dict(result or {})
    if r.get("message"):
        r["message"] = public_error(r["message"])
    error = public_error(error)
    status = r.get("status") or job_status
    if job_status not in TERMINAL:
        return {"tone": "info", "title": f"Job {job_status}", "details": []}
    if status == "succeeded":
        doc = read_summary(r)
        if doc is not None and doc.verified:
            return _verified_words(doc)
        how = check_how(doc.verification if doc is not None else None)
        return {
            "tone": "warn",
            "title": "Solved, but the controller does not pass verification (no DLCC claimed)",
            "details": [r.get("message", ""), *([f"Checked {how}."] if how else [])],
        }
    if status == "infeasible":
        inf = r.get("infeasibility") or {}
        details = [inf.get("reason") or r.get("message") or error or "infeasible"]
        details += binding_words(inf.get("binding") or [])
        return {"tone": "bad", "title": "Infeasible: no controller can follow this path", "details": details}
    if status == "cancelled":
        return {"tone": "info", "title": "Cancelled", "details": [r.get("message") or error or ""]}
    return {
        "tone": "bad",
        "title": "Failed",
        "details": [r.get("message") or error or "the job failed without a message"],
    }
