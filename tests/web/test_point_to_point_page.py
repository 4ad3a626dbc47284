"""A verified point-to-point job in a real browser: its tracking-error plot shows the error the
verification measures (from the optimised reference q_ref, the tolerance checked at the goal),
not ``q - q_d`` against the initial-guess path (which read 1.16 rad and "the error leaves the
band" on a job verified at 4e-6 rad); the compare page likewise."""

from __future__ import annotations

import math
import re
from typing import Any

import httpx
import numpy as np
import pytest

from tests.api.harness import Service, small_job
from tests.web.conftest import ConsoleLog, screenshot

pytestmark = pytest.mark.browser

GOAL = (0.0, 1.6)  # tool position (m) of the seed arm (two 1 m links), elbow positive


def _goal_angles() -> np.ndarray:
    """Closed-form inverse kinematics of the planar 2R arm with unit links (rad)."""
    x, y = GOAL
    q2 = math.acos((x * x + y * y - 2.0) / 2.0)
    q1 = math.atan2(y, x) - math.atan2(math.sin(q2), 1.0 + math.cos(q2))
    return np.array([q1, q2])


def _svg_texts(svg: str) -> list[str]:
    """The text items of a matplotlib SVG (kept as comments when glyphs are paths)."""
    return re.findall(r"<!-- (.*?) -->", svg) + re.findall(r"<text[^>]*>([^<]*)</text>", svg)


@pytest.fixture(scope="module")
def p2p_job(service: Service) -> dict[str, Any]:
    doc = small_job("browser: point-to-point")
    doc["trajectory"] = {"type": "point-to-point", "start": [1.1, 0.0], "goal": list(GOAL), "duration": 1.0}
    doc["final_state"] = "desired"
    doc["discretization"] = {"elements": 15, "degree": 3}
    doc["verification"] = {"robustness": False}
    with service.client() as c:
        job = service.submit(c, doc)
        job = service.wait_status(c, job["id"], {"succeeded", "infeasible", "failed"}, timeout=180)
        return c.get(f"/jobs/{job['id']}/result").json() | {"id": job["id"]}


def test_a_verified_point_to_point_page_plots_the_error_the_verification_measures(
    browser_page: tuple[Any, ConsoleLog], api: httpx.Client, p2p_job: dict[str, Any]
) -> None:
    page, log = browser_page
    result = p2p_job
    assert result["status"] == "succeeded" and result["verification"]["passed"], result["verification"]
    tol = result["verification"]["tolerance"]
    q = np.asarray(result["series"]["q"])
    final = np.abs(q[-1] - _goal_angles())  # the final-point error, against the independent IK
    assert final.max() < tol
    q_d = np.asarray(result["series"]["q_d"])
    assert np.abs(q - q_d).max() > 10 * tol  # the initial guess is far from the motion: q - q_d is not the error

    page.goto(f"/jobs/{result['id']}")
    page.wait_for_selector("#verdict")
    page.wait_for_function("Array.from(document.querySelectorAll('#plots img')).every(i => i.complete)")
    assert page.locator("#plot-error img").count() == 1
    assert page.evaluate("document.querySelector('#plot-error img').naturalWidth") > 0
    assert "leaves the band" not in page.inner_text("body")
    screenshot(page, "job-point-to-point", (1000, 1400))

    texts = _svg_texts(api.get(f"/jobs/{result['id']}/plots/error.svg").text)
    joined = " | ".join(texts)
    assert "leaves the band" not in joined and "q - q_d" not in joined, joined
    assert "joint 1: q - q_ref" in texts and "joint 2: q - q_ref" in texts, joined
    shown = re.search(r"final-point error ([0-9.e+-]+) rad \(joint (\d)\)", joined)
    assert shown, joined
    # the plot measures from the gain table's x_ref(t_f), stored in float32: one float32 step of an
    # angle below 4 rad is 4.8e-7
    assert float(shown.group(1)) == pytest.approx(final.max(), rel=2e-3, abs=5e-7)
    assert int(shown.group(2)) == int(np.argmax(final)) + 1
    assert f"±{tol:g} rad at t_f" in joined
    assert log.errors == []


def test_the_compare_page_plots_the_point_to_point_error_from_its_reference(
    browser_page: tuple[Any, ConsoleLog], api: httpx.Client, p2p_job: dict[str, Any], service: Service
) -> None:
    page, log = browser_page
    page.goto(f"/compare?ids={p2p_job['id']}")
    page.wait_for_selector("#overlay-error img")
    src = page.get_attribute("#overlay-error img", "src") or ""
    assert "/plots/error.png" in src, src
    assert page.evaluate("document.querySelector('#overlay-error img').naturalWidth") > 0
    screenshot(page, "compare-point-to-point", (1000, 1400))
    svg = httpx.get(service.base + src.replace("error.png", "error.svg"), timeout=30).text
    joined = " | ".join(_svg_texts(svg))
    assert "point-to-point: q - q_ref, ±ε at t_f" in joined and "q - q_d" not in joined, joined
    assert "leaves the band" not in page.inner_text("body")
    assert log.errors == []
