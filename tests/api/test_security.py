"""Who may drive the service (issue 13, items 1, 3, 4, 16, 17, 20, 21): every attack is sent to an
in-process application and must be refused with the documented status, before any work."""

from __future__ import annotations

import json
import os
import secrets
import subprocess
import sys
import time
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from app.main import create_app
from app.settings import DEFAULT_API_TOKEN, Settings, token_strength_problem
from bench._attack_docs import slow_document
from tests.api.harness import AUTH, REPO, TOKEN, quick_job
from tests.api.security_app import app_client, page_csrf, settings_for, submit_form


# ---------------------------------------------------------------------------- item 1
def test_submit_without_token_is_answered_before_the_document_is_checked(tmp_path: Path) -> None:
    """A 12-joint arm with 200 tool-space waypoints takes seconds to check (numerical IK);
    without the token the form is refused in well under that, and names only the token."""
    slow = json.dumps(slow_document(waypoints=200))
    with app_client(tmp_path, max_ik_work=100_000_000) as c:  # above the default IK cap: slow to check
        csrf = page_csrf(c)
        t0 = time.perf_counter()
        r = submit_form(c, {"mode": "json", "document": slow, "token": "wrong"}, csrf=csrf)
        refused_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        checked = submit_form(c, {"mode": "json", "document": slow, "token": TOKEN}, csrf=csrf)
        checked_s = time.perf_counter() - t0
    assert r.status_code == 422 and 'id="err-token"' in r.text
    assert 'id="err-document"' not in r.text
    assert checked.status_code == 303  # the same document with the token: checked and queued
    assert refused_s < 0.5 and checked_s > 4 * refused_s, (refused_s, checked_s)


# ---------------------------------------------------------------------------- item 3
def test_a_foreign_host_header_is_refused_before_routing(tmp_path: Path) -> None:
    with app_client(tmp_path) as c:
        assert c.get("/health").status_code == 200
        for host in ("evil.example", "evil.example:8000", "127.0.0.1.evil.example", ""):
            r = c.get("/health", headers={"host": host})
            assert r.status_code == 400 and "DLCC_ALLOWED_HOSTS" in r.json()["detail"], host
            assert c.post("/api/v1/jobs", json=quick_job(), headers={**AUTH, "host": host}).status_code == 400
        for host in ("localhost:8000", "127.0.0.1:1", "[::1]:8000"):
            assert c.get("/health", headers={"host": host}).status_code == 200, host
    with app_client(tmp_path, allowed_hosts="dlcc.example.org") as c:
        assert c.get("/health", headers={"host": "dlcc.example.org"}).status_code == 200
        assert c.get("/health").status_code == 400  # localhost is no longer listed


def test_page_forms_need_the_sessions_csrf_token(tmp_path: Path) -> None:
    """A rebinding page that posts the form (same Host, no Origin) lacks the session's token."""
    doc = json.dumps(quick_job("csrf"))
    with app_client(tmp_path, env="development", api_token=DEFAULT_API_TOKEN) as c:
        assert c.post("/submit", data={"mode": "json", "document": doc}).status_code == 403
        other = TestClient(c.app, base_url="http://localhost")
        foreign = page_csrf(other)  # a valid token of another session
        assert submit_form(c, {"mode": "json", "document": doc}, csrf=foreign).status_code == 403
        cross = c.post(
            "/submit", data={"csrf": page_csrf(c), "mode": "json", "document": doc}, headers={"origin": "http://evil"}
        )
        assert cross.status_code == 403
        ok = submit_form(c, {"mode": "json", "document": doc})
        assert ok.status_code == 303 and ok.headers["location"].startswith("/jobs/")
        assert c.get("/api/v1/jobs").json()["total"] == 1
        cookie = c.cookies.get("dlcc_session")
        assert cookie and len(cookie) >= 40


