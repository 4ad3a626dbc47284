"""The robust report typed: every shape the pipeline writes (bound only; a robust design that
verified; one that did not, with its attempts) reads into :class:`RobustReport` and writes back
as the same JSON, field by field: a bound-only report gains no null design fields. The figures
are a real robust job's (``tests/web/fixtures/seed-harmonic-robust``), put together by the
report's own :func:`robust_summary`."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from app.schemas import RobustReport
from app.solver import report

FIXTURE = Path(__file__).resolve().parents[1] / "web" / "fixtures" / "seed-harmonic-robust.result.json"


@pytest.fixture(scope="module")
def stored() -> dict[str, Any]:
    return json.loads(FIXTURE.read_text())


def _through_json(doc: dict[str, Any]) -> dict[str, Any]:
    return json.loads(json.dumps(doc))


def _base(stored: dict[str, Any]) -> dict[str, Any]:
    robust = stored["robust"]
    return {"uncertainty": robust["uncertainty"], "corner_bounds": robust["corner_bounds"], "scenarios": []}


def test_a_bound_only_report_stays_without_design_fields(stored: dict[str, Any]) -> None:
    plain = _base(stored)
    typed = RobustReport.model_validate(plain)
    assert typed.model_dump(mode="json") == plain
    assert typed.uncertainty.payload == stored["robust"]["uncertainty"]["payload"] > 0
    assert typed.corner_bounds[0].open_loop_dlcc_kg == stored["robust"]["corner_bounds"][0]["open_loop_dlcc_kg"]


@pytest.mark.parametrize("outcome", ["verified", "failed", "no attempt"])
def test_a_design_report_round_trips_field_by_field(stored: dict[str, Any], outcome: str) -> None:
    scenarios = stored["robust"]["scenarios"]
    checks = None
    if outcome != "no attempt":
        checks = {
            "scenarios": scenarios,
            "passed": outcome == "verified",
            "worst_max_tracking_error": max(s["max_tracking_error"] for s in scenarios),
            "worst_max_torque_violation": max(s["max_torque_violation"] for s in scenarios),
            "worst_max_spectral_radius": None,
        }
    records = None if outcome == "verified" else report.attempts(stored["attempts"])
    plain = _base(stored)
    plain.update(report.robust_summary(checks, np.array([0.5, 0.25]), records))
    plain = _through_json(plain)
    typed = RobustReport.model_validate(plain)
    assert typed.model_dump(mode="json") == plain
    assert typed.torque_sensitivity == [0.5, 0.25] and typed.passed is (outcome == "verified")
    assert len(typed.scenarios) == (0 if checks is None else len(scenarios))
    if checks is not None:
        assert typed.worst_tracking_error == checks["worst_max_tracking_error"]
        assert [s.max_tracking_error for s in typed.scenarios] == [s["max_tracking_error"] for s in scenarios]
    assert (typed.attempts is None) is (records is None)
