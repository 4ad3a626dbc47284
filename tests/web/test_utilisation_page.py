"""The job page's utilisation table (issue 26, item 5) in a real browser against a live service:
a planar body payload with a flange moment limit, a rated torque and a duty cycle, solved by a
real worker; the table shows every row of the result's ``verification.utilisation`` (quantity,
joint, worst, limit, ratio as %), computed here from the API's result document, and it fits the
page at 1000 and 1400 px (screenshots in ./screenshots/, boxes checked for overlap)."""

from __future__ import annotations

from typing import Any

import httpx
import pytest

from tests.api.harness import AUTH, Service, small_job
from tests.web.conftest import screenshot

pytestmark = pytest.mark.browser

TERMINAL = {"succeeded", "infeasible", "failed", "cancelled"}


def _limited_job() -> dict[str, Any]:
    doc = small_job("body payload with flange and thermal limits")
    doc["verification"] = {"robustness": False}
    doc["payload"] = {"mode": "maximize", "com": [0.1, 0.05], "shape": {"type": "box", "size": [0.2, 0.1, 0.1]}}
    doc["tool_limits"] = {"force": 60.0, "moment": 1.2}
    doc["actuators"][0]["rated_torque"] = 40.0
    doc["actuators"][1]["rated_torque"] = 20.0
    doc["duty_cycle"] = 0.8
    return doc


def _ratio(u: dict[str, Any]) -> str:
    return "–" if u["ratio"] is None else f"{100 * u['ratio']:.1f} %"


def _num(v: float | None, unit: str) -> str:
    return "–" if v is None else f"{v:.4g} {unit}"


def _overlap(a: dict[str, float], b: dict[str, float]) -> bool:
    return not (
        a["x"] + a["width"] <= b["x"] + 0.5
        or b["x"] + b["width"] <= a["x"] + 0.5
        or a["y"] + a["height"] <= b["y"] + 0.5
        or b["y"] + b["height"] <= a["y"] + 0.5
    )


def test_the_job_page_shows_the_utilisation_table(
    browser_page: tuple[Any, Any], api: httpx.Client, service: Service
) -> None:
    page, log = browser_page
    job_id = api.post("/jobs", json=_limited_job(), headers=AUTH).json()["id"]
    job = service.wait_status(api, job_id, TERMINAL, timeout=180.0)
    assert job["status"] == "succeeded", job
    result = api.get(f"/jobs/{job_id}/result").json()
    rows = result["verification"]["utilisation"]
    quantities = [u["quantity"] for u in rows]
    load = ["peak torque", "RMS torque", "flange force", "flange moment"]
    assert [q for q in quantities if q in load] == ["peak torque", "peak torque", "RMS torque", "RMS torque",
                                                    "flange force", "flange moment"]  # fmt: skip
    assert set(quantities) - set(load) <= {"acceleration", "jerk", "torque rate"}  # the motion rows, no limit here
    assert result["verification"]["passed"] is True

    page.goto(f"/jobs/{job_id}")
    page.wait_for_selector("#utilisation table")
    cells = page.eval_on_selector_all(
        "#utilisation tbody tr", "trs => trs.map(tr => [...tr.cells].map(td => td.textContent.trim()))"
    )
    expected = [
        [u["quantity"], "–" if u["joint"] is None else str(u["joint"]), _num(u["worst"], u["unit"]),
         _num(u["limit"], u["unit"]), _ratio(u)]
        for u in rows
    ]  # fmt: skip
    assert cells == expected
    assert page.locator("#utilisation .bad").count() == 0  # every ratio within its limit

    for width in (1000, 1400):
        page.set_viewport_size({"width": width, "height": 900})
        page.wait_for_timeout(150)
        section = page.locator("#utilisation").bounding_box()
        table = page.locator("#utilisation table").bounding_box()
        summary = page.locator("table.summary").bounding_box()
        assert table["x"] >= section["x"] - 0.5 and table["x"] + table["width"] <= section["x"] + section["width"] + 0.5
        assert not _overlap(table, summary)
        fits = page.eval_on_selector("#utilisation .scroll", "el => el.scrollWidth <= el.clientWidth")
        assert fits, width
        heads = page.eval_on_selector_all(
            "#utilisation th", "ths => ths.map(th => {const r = th.getBoundingClientRect(); return [r.x, r.width]})"
        )
        assert all(a + w <= b + 0.5 for (a, w), (b, _) in zip(heads, heads[1:], strict=False))  # no header overlap
    screenshot(page, "job-utilisation", (1000, 1400))
    assert log.errors == []