def test_the_page_scripts_need_the_csrf_header(tmp_path: Path) -> None:
    with app_client(tmp_path, env="development", api_token=DEFAULT_API_TOKEN) as c:
        job = "00000000-0000-0000-0000-000000000000"
        page = {"X-DLCC-Page": "1"}
        assert c.get(f"/jobs/{job}/deploy/ports", headers=page).status_code == 403
        csrf = page_csrf(c)
        assert c.get(f"/jobs/{job}/deploy/ports", headers={**page, "X-DLCC-CSRF": csrf}).status_code == 200
        assert c.get(f"/jobs/{job}/deploy/ports", headers={**page, "X-DLCC-CSRF": "0" * 64}).status_code == 403


def test_development_mode_serves_loopback_only(tmp_path: Path) -> None:
    settings = settings_for(tmp_path, env="development", api_token=DEFAULT_API_TOKEN)
    for host in ("127.0.0.1", "localhost", "::1"):
        settings.check_bind(host)
    for host in ("0.0.0.0", "192.168.1.7", "::"):
        with pytest.raises(RuntimeError, match="loopback"):
            settings.check_bind(host)
    settings_for(tmp_path).check_bind("0.0.0.0")  # production-like modes may bind anywhere
    # a development server reached on a non-loopback listening address answers nothing
    anywhere = create_app(settings_for(tmp_path, env="development", allowed_hosts="*"))
    with TestClient(anywhere, base_url="http://10.1.2.3") as c:
        r = c.get("/health")
    assert r.status_code == 403 and "loopback" in r.json()["detail"]


def test_the_json_api_never_accepts_the_public_default_token(tmp_path: Path) -> None:
    with app_client(tmp_path, env="development", api_token=DEFAULT_API_TOKEN) as c:
        r = c.post("/api/v1/jobs", json=quick_job(), headers={"Authorization": f"Bearer {DEFAULT_API_TOKEN}"})
        assert r.status_code == 401 and "DLCC_API_TOKEN" in r.json()["detail"]
        default = {"Authorization": f"Bearer {DEFAULT_API_TOKEN}"}
        assert c.get("/api/v1/gateway/ports", headers=default).status_code == 401


# ---------------------------------------------------------------------------- item 4
def test_protected_reads_leak_nothing_through_the_form_or_metrics(tmp_path: Path) -> None:
    with app_client(tmp_path, protect_reads=True) as c:
        job = c.post("/api/v1/jobs", json=quick_job("a secret job name"), headers=AUTH).json()
        csrf = page_csrf(c, "/", AUTH)  # the page itself is readable with the token only
        r = submit_form(c, {"mode": "json", "document": "{}", "token": "wrong"}, csrf=csrf)
        assert r.status_code == 422 and "a secret job name" not in r.text and job["id"] not in r.text
        assert c.get("/api/v1/metrics").status_code == 401
        assert "dlcc_jobs" in c.get("/api/v1/metrics", headers=AUTH).text
        assert c.get("/").status_code == 401


# ---------------------------------------------------------------------------- item 16
def test_weak_tokens_stop_start_up(tmp_path: Path) -> None:
    for weak in ("x", "s3cret-token", "test-token-0123456789", "a" * 64, "0123456789abcdef" * 3):
        assert token_strength_problem(weak), weak
        with pytest.raises(RuntimeError, match="too weak"):
            create_app(settings_for(tmp_path, env="production", api_token=weak))
    for strong in (secrets.token_urlsafe(32), secrets.token_hex(32), TOKEN):
        assert token_strength_problem(strong) == "", strong
    create_app(settings_for(tmp_path, env="production", api_token=secrets.token_urlsafe(32)))


def test_patterned_tokens_of_full_length_stop_start_up(tmp_path: Path) -> None:
    """Issue 28, item 16: 43 characters of a repeated pattern, or of an alphabet run, carry the
    bits of the pattern only; refused by name. Tokens made as the README says always pass."""
    repeated = ("abcdefghij" * 5)[:43]
    run = "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQ"
    assert "repeated" in token_strength_problem(repeated)
    assert "next or previous character" in token_strength_problem(run)
    for weak in (repeated, run, "Zq3-" * 11):
        with pytest.raises(RuntimeError, match="too weak"):
            create_app(settings_for(tmp_path, env="production", api_token=weak))
    assert all(token_strength_problem(secrets.token_urlsafe(32)) == "" for _ in range(2000))
    assert all(token_strength_problem(secrets.token_hex(32)) == "" for _ in range(2000))


