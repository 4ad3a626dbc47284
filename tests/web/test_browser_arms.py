"""A library robot through the pages in a real browser: pick the Unitree Z1 in the guided form, a
tool-space move (x, y, z), submit, and see the arm drawn in 3-D on the job page."""

from __future__ import annotations

import time
from typing import Any

import httpx
import pytest

from app.solver.errors import SpecError
from tests.api.harness import TOKEN
from tests.web.conftest import ConsoleLog, screenshot

pytestmark = pytest.mark.browser

try:
    from app.solver.robots.library import robots_dir

    robots_dir()
except SpecError:  # pragma: no cover - the extra is part of dev
    pytest.skip("example-robot-data (dlcc[robots]) is not installed", allow_module_level=True)


@pytest.mark.full  # make test-all only: a library arm solved and drawn
def test_library_robot_form_and_3d_drawing(browser_page: tuple[Any, ConsoleLog], api: httpx.Client) -> None:
    page, log = browser_page
    page.goto("/")
    assert not page.get_by_label("Start z (m)").is_visible()
    page.get_by_label("Robot", exact=True).select_option("library:z1")
    page.get_by_label("Trajectory type").select_option("point-to-point")
    assert page.get_by_label("Start z (m)").is_visible() and not page.get_by_label("Elbow", exact=True).is_visible()
    page.get_by_label("Number of links").wait_for(state="hidden")
    page.get_by_label("Job name").fill("browser: z1 tool-space move")
    for label, value in (("Start x (m)", "0.3"), ("Start y (m)", "0"), ("Start z (m)", "0.3")):
        page.get_by_label(label).fill(value)
    for label, value in (("Goal x (m)", "0.3"), ("Goal y (m)", "0.2"), ("Goal z (m)", "0.35")):
        page.get_by_label(label).fill(value)
    page.get_by_label("Duration (s)").fill("1")
    page.get_by_label("Tracking tolerance ε (rad)").fill("0.05")
    page.get_by_label("Final state").select_option("")
    page.get_by_label("Controller").select_option("open-loop")
    page.get_by_label("Finite elements N").fill("8")
    page.get_by_label("Also simulate perturbed plants (robustness)").uncheck()
    page.get_by_label("API token (DLCC_API_TOKEN)").fill(TOKEN)
    screenshot(page, "form-library", (1280,))
    page.get_by_role("button", name="Submit job").click()
    page.wait_for_url("**/jobs/*")
    job_id = page.url.rsplit("/", 1)[1]
    deadline = time.monotonic() + 240
    while api.get(f"/jobs/{job_id}").json()["status"] not in ("succeeded", "failed", "infeasible"):
        assert time.monotonic() < deadline, "the z1 job did not finish"
        time.sleep(0.3)
    assert api.get(f"/jobs/{job_id}").json()["status"] == "succeeded"
    page.goto(f"/jobs/{job_id}")
    img = page.locator("#plot-spatial img")
    img.scroll_into_view_if_needed()
    page.wait_for_function("document.querySelector('#plot-spatial img').complete")
    assert img.evaluate("i => i.naturalWidth") > 1000
    assert "Arm in 3-D" in (page.text_content("#plot-spatial figcaption") or "")
    screenshot(page, "job-library-spatial", (1280,))
    assert log.errors == []
