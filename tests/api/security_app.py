"""An in-process application (FastAPI ``TestClient`` on an allowed ``Host``) for the hardening
tests, and the page's CSRF token as a browser would read it."""

from __future__ import annotations

import re
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from fastapi.testclient import TestClient

from app.main import create_app
from app.settings import Settings
from tests.api.harness import CHECK_TIMEOUT_S, TOKEN

CSRF = re.compile(r'name="dlcc-csrf" content="([0-9a-f]+)"')


def settings_for(data_dir: Path, **overrides: Any) -> Settings:
    values: dict[str, Any] = {
        "env": "test",
        "api_token": TOKEN,
        "data_dir": data_dir,
        "max_elements": 500,
        "validation_timeout": CHECK_TIMEOUT_S,
        "validation_workers": 1,
    }
    values.update(overrides)
    return Settings(**values)


@contextmanager
def app_client(data_dir: Path, **overrides: Any) -> Iterator[TestClient]:
    with TestClient(create_app(settings_for(data_dir, **overrides)), base_url="http://localhost") as c:
        yield c


def page_csrf(client: TestClient, path: str = "/", headers: dict[str, str] | None = None) -> str:
    """Load a page (which sets the session cookie) and read its CSRF token."""
    match = CSRF.search(client.get(path, headers=headers).text)
    assert match is not None, "the page carries no CSRF token"
    return match.group(1)


def submit_form(client: TestClient, fields: dict[str, str], *, csrf: str | None = None) -> Any:
    """POST /submit as the page's form does (``csrf`` read from the page unless given)."""
    token = page_csrf(client) if csrf is None else csrf
    return client.post("/submit", data={"csrf": token, **fields}, follow_redirects=False)
