"""The form's error summary in a real browser (issue 30, item 6): a pasted JSON document with two
bad fields says "Fix 2 fields" and shows two bullets, one per field path with its own reason
(it showed one bullet with both joined by ";"), and no job is stored."""

from __future__ import annotations

import json
from typing import Any

import httpx
import pytest

from tests.api.harness import TOKEN, quick_job
from tests.web.conftest import ConsoleLog, screenshot

pytestmark = pytest.mark.browser


def test_pasted_json_with_two_bad_fields_shows_one_bullet_per_field(
    browser_page: tuple[Any, ConsoleLog], api: httpx.Client
) -> None:
    page, log = browser_page
    before = api.get("/jobs").json()["total"]
    doc = quick_job("two bad fields")
    doc["tolerance"] = -1
    doc["robot"]["links"][0]["mass"] = -2
    page.goto("/")
    page.get_by_label("paste a JSON document").check()
    page.get_by_label("Job document (JSON", exact=False).fill(json.dumps(doc))
    page.get_by_label("API token (DLCC_API_TOKEN)").fill(TOKEN)
    page.get_by_role("button", name="Submit job").click()
    page.wait_for_selector("#error-summary")

    assert "Fix 2 fields:" in page.inner_text("#error-summary strong")
    bullets = page.locator("#error-summary li").all_inner_texts()
    assert len(bullets) == 2, bullets
    by_field = {b.split(": ", 1)[0]: b.split(": ", 1)[1] for b in bullets}
    assert set(by_field) == {"tolerance", "robot.links.0.mass"}, bullets
    assert "greater than 0" in by_field["tolerance"] and "robot" not in by_field["tolerance"], bullets
    assert "greater than or equal to 0" in by_field["robot.links.0.mass"], bullets
    assert ";" not in "".join(bullets), bullets
    for link in page.locator("#error-summary li a").all():
        assert link.get_attribute("href") == "#f-document"  # each bullet leads to the textarea
    screenshot(page, "form-json-errors", (1000, 1400))

    assert api.get("/jobs").json()["total"] == before
    assert [e for e in log.errors if "status of 422" not in e] == []
