"""What a job row keeps beside its full result, so that pages and listings never load it.

- ``result_summary``: the result document without its large parts (:data:`LARGE_PARTS`:
  ``series``, the simulated time series, and ``gains``, the gain table), each of which can be
  megabytes (``rate_hz x duration`` rows);
- ``result_parts``: a few facts about those parts (:func:`result_parts`), what a page needs to
  decide which plots, downloads and sections to show without reading them;
- the summary columns (:func:`summarize`): capacity (kg), open-loop bound (kg), verified, solve
  time (s), message.
"""

from __future__ import annotations

from typing import Any

from app.schemas.result import read_summary

LARGE_PARTS = ("series", "gains")  # result keys kept out of result_summary


def result_summary(result: dict[str, Any]) -> dict[str, Any]:
    """The result document without its large parts (:data:`LARGE_PARTS`)."""
    return {k: v for k, v in result.items() if k not in LARGE_PARTS}


def result_parts(result: dict[str, Any]) -> dict[str, Any]:
    """Facts about the large parts, in a few bytes: ``{"series": {"samples": n, "spatial": bool,
    "planar": bool} | null, "gains": {"coefficients": bool, "coordinates": str | null,
    "link_lengths": [m, ...] | null} | null}``.

    ``series.samples`` counts the time samples; ``spatial``: a 3-D arm's frames are in it;
    ``planar``: it holds what the planar animation draws (``q`` and tool positions).
    ``gains.link_lengths`` (m): a planar arm's link lengths (the animation's skeleton)."""
    series = result.get("series")
    gains = result.get("gains")
    out: dict[str, Any] = {"series": None, "gains": None}
    if isinstance(series, dict):
        frames = series.get("arm_frames")
        out["series"] = {
            "samples": len(series.get("time") or []),
            "spatial": bool(isinstance(frames, dict) and frames.get("points")),
            "planar": bool(series.get("q")),
        }
    if isinstance(gains, dict) and gains:
        robot = gains.get("robot") if isinstance(gains.get("robot"), dict) else {}
        links = robot.get("links")
        lengths = None
        if isinstance(links, list) and all(isinstance(lk, dict) and "length" in lk for lk in links):
            lengths = [_num(lk["length"]) for lk in links]
        out["gains"] = {
            "coefficients": bool(gains.get("coefficients")),
            "coordinates": gains.get("coordinates") if isinstance(gains.get("coordinates"), str) else None,
            "link_lengths": lengths,
        }
    return out


def summarize(result: dict[str, Any]) -> dict[str, Any]:
    """Summary columns of a result document.

    ``verified`` is :attr:`ResultDocument.verified` (null when the document carries no
    verification, or is not a well-formed result document)."""
    bounds = result.get("bounds") or {}
    out: dict[str, Any] = {
        "dlcc_kg": _num(result.get("dlcc_kg")),
        "open_loop_dlcc_kg": _num(bounds.get("open_loop_dlcc_kg")),
        "verified": _verified(result),
        "solve_seconds": _num(result.get("solve_seconds")),
    }
    if result.get("message"):
        out["message"] = str(result["message"])[:2000]
    return out


def _verified(result: dict[str, Any]) -> bool | None:
    if not isinstance(result.get("verification"), dict):
        return None
    doc = read_summary(result)
    return None if doc is None else doc.verified


def _num(v: Any) -> float | None:
    try:
        return None if v is None else float(v)
    except (TypeError, ValueError):
        return None