def test_repeated_wrong_tokens_are_answered_429(tmp_path: Path) -> None:
    with app_client(tmp_path, auth_failures_per_minute=5) as c:
        codes = [
            c.post("/api/v1/jobs", json=quick_job(), headers={"Authorization": f"Bearer guess{i}"}).status_code
            for i in range(8)
        ]
        assert codes == [401] * 5 + [429] * 3
        r = c.post("/api/v1/jobs", json={"bad": 1}, headers={"Authorization": "Bearer guess9"})
        assert r.status_code == 429 and 1 <= int(r.headers["retry-after"]) <= 61
        # issue 28, item 9: the right token from the same address is never locked out
        right = [c.post("/api/v1/jobs", json=quick_job(f"right {i}"), headers=AUTH).status_code for i in range(5)]
        assert right == [202] * 5, right
        assert c.post("/api/v1/jobs", json=quick_job(), headers={"Authorization": "Bearer guess10"}).status_code == 429


# ---------------------------------------------------------------------------- item 17
def test_every_answer_forbids_framing_and_sniffing(tmp_path: Path) -> None:
    with app_client(tmp_path) as c:
        for path in ("/", "/health", "/api/v1/jobs", "/api/v1/docs", "/static/style.css", "/nope"):
            r = c.get(path)
            assert r.headers["x-frame-options"] == "DENY", path
            assert "frame-ancestors 'none'" in r.headers["content-security-policy"], path
            assert r.headers["x-content-type-options"] == "nosniff", path


def test_the_docs_page_loads_every_asset_from_this_service(tmp_path: Path) -> None:
    with app_client(tmp_path) as c:
        html = c.get("/api/v1/docs").text
        assert "http://" not in html and "https://" not in html and "cdn" not in html.lower()
        for asset in ("/static/swagger/swagger-ui-bundle.js", "/static/swagger/swagger-ui.css"):
            assert asset in html
            r = c.get(asset)
            assert r.status_code == 200 and len(r.content) > 100_000, asset


# ---------------------------------------------------------------------------- items 20, 21
def test_health_is_served_at_the_root_too(tmp_path: Path) -> None:
    with app_client(tmp_path) as c:
        root, api = c.get("/health"), c.get("/api/v1/health")
        assert root.status_code == api.status_code == 200
        assert root.json()["database"] == api.json()["database"] == "ok"


def test_an_empty_token_with_a_token_file_gets_a_strong_generated_token(tmp_path: Path) -> None:
    """docker/compose.yaml's default: DLCC_API_TOKEN empty, DLCC_API_TOKEN_FILE in the data volume."""
    path = tmp_path / "secrets" / "api-token"
    settings = Settings(env="production", api_token="", api_token_file=path, data_dir=tmp_path)
    with TestClient(create_app(settings), base_url="http://localhost") as c:
        token = path.read_text().strip()
        assert token_strength_problem(token) == "" and (path.stat().st_mode & 0o777) == 0o600
        r = c.post("/api/v1/jobs", json=quick_job(), headers={"Authorization": f"Bearer {token}"})
        assert r.status_code == 202
    again = Settings(env="production", api_token="", api_token_file=path, data_dir=tmp_path)
    again.check_secrets()
    assert again.api_token == token  # kept across restarts


def test_dlcc_serve_refuses_development_mode_on_a_public_address(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if not k.startswith("DLCC_")}
    env.update({"DLCC_ENV": "development", "DLCC_DATA_DIR": str(tmp_path)})
    r = subprocess.run(
        [sys.executable, "-m", "app.cli", "serve", "--host", "0.0.0.0", "--port", "1", "--workers", "0"],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and "loopback" in r.stderr
