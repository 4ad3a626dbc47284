"""Cancelling a job from its page (issue 28, item 14): in development mode, where the JSON API
never accepts the public default token, the page's "Cancel job" form still cancels; outside it
the form needs the token; a finished job answers 409 with the reason on the page."""

from __future__ import annotations

import json
import re
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from app.http.deps import TOKEN_REFUSED
from tests.api.harness import TOKEN, Service, small_job
from tests.api.security_app import app_client, page_csrf, submit_form
from tests.web.conftest import screenshot


def _submit(c, token: str | None) -> str:
    fields = {"mode": "json", "document": json.dumps(small_job("to cancel"))}
    if token:
        fields["token"] = token
    r = submit_form(c, fields)
    assert r.status_code == 303, r.text[:500]
    return r.headers["location"].rsplit("/", 1)[-1]


def _cancel(c, job_id: str, token: str | None = None):
    data = {"csrf": page_csrf(c, f"/jobs/{job_id}")}
    if token is not None:
        data["token"] = token
    return c.post(f"/jobs/{job_id}/cancel", data=data, follow_redirects=False)


def test_development_mode_cancels_from_the_page(tmp_path: Path) -> None:
    with app_client(tmp_path, env="development", api_token="dev-token") as c:
        job_id = _submit(c, token=None)
        page = c.get(f"/jobs/{job_id}").text
        assert 'id="cancel-form"' in page and 'name="token"' not in page  # no token asked in development
        refused = c.post(f"/api/v1/jobs/{job_id}/cancel", headers={"Authorization": "Bearer dev-token"})
        assert refused.status_code == 401  # the JSON API keeps refusing the public token
        r = _cancel(c, job_id)
        assert r.status_code == 303 and r.headers["location"] == f"/jobs/{job_id}"
        assert c.get(f"/api/v1/jobs/{job_id}").json()["status"] == "cancelled"
        after = c.get(f"/jobs/{job_id}").text
        assert re.search(r'id="job-badge"[^>]*>\s*cancelled', after), "the page does not say cancelled"


def test_outside_development_the_form_needs_the_token(tmp_path: Path) -> None:
    with app_client(tmp_path) as c:
        job_id = _submit(c, token=TOKEN)
        assert 'name="token"' in c.get(f"/jobs/{job_id}").text
        wrong = _cancel(c, job_id, token="not-the-token")
        assert wrong.status_code == 422 and TOKEN_REFUSED in wrong.text
        assert c.get(f"/api/v1/jobs/{job_id}").json()["status"] == "queued"
        missing_csrf = c.post(f"/jobs/{job_id}/cancel", data={"token": TOKEN}, follow_redirects=False)
        assert missing_csrf.status_code == 403
        ok = _cancel(c, job_id, token=TOKEN)
        assert ok.status_code == 303
        assert c.get(f"/api/v1/jobs/{job_id}").json()["status"] == "cancelled"


def test_a_finished_job_is_not_cancelled_and_the_page_says_why(tmp_path: Path) -> None:
    with app_client(tmp_path) as c:
        job_id = _submit(c, token=TOKEN)
        store = c.app.state.store
        claim = store.claim(job_id, "test-worker")
        assert claim is not None and store.finish(claim, "failed", error="stopped by the test")
        r = _cancel(c, job_id, token=TOKEN)
        assert r.status_code == 409
        assert "not cancelled: job already failed" in r.text
        assert c.get(f"/api/v1/jobs/{job_id}").json()["status"] == "failed"
        assert c.post("/jobs/nope-404/cancel", data={"csrf": page_csrf(c), "token": TOKEN}).status_code == 404


# ---------------------------------------------------------------------------- in Chromium
@pytest.fixture(scope="module")
def service(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Service]:
    """A development-mode API with the public default token and no worker: jobs stay queued."""
    svc = Service(tmp_path_factory.mktemp("cancel"), env="development", api_token="dev-token")
    svc.start_api()
    yield svc
    svc.stop()


def test_the_cancel_button_cancels_a_queued_job_in_chromium(service: Service, browser_page) -> None:
    page, log = browser_page
    with httpx.Client(base_url=service.base, timeout=30) as c:
        job_id = _submit(c, token=None)
    page.goto(f"/jobs/{job_id}")
    button = page.get_by_role("button", name="Cancel job")
    assert button.is_visible()
    for path in screenshot(page, "job-queued-cancel", widths=(1000, 1400)):
        assert path.stat().st_size > 10_000
    button.click()
    page.wait_for_url(f"**/jobs/{job_id}")
    page.locator("#job-badge", has_text="cancelled").wait_for()
    with httpx.Client(base_url=service.base, timeout=30) as c:
        assert c.get(f"/api/v1/jobs/{job_id}").json()["status"] == "cancelled"
    assert not log.errors, log.errors
