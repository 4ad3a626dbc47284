"""Job pages of a 2-, 6- and 7-joint arm in a real browser (issue 30, item 3): every plot laid out
for the joint count, read as chromium draws it. In each plot's SVG no two texts overlap and no
legend covers a text outside it (bounding boxes as chromium lays them out), every axes draws data,
and the per-joint plots are small multiples in rows with one legend for the figure. Without
perturbed-plant runs the page says so in words instead of an empty robustness chart; the tool
path of a spatial arm names the job's gravity (-z), not the planar -y.

The results are solver outputs stored in the service's database before it starts:
``tests/web/fixtures/seed-harmonic-continuous`` (2 joints) and the UR5 / panda documents of
``tools/make_arm_page_fixtures.py`` (6 and 7 joints)."""

from __future__ import annotations

import json
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from tests.api.harness import Service, stored_results_service
from tests.web.conftest import ConsoleLog, screenshot
from tests.web.svg_layout import LAYOUT_JS

pytestmark = [pytest.mark.browser, pytest.mark.full]  # about 2 min: 21 plots rendered and laid out

DATA = Path(__file__).parent / "fixtures"
ARMS = {2: "seed-harmonic-continuous", 6: "ur5-harmonic", 7: "panda-harmonic"}



def _fixture(name: str) -> dict[str, Any]:
    return json.loads((DATA / name).read_text())


@pytest.fixture(scope="module")
def service(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Service]:
    """An API (no worker) whose database holds the three solved jobs."""
    jobs = {joints: (_fixture(f"{stem}.job.json"), _fixture(f"{stem}.result.json")) for joints, stem in ARMS.items()}
    svc = stored_results_service(tmp_path_factory.mktemp("arms"), jobs, max_elements=500)
    yield svc
    svc.stop()


@pytest.mark.parametrize("joints", sorted(ARMS))
def test_job_page_plots_are_laid_out_for_the_joint_count(
    browser_page: tuple[Any, ConsoleLog], service: Service, joints: int
) -> None:
    page, log = browser_page
    job_id = service.ids[joints]  # type: ignore[attr-defined]
    result = json.loads((DATA / f"{ARMS[joints]}.result.json").read_text())
    assert len(result["verification"]["tracking_error_per_joint"]) == joints
    page.goto(f"/jobs/{job_id}")
    page.wait_for_selector("#plots")
    names = page.eval_on_selector_all("#plots figure.plot", "fs => fs.map(f => f.id.slice(5))")
    assert {"angles", "velocities", "error", "torques", "coefficients"} <= set(names), names
    assert not result["verification"]["robustness"]
    assert "robustness" not in names and page.locator("#no-robustness").is_visible()
    assert "perturbed-plant runs were not requested" in page.inner_text("#no-robustness")
    for width in (1000, 1400):
        page.set_viewport_size({"width": width, "height": 900})
        page.wait_for_function("Array.from(document.querySelectorAll('#plots img')).every(i => i.complete)")
        broken = "Array.from(document.querySelectorAll('#plots img')).filter(i => !(i.naturalWidth > 0)).length"
        assert page.evaluate(broken) == 0, width
        assert page.evaluate("document.documentElement.scrollWidth - window.innerWidth") <= 0, width
    screenshot(page, f"job-{joints}-joints", (1000, 1400))
    assert log.errors == []  # (the plots opened alone below make chromium ask for a favicon: not counted)

    for name in names:
        page.goto(f"/api/v1/jobs/{job_id}/plots/{name}.svg")
        layout = page.evaluate(LAYOUT_JS)
        assert layout["overlaps"] == [], (name, layout["overlaps"])
        assert layout["empty"] == [], (name, layout["empty"])
        if name in ("angles", "velocities", "torques"):
            assert layout["axes"] == joints, (name, layout)  # one panel per joint, no spare cell left
            assert layout["legends"] == (joints if joints <= 3 else 1), (name, layout)
    svg = page.goto(f"/api/v1/jobs/{job_id}/plots/path.svg").text()
    texts = " | ".join(re.findall(r"<!-- (.*?) -->", svg))
    if joints > 2:
        assert "gravity along -z" in texts and "along -y" not in texts, texts
    else:
        assert "gravity along -y" in texts, texts
