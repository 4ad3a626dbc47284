"""Issue 26, item 6: the load diagram of ``examples/ur5-gripper-box.json`` (the box's centre of mass
swept over six offsets along the flange axis) runs as one study on a live service with real
workers, and its page in a real browser shows the curve, each offset's capacity as the API
reports it, whether it verified and what binds, at 1000 and 1400 px without sideways scroll.

The example runs at 12 elements here (30 as shipped) to keep the full suite short; the README's
figures are the shipped example's (``dlcc load-diagram examples/ur5-gripper-box.json ...``)."""

from __future__ import annotations

import json
from typing import Any

import httpx
import pytest

from app.services import studies
from tests.api.harness import REPO
from tests.studies.cases import submit, wait_finished
from tests.web.conftest import ConsoleLog, screenshot

pytestmark = [pytest.mark.full, pytest.mark.browser, pytest.mark.timeout(1800)]

OFFSETS = [0.0, 0.05, 0.1, 0.15, 0.2, 0.25]  # m, payload.com.2: along the flange (tool z) axis


def ur5_box_diagram() -> dict[str, Any]:
    base = json.loads((REPO / "examples" / "ur5-gripper-box.json").read_text())
    base["discretization"]["elements"] = 12
    base["verification"] = {"robustness": False}
    request = studies.load_diagram(base, {"values": OFFSETS}, None)
    return request.model_dump(mode="json", exclude_unset=True)


def test_the_ur5_box_load_diagram_page(browser_page: tuple[Any, ConsoleLog], api: httpx.Client) -> None:
    page, log = browser_page
    body = ur5_box_diagram()
    assert [a["path"] for a in body["axes"]] == ["payload.com.2"]
    study = submit(api, body)
    finished = wait_finished(api, study["id"], timeout=1500)
    assert finished["status"] == "finished" and finished["total"] == 6
    table = api.get(f"/studies/{study['id']}/table").json()["points"]
    assert [p["status"] for p in table] == ["succeeded"] * 6, table
    for p in table:  # every offset verified as deployed, at >= 0.95 of its own open-loop bound
        job = api.get(f"/jobs/{p['job_id']}/result").json()
        assert job["verification"]["passed"] is True and job["verification"]["rate_hz"] == 1000.0
        assert job["dlcc_kg"] >= 0.95 * job["bounds"]["open_loop_dlcc_kg"]
        assert p["dlcc_kg"] == pytest.approx(job["dlcc_kg"], rel=1e-12) and p["binding"], p

    page.goto(f"/studies/{study['id']}")
    assert page.get_attribute("#study-plot", "data-kind") == "curve"
    page.wait_for_function("document.getElementById('study-plot').complete", timeout=30_000)
    assert page.evaluate("document.getElementById('study-plot').naturalWidth") >= 800
    assert "Load diagram: capacity vs payload centre of mass along tool z (m)" in page.inner_text("main")
    rows = page.locator("#study-table tbody tr")
    assert rows.count() == 6
    for k, p in enumerate(table):
        text = rows.nth(k).inner_text()
        assert f"{p['dlcc_kg']:.4g} kg" in text, (text, p["dlcc_kg"])  # the page's 4 significant digits
        assert p["binding"][0] in text, (text, p["binding"])
    for width in (1000, 1400):
        page.set_viewport_size({"width": width, "height": 900})
        assert page.evaluate("document.documentElement.scrollWidth - window.innerWidth") <= 0, width
    screenshot(page, "study-ur5-load-diagram", (1000, 1400))
    assert log.errors == [], log.errors
