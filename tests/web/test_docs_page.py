"""The API docs page in a real browser: the Swagger UI it serves reads the OpenAPI 3.1 document
(version 4.15 refused it: "does not specify a valid version field") and lists every operation the
document declares, with no request leaving this service."""

from __future__ import annotations

from typing import Any

import httpx
import pytest

from tests.api.harness import Service
from tests.web.conftest import ConsoleLog, screenshot

pytestmark = pytest.mark.browser


def test_the_docs_page_lists_every_operation_of_the_openapi_document(
    browser_page: tuple[Any, ConsoleLog], api: httpx.Client, service: Service
) -> None:
    page, log = browser_page
    spec = api.get("/openapi.json").json()
    assert spec["openapi"].startswith("3.1")
    expected = {
        (method.upper(), path)
        for path, item in spec["paths"].items()
        for method in item
        if method in {"get", "post", "put", "patch", "delete"}
    }
    assert ("POST", "/api/v1/jobs") in expected and len(expected) > 20

    foreign: list[str] = []
    page.on("request", lambda r: None if r.url.startswith(service.base) else foreign.append(r.url))
    page.goto("/api/v1/docs")
    page.wait_for_selector(".opblock-summary", timeout=30_000)
    text = page.inner_text("#swagger-ui")
    assert "does not specify a valid version field" not in text and "Unable to render" not in text
    rows = page.eval_on_selector_all(
        ".opblock-summary",
        "els => els.map(e => [e.querySelector('.opblock-summary-method').textContent.trim(),"
        " e.querySelector('.opblock-summary-path').getAttribute('data-path')])",
    )
    shown = {(m, p) for m, p in rows}
    assert shown == expected, (expected - shown, shown - expected)
    assert page.get_by_text("/api/v1/jobs", exact=True).first.is_visible()
    assert foreign == [], foreign
    assert log.errors == [], log.errors
    screenshot(page, "docs", (1000, 1400))
