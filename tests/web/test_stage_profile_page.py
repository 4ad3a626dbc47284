"""The job page's stage table shows where each IPOPT stage spent its seconds (issue 27, item 5):
the shares in the NLP functions and in the KKT solves, read from the stored result, and an en
dash for a result stored before the profile existed. In chromium at 1000 and 1400 px, the
table opened, nothing wider than the window.

The results are solver outputs stored in the service's database before it starts: the golden
seed document (``tests/golden``, with its stages' profile) and the continuous-hold seed fixture
and the 6-joint UR5 fixture of ``tests/web/fixtures`` (both stored before the profile)."""

from __future__ import annotations

import json
from collections.abc import Iterator
from typing import Any

import pytest

from tests.api.harness import REPO, Service, stored_results_service
from tests.web.conftest import SCREENSHOTS, ConsoleLog

pytestmark = pytest.mark.browser

FIXTURES = REPO / "tests" / "web" / "fixtures"
STORED = {
    "profiled": (REPO / "examples" / "seed-harmonic.json", REPO / "tests" / "golden" / "seed-harmonic.result.json"),
    "older": (FIXTURES / "seed-harmonic-continuous.job.json", FIXTURES / "seed-harmonic-continuous.result.json"),
    "ur5": (FIXTURES / "ur5-harmonic.job.json", FIXTURES / "ur5-harmonic.result.json"),  # 6 joints, also older
}


@pytest.fixture(scope="module")
def service(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Service]:
    """An API (no worker) whose database holds the two solved jobs."""
    jobs = {key: (json.loads(job.read_text()), json.loads(result.read_text())) for key, (job, result) in STORED.items()}
    svc = stored_results_service(tmp_path_factory.mktemp("profile"), jobs, max_elements=500)
    yield svc
    svc.stop()


def _stage_rows(page: Any, job_id: str, name: str) -> tuple[list[str], list[list[str]]]:
    """The opened stage table's header and cells; at 1000 and 1400 px nothing is wider than the
    window, and the table is shot at each width (``screenshots/job-stage-profile-NAME-WIDTH.png``)."""
    page.goto(f"/jobs/{job_id}")
    page.click("summary:has-text('Solver stages')")
    table = page.locator("details table").first
    head = [t.strip() for t in table.locator("thead th").all_inner_texts()]
    rows = [[c.strip() for c in r.locator("td").all_inner_texts()] for r in table.locator("tbody tr").all()]
    SCREENSHOTS.mkdir(exist_ok=True)
    for width in (1000, 1400):
        page.set_viewport_size({"width": width, "height": 900})
        assert page.evaluate("document.documentElement.scrollWidth - window.innerWidth") <= 0, width
        section = page.locator("details:has(summary:has-text('Solver stages'))")
        section.screenshot(path=str(SCREENSHOTS / f"job-stage-profile-{name}-{width}.png"))  # the table, not the page
    return head, rows


def test_the_stage_table_shows_each_stage_s_function_and_kkt_shares(
    browser_page: tuple[Any, ConsoleLog], service: Service
) -> None:
    page, log = browser_page
    head, rows = _stage_rows(page, service.ids["profiled"], "seed")  # type: ignore[attr-defined]
    functions, kkt = head.index("Functions"), head.index("KKT solves")
    stages = json.loads(STORED["profiled"][1].read_text())["stages"]
    assert len(rows) == len(stages)
    for row, s in zip(rows, stages, strict=True):
        assert row[0] == s["stage"]
        assert row[functions] == f"{100 * s['function_seconds'] / s['seconds']:.0f} %"
        assert row[kkt] == f"{100 * s['kkt_seconds'] / s['seconds']:.0f} %"
        assert 50 <= int(row[kkt].split()[0]) <= 95  # the seed's stages are KKT-bound
    assert log.errors == []


@pytest.mark.parametrize("key", ["older", "ur5"])
def test_a_result_stored_before_the_profile_shows_dashes(
    browser_page: tuple[Any, ConsoleLog], service: Service, key: str
) -> None:
    page, _ = browser_page
    head, rows = _stage_rows(page, service.ids[key], key)  # type: ignore[attr-defined]
    result = json.loads(STORED[key][1].read_text())
    assert all("kkt_seconds" not in s for s in result["stages"])
    assert rows and all(row[head.index("KKT solves")] == "–" == row[head.index("Functions")] for row in rows)
    assert [row[head.index("Iterations")] for row in rows] == [str(s["iterations"]) for s in result["stages"]]
