"""The submit form reports every problem of a submission in one answer (in-process app, real
checker processes): unreadable numbers, cleared fields and formula errors together, in guided and
JSON mode, and "Fix N fields" counts the fields named."""

from __future__ import annotations

import json
import re
from pathlib import Path

from app.web import forms
from tests.api.harness import TOKEN, small_job
from tests.api.security_app import app_client, submit_form


def _error(html: str, key: str) -> str:
    m = re.search(rf'id="err-{re.escape(key.replace(".", "-"))}"[^>]*>([^<]*)<', html)
    return m.group(1) if m else ""


def _fix_count(html: str) -> int:
    m = re.search(r"Fix (\d+) fields?:", html)
    assert m, "no error summary"
    return int(m.group(1))


def test_guided_form_names_number_cleared_and_formula_errors_together(tmp_path: Path) -> None:
    values = forms.values_from_document(forms.default_document())
    values.update(
        {
            "trajectory.type": "expression",
            "traj.expression.joints.0": "t^2",
            "traj.expression.joints.1": "1 - t**2",
            "tolerance": "abc",
            "discretization.elements": "",
            "token": TOKEN,
        }
    )
    with app_client(tmp_path) as c:
        r = submit_form(c, values)
    assert r.status_code == 422
    html = r.text
    assert "not a number" in _error(html, "tolerance")
    assert "required" in _error(html, "discretization.elements")
    assert "is not a power operator" in _error(html, "traj.expression.joints.0")
    assert _fix_count(html) == 3


def test_pasted_json_names_schema_and_formula_errors_together(tmp_path: Path) -> None:
    doc = small_job("pasted")
    doc["trajectory"] = {"type": "expression", "joints": ["t^2", "sin(t"], "duration": 1}
    doc["tolerance"] = -1
    with app_client(tmp_path) as c:
        r = submit_form(c, {"mode": "json", "document": json.dumps(doc), "token": TOKEN})
    assert r.status_code == 422
    text = _error(r.text, "document")
    for part in ("tolerance: ", "trajectory.joints.0: ", "trajectory.joints.1: "):
        assert part in text, text
    assert _fix_count(r.text) == 3
