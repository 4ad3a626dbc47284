"""The studies list (``/studies``, issue 30 item 4) in a real browser against a live service with a
real worker: reached from the navigation of every page, one row per study (newest first) with its
status and progress as the API reports them, each linking to its study page; no sideways scroll
at common widths."""

from __future__ import annotations

import time
from typing import Any

import httpx
import pytest

from tests.api.harness import AUTH, quick_job
from tests.web.conftest import ConsoleLog, screenshot

pytestmark = pytest.mark.browser


def _study(api: httpx.Client, name: str, values: list[float]) -> dict[str, Any]:
    body = {"name": name, "base": quick_job(), "axes": [{"path": "tolerance", "values": values}]}
    r = api.post("/studies", json=body, headers=AUTH)
    assert r.status_code == 201, r.text
    return r.json()


def test_the_studies_page_lists_every_study_from_the_navigation(
    browser_page: tuple[Any, ConsoleLog], api: httpx.Client
) -> None:
    page, log = browser_page
    finished = _study(api, "tolerance sweep of the seed arm, open loop, two values", [0.1, 0.2])
    deadline = time.monotonic() + 120
    while api.get(f"/studies/{finished['id']}").json()["status"] != "finished":
        assert time.monotonic() < deadline
        time.sleep(0.2)
    cancelled = _study(api, "cancelled straight away", [0.05, 0.1, 0.15])
    assert api.post(f"/studies/{cancelled['id']}/cancel", headers=AUTH).status_code == 202
    while (c := api.get(f"/studies/{cancelled['id']}").json())["done"] < c["total"]:  # a running point stops
        assert time.monotonic() < deadline
        time.sleep(0.2)
    listed = api.get("/studies").json()["items"]

    page.goto("/")
    page.get_by_role("navigation", name="main").get_by_role("link", name="Studies").click()
    page.wait_for_url("**/studies")
    rows = page.locator("#studies-table tbody tr")
    assert rows.count() == len(listed) == 2
    assert page.eval_on_selector_all("#studies-table tbody tr", "rs => rs.map(r => r.dataset.studyId)") == [
        s["id"] for s in listed
    ]  # newest first, as the API lists them
    for s in listed:
        row = page.locator(f"tr[data-study-id='{s['id']}']")
        cells = row.locator("td").all_inner_texts()
        assert cells[0] == s["name"] and cells[1] == s["status"], cells
        assert cells[2] == f"{s['done']} / {s['total']}" and cells[3] == "tolerance", cells
        outcomes = [
            f"{s['counts'][k]} {k}" for k in ("succeeded", "infeasible", "failed", "cancelled") if s["counts"][k]
        ]
        assert cells[4] == " · ".join(outcomes), cells
    assert page.locator(f"tr[data-study-id='{finished['id']}'] td").nth(1).inner_text() == "finished"
    assert page.locator(f"tr[data-study-id='{cancelled['id']}'] td").nth(1).inner_text() == "cancelled"
    assert "2 studies" in page.inner_text("main")

    for width in (1000, 1400):
        page.set_viewport_size({"width": width, "height": 900})
        overflow = page.evaluate("document.documentElement.scrollWidth - window.innerWidth")
        assert overflow <= 0, (width, overflow)
    screenshot(page, "studies", (1000, 1400))

    page.click(f"tr[data-study-id='{finished['id']}'] a")
    page.wait_for_url(f"**/studies/{finished['id']}")
    assert page.locator("#study-table tbody tr").count() == 2
    assert log.errors == [], log.errors
