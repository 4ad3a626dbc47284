"""Issue 14: the study page in a real browser against a live service with a real worker: live
progress while the points run (no reload), then the capacity curve of a duration study and the
map over the workspace (arm drawn) of a goal grid, every point linking to its job; screenshots of
both pages are saved under the test's tmp dir."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import httpx
import pytest

from tests.api.harness import Service
from tests.studies.cases import duration_study, goal_grid_study, submit, wait_finished
from tests.web.conftest import ConsoleLog

pytestmark = [pytest.mark.full, pytest.mark.browser, pytest.mark.timeout(1800)]  # make test-all only: studies flows


def _plot_loaded(page: Any) -> list[int]:
    page.wait_for_function("document.getElementById('study-plot').complete", timeout=30_000)
    return page.evaluate("[document.getElementById('study-plot').naturalWidth, "
                         "document.getElementById('study-plot').naturalHeight]")  # fmt: skip


def test_study_pages_show_progress_then_the_curve_and_the_map(
    browser_page: tuple[Any, ConsoleLog], api: httpx.Client, service: Service, tmp_path: Path
) -> None:
    page, log = browser_page
    curve = submit(api, duration_study(num=5))
    grid = submit(api, goal_grid_study(num=3))

    page.goto(f"/studies/{grid['id']}")
    first_done = int(page.inner_text("#s-done"))
    assert page.get_attribute("#study-plot", "data-kind") == "map"
    assert page.locator("#study-table tbody tr").count() == 9
    page.wait_for_function("document.getElementById('s-status').textContent === 'finished'", timeout=900_000)
    assert int(page.inner_text("#s-done")) == 9 > first_done  # updated in place by the page's polling
    assert page.inner_text("#s-badge") == "finished"
    assert page.get_attribute("#study-plot", "src").endswith("done=9")  # redrawn with every point
    assert _plot_loaded(page) == [800, 560]
    finished = api.get(f"/studies/{grid['id']}").json()
    cells = page.locator("#study-table tbody tr td.st").all_inner_texts()
    assert cells == [p["status"] for p in finished["points"]]
    page.screenshot(path=str(tmp_path / "study-map.png"), full_page=True)

    wait_finished(api, curve["id"], timeout=900)
    page.goto(f"/studies/{curve['id']}")
    assert page.get_attribute("#study-plot", "data-kind") == "curve"
    assert _plot_loaded(page) == [800, 480]
    page.screenshot(path=str(tmp_path / "study-curve.png"), full_page=True)
    first = page.locator("#study-table tbody tr a").first
    job_id = curve["points"][0]["job_id"]
    assert first.get_attribute("href") == f"/jobs/{job_id}"
    first.click()
    page.wait_for_url(f"**/jobs/{job_id}")
    assert (tmp_path / "study-map.png").stat().st_size > 20_000 and (tmp_path / "study-curve.png").exists()
    assert not log.errors, log.errors
    print(f"screenshots: {tmp_path}")  # the test's tmp dir, kept by pytest for the last runs
