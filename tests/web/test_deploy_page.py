"""The job page's "Deploy to arm" section in a real browser, against a live service (development
mode: the page acts with the server's token, which never reaches the browser) with a real worker
and two real `dlcc gateway-sim` pseudo-terminals, only one of them on DLCC_SERIAL_ALLOWLIST: solve
a quick verified job, pick the gateway port, deploy (CRC-32, verified, history row), run it and
watch the telemetry update, and see that the port off the allowlist is never offered."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import time
from collections.abc import Iterator
from typing import Any

import httpx
import pytest

from tests.api.harness import AUTH, REPO, TOKEN, Service
from tests.web.conftest import ConsoleLog, screenshot

pytestmark = pytest.mark.browser

DLCC = [sys.executable, "-c", "from app.cli import main; main()"]


def _dlcc() -> list[str]:
    exe = REPO / ".venv" / "bin" / "dlcc"
    return [str(exe)] if exe.exists() else DLCC


class Sim:
    """One `dlcc gateway-sim` process and the pty it listens on."""

    def __init__(self) -> None:
        self.proc = subprocess.Popen(
            [*_dlcc(), "gateway-sim", "--id", "1"], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT
        )
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline().decode().strip()
        assert line.startswith("listening on /dev/pts/"), line
        self.port = line.removeprefix("listening on ")

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=5)


@pytest.fixture(scope="module")
def sims() -> Iterator[dict[str, Sim]]:
    allowed, other = Sim(), Sim()
    yield {"allowed": allowed, "other": other}
    allowed.close()
    other.close()


@pytest.fixture(scope="module")
def service(tmp_path_factory: pytest.TempPathFactory, sims: dict[str, Sim]) -> Iterator[Service]:
    """Development mode; only the first gateway (and a port that does not exist) is allowlisted."""
    allow = json.dumps([sims["allowed"].port, "/dev/pts/nonexistent-*"])
    svc = Service(tmp_path_factory.mktemp("deploy"), max_elements=500, env="development", serial_allowlist=allow)
    svc.start_api()
    svc.start_worker(concurrency=1)
    yield svc
    svc.stop()


@pytest.fixture(scope="module")
def verified_job(service: Service) -> dict[str, Any]:
    doc = json.loads((REPO / "examples" / "seed-harmonic.json").read_text())
    doc["name"] = "deploy: seed harmonic (20 elements)"
    doc["discretization"]["elements"] = 20
    doc["verification"] = {"robustness": False}
    with service.client() as c:
        job = service.submit(c, doc)
        done = service.wait_status(c, job["id"], {"succeeded", "infeasible", "failed", "cancelled"}, timeout=90)
        result = c.get(f"/jobs/{job['id']}/result").json()
    assert done["status"] == "succeeded", done
    assert result["verification"]["passed"], result.get("message")
    return {"id": job["id"], "figure": float(result["verification"]["max_tracking_error"])}


def test_deploy_run_history(
    browser_page: tuple[Any, ConsoleLog], service: Service, sims: dict[str, Sim], verified_job: dict[str, Any]
) -> None:
    page, log = browser_page
    job_id = verified_job["id"]
    page.goto(f"/jobs/{job_id}")
    assert TOKEN not in page.content()  # the server's token never reaches the browser
    section = page.locator("#deploy")
    section.scroll_into_view_if_needed()
    assert page.locator("#deploy-force-box").count() == 0  # verified: no force needed

    # the picker offers the allowlisted gateway (answering) and never the other pty
    page.wait_for_function("document.querySelector('#deploy-port option[data-gateway=\"true\"]') !== null")
    offered = page.eval_on_selector_all("#deploy-port option", "os => os.map(o => o.value)")
    assert offered == [sims["allowed"].port], offered
    assert sims["other"].port not in offered
    label = page.locator("#deploy-port option").first.text_content() or ""
    assert "DLCC gateway" in label and "2 joints" in label, label
    page.get_by_label("Serial port").select_option(sims["allowed"].port)
    assert page.get_by_label("Device id").input_value() == "1"

    page.get_by_role("button", name="Deploy", exact=True).click()
    result = page.locator("#deploy-result.tone-ok")
    result.wait_for(timeout=60_000)
    text = result.text_content() or ""
    assert "verified" in text and "armed" in text, text
    with service.client() as c:
        history = c.get(f"/jobs/{job_id}/deployments?limit=50").json()["items"]
    assert history and history[0]["outcome"] == "verified"
    crc = history[0]["crc32_hex"]
    assert f"CRC-32 0x{crc}" in text and f"{history[0]['bytes']} bytes" in text, text

    # the history table shows the row (re-rendered without a reload, and after one)
    row = page.locator("#deploy-history tbody tr[data-outcome=verified]")
    row.first.wait_for()
    assert f"0x{crc}" in (row.first.text_content() or "")
    assert sims["allowed"].port in (row.first.text_content() or "")

    # run on the simulated arm (paced to real time) and watch the telemetry change
    assert page.get_by_label("pace to real time").is_checked()
    page.get_by_role("button", name="Run", exact=True).click()
    seen: list[str] = []
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        t = page.locator("#t-time").text_content() or ""
        if t and (not seen or seen[-1] != t):
            seen.append(t)
        if (page.locator("#t-state").text_content() or "").startswith("done"):
            break
        page.wait_for_timeout(100)
    assert (page.locator("#t-state").text_content() or "").startswith("done"), seen
    assert len([s for s in seen if s != "–"]) >= 3, seen  # updated live while running
    worst = float((page.locator("#t-worst").text_content() or "nan").split()[0])
    assert worst == pytest.approx(verified_job["figure"], rel=0.10)
    assert page.locator("#t-ratio.ok").count() == 1
    screenshot(page, "job-deploy")

    page.reload()
    assert f"0x{crc}" in (page.locator("#deploy-history tbody tr").first.text_content() or "")
    assert not log.errors, log.errors

    # the proxy refuses an off-allowlist port (403, opens nothing) and a request not from our page
    status = page.evaluate(
        """async ([url, port]) => (await fetch(url, {method: 'POST', headers: {'X-DLCC-Page': '1',
        'Content-Type': 'application/json'}, body: JSON.stringify({port: port, device_id: 1})})).status""",
        [f"/jobs/{job_id}/deploy", sims["other"].port],
    )
    assert status == 403
    r = httpx.post(f"{service.base}/jobs/{job_id}/deploy", json={"port": sims["allowed"].port}, timeout=10)
    assert r.status_code == 403
    r = httpx.get(f"{service.base}/api/v1/gateway/ports", timeout=10)
    assert r.status_code == 401  # the API itself still wants the token
    r = httpx.get(f"{service.base}/api/v1/gateway/ports", headers=AUTH, timeout=10)
    assert [p["port"] for p in r.json()["ports"]] == [sims["allowed"].port]


def test_proxy_asks_for_the_token_outside_development(
    service: Service, sims: dict[str, Sim], verified_job: dict[str, Any], tmp_path: Any
) -> None:
    """Outside development mode the page has a token field and the proxy checks it (in-process app)."""
    from fastapi.testclient import TestClient

    from app.main import create_app
    from app.settings import Settings

    settings = Settings(env="test", api_token=TOKEN, data_dir=service.data_dir, serial_allowlist=[sims["allowed"].port])
    page = {"X-DLCC-Page": "1"}
    with TestClient(create_app(settings), base_url="http://localhost") as c:  # an allowed Host
        html = c.get(f"/jobs/{verified_job['id']}").text
        assert 'id="deploy-token"' in html and TOKEN not in html
        page["X-DLCC-CSRF"] = re.search(r'name="dlcc-csrf" content="([0-9a-f]+)"', html).group(1)  # type: ignore[union-attr]
        assert c.get(f"/jobs/{verified_job['id']}/deploy/ports", headers=page).status_code == 401
        wrong = {**page, "X-DLCC-Token": "nope"}
        assert c.get(f"/jobs/{verified_job['id']}/deploy/ports", headers=wrong).status_code == 401
        ok = c.get(f"/jobs/{verified_job['id']}/deploy/ports", headers={**page, "X-DLCC-Token": TOKEN})
        assert ok.status_code == 200 and [p["port"] for p in ok.json()["ports"]] == [sims["allowed"].port]
        bad = c.post(f"/jobs/{verified_job['id']}/deploy", json={"port": "x"}, headers={**page, "X-DLCC-Token": TOKEN})
        assert bad.status_code == 403
