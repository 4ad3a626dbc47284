"""The pages in a real browser against a live service with real workers: submit the seed harmonic
example through the form, watch live progress, read the result page (plots, DLCC, downloads,
animation), compare two jobs from the list, see why an infeasible job is infeasible, and get
field errors (and no job) from a malformed form."""

from __future__ import annotations

import json
import re
import time
from pathlib import Path
from typing import Any

import httpx
import pytest

from tests.api.harness import AUTH, TOKEN, Service, quick_job, small_job
from tests.web.conftest import ConsoleLog, screenshot

pytestmark = pytest.mark.browser

TERMINAL = {"succeeded", "infeasible", "failed", "cancelled"}


def _images_loaded(page: Any, scope: str = "body") -> list[str]:
    """Sources of images in ``scope`` that did not load (empty when all did)."""
    page.wait_for_function(
        f"Array.from(document.querySelectorAll('{scope} img')).every(i => i.complete)", timeout=30_000
    )
    return page.evaluate(
        f"Array.from(document.querySelectorAll('{scope} img')).filter(i => !(i.naturalWidth > 0)).map(i => i.src)"
    )


def _wait_done(api: httpx.Client, job_id: str, timeout: float = 120.0) -> dict[str, Any]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        job = api.get(f"/jobs/{job_id}").json()
        if job["status"] in TERMINAL:
            return job
        time.sleep(0.2)
    raise TimeoutError(job_id)


@pytest.fixture(scope="module")
def other_jobs(service: Service) -> dict[str, str]:
    """Submitted through the API at the start: the polynomial path (for the comparison) and a
    payload the arm cannot carry (infeasible)."""
    poly = quick_job("seed arm, polynomial path (quick)")
    poly["trajectory"] = {"type": "polynomial", "coefficients": [[0, 0, 1], [1, 0, -1]], "duration": 1}
    heavy = quick_job("seed arm, harmonic, 5 kg fixed")
    heavy["payload"] = {"mode": "fixed", "mass": 5.0}
    with service.client() as c:
        return {"poly": service.submit(c, poly)["id"], "heavy": service.submit(c, heavy)["id"]}


def test_submit_form_progress_result_downloads(
    browser_page: tuple[Any, ConsoleLog], api: httpx.Client, other_jobs: dict[str, str]
) -> None:
    page, log = browser_page
    page.goto("/?example=seed-harmonic")
    assert page.get_by_label("Trajectory type").input_value() == "harmonic"
    page.get_by_label("Job name").fill("browser: seed harmonic")
    # the API's quick variant of the example (app.http.examples.SEED_HARMONIC_SMALL): seconds, not minutes
    page.get_by_label("Tracking tolerance ε (rad)").fill("0.1")
    page.get_by_label("State weight Q").fill("0.1")
    page.get_by_label("Finite elements N").fill("10")
    page.get_by_label("Also simulate perturbed plants (robustness)").uncheck()
    page.get_by_label("API token (DLCC_API_TOKEN)").fill(TOKEN)
    screenshot(page, "form")
    page.get_by_role("button", name="Submit job").click()
    page.wait_for_url("**/jobs/*")
    job_id = page.url.rsplit("/", 1)[1]

    # live progress: the stage and iteration change without a reload, until the page reloads itself
    seen: list[tuple[str, str, str]] = []
    badges: list[tuple[str, str]] = []  # (heading badge, progress box status) at each look
    deadline = time.monotonic() + 150
    while time.monotonic() < deadline:
        try:
            if page.locator("#verdict").count():
                break
            state = (
                page.text_content("#p-status") or "",
                page.text_content("#p-stage") or "",
                page.text_content("#p-elapsed") or "",
            )
            badges.append(  # both read in one go: the status may change between two reads
                tuple(
                    page.evaluate(
                        "() => [document.getElementById('job-badge').textContent,"
                        " document.getElementById('p-status').textContent]"
                    )
                )
            )
        except Exception:  # the page is reloading at the end of the job
            continue
        if not seen or seen[-1] != state:
            seen.append(state)
        if len(seen) == 3:
            screenshot(page, "job-running", (1280,))
        page.wait_for_timeout(100)
    page.wait_for_selector("#verdict")
    stages = {s for _, s, _ in seen}
    assert len(seen) >= 3 and len(stages) >= 2, seen
    assert any(st == "running" for st, _, _ in seen), seen
    # the heading's badge and the progress box agree (the badge used to stay "queued")
    assert badges and all(b == st for b, st in badges if b and st), badges
    assert any(b == "running" for b, _ in badges), badges

    job = api.get(f"/jobs/{job_id}").json()
    assert job["status"] == "succeeded", job
    result = api.get(f"/jobs/{job_id}/result").json()

    # every plot loads, PNG links for every plot of the issue; no perturbed-plant runs: said in words
    names = ["path", "angles", "velocities", "error", "torques", "coefficients"]
    for n in names:
        assert page.locator(f"#plot-{n} img").count() == 1, n
        assert page.locator(f"#plot-{n} img").get_attribute("alt")
    assert page.locator("#plot-robustness").count() == 0
    assert "perturbed-plant runs were not requested" in page.inner_text("#no-robustness")
    assert _images_loaded(page, "#plots") == []

    # the DLCC shown is the API's
    shown = page.get_attribute("td.dlcc", "data-dlcc")
    if job["dlcc_kg"] is None:
        assert shown == "" and page.text_content("td.dlcc") == "–"
        assert "does not pass verification" in (page.text_content("#verdict") or "")
    else:
        assert shown is not None and float(shown) == job["dlcc_kg"] == result["dlcc_kg"]
        assert f"{job['dlcc_kg']:.4g} kg" in (page.text_content("td.dlcc") or "")
    assert f"{result['bounds']['open_loop_dlcc_kg']:.4g} kg" in (page.text_content("table.summary") or "")

    # downloads: gains CSV (and the other links answer)
    with page.expect_download() as dl:
        page.click("#dl-gains-csv")
    csv = Path(dl.value.path()).read_text()
    assert csv.splitlines()[0].startswith("#") or "time" in csv.splitlines()[0]
    assert len(csv.splitlines()) > 100
    for href in page.eval_on_selector_all("#downloads a", "els => els.map(a => a.getAttribute('href'))"):
        r = api.get(href.removeprefix("/api/v1"))
        assert r.status_code == 200, href
    svg = api.get(f"/jobs/{job_id}/plots/torques.svg")
    assert svg.headers["content-type"].startswith("image/svg+xml") and b"<svg" in svg.content[:500]

    # animation: play moves time forward, the slider sets it
    page.click("#anim-play")
    page.wait_for_timeout(600)
    assert page.text_content("#anim-time") != "0.000 s"
    page.click("#anim-play")
    page.fill("#anim-slider", "0")
    page.dispatch_event("#anim-slider", "input")
    assert page.text_content("#anim-time") == "0.000 s"

    screenshot(page, "job-result")
    assert log.errors == []


def test_compare_two_jobs_from_the_list(
    browser_page: tuple[Any, ConsoleLog], api: httpx.Client, other_jobs: dict[str, str]
) -> None:
    page, log = browser_page
    _wait_done(api, other_jobs["poly"])
    items = api.get("/jobs", params={"limit": 100}).json()["items"]
    harmonic = next(j for j in items if j["name"] == "browser: seed harmonic" and j["status"] == "succeeded")
    ids = [harmonic["id"], other_jobs["poly"]]
    page.goto("/")
    for i in ids:
        page.check(f"#sel-{i}")
    screenshot(page, "jobs-list")
    page.click("#compare-btn")
    page.wait_for_url("**/compare?ids=*")
    cols = page.eval_on_selector_all("th.compare-col", "els => els.map(e => e.dataset.jobId)")
    assert sorted(cols) == sorted(ids)
    assert page.locator("table.compare table.summary").count() == 2
    # one chart per plot with both jobs on it, not two charts side by side
    for name in ("path", "angles", "velocities", "error", "torques"):
        assert page.locator(f"#overlay-{name} img").count() == 1, name
        assert page.locator(f"#per-job img[src*='/plots/{name}.png']").count() == 0, name
        caption = page.text_content(f"#overlay-{name} figcaption") or ""
        assert harmonic["name"] in caption and "polynomial" in caption, caption
    assert page.locator("#per-job img").count() >= 2  # coefficients, robustness: still per job
    assert _images_loaded(page) == []
    assert "polynomial" in (page.text_content("table.compare") or "")
    screenshot(page, "compare")
    assert log.errors == []

    # the overlay route: one figure, one labelled series per job
    for fmt in ("svg", "png"):
        r = api.get(f"/compare/plots/torques.{fmt}", params={"ids": ",".join(ids)})
        assert r.status_code == 200 and r.headers["content-type"].startswith(f"image/{fmt}"), r.text[:200]
    svg = api.get("/compare/plots/torques.svg", params={"ids": ",".join(ids)}).text
    assert svg.count("<svg") == 1
    jobs_drawn = {m.split("-")[1] for m in re.findall(r'id="(job-\d+-joint-\d+)"', svg)}
    assert jobs_drawn == {"0", "1"}, jobs_drawn
    assert harmonic["name"] in svg and api.get(f"/jobs/{other_jobs['poly']}").json()["name"] in svg
    three = [*ids, other_jobs["heavy"]]  # an infeasible job has no series: two series still
    _wait_done(api, other_jobs["heavy"])
    svg = api.get("/compare/plots/error.svg", params={"ids": ",".join(three)}).text
    assert {m.split("-")[1] for m in re.findall(r'id="(job-\d+-joint-\d+)"', svg)} == {"0", "1"}
    assert api.get("/compare/plots/coefficients.png", params={"ids": ids[0]}).status_code == 404
    assert api.get("/compare/plots/torques.png", params={"ids": "nope"}).status_code == 404


def test_phone_width_shows_capacity_and_a_whole_controller_name(
    browser_page: tuple[Any, ConsoleLog], api: httpx.Client, other_jobs: dict[str, str]
) -> None:
    page, log = browser_page
    items = api.get("/jobs", params={"limit": 100}).json()["items"]
    rated = next((j for j in items if j["dlcc_kg"] is not None), None)  # the first test's harmonic job
    if rated is None:  # this test run alone: a verified job of its own
        doc = small_job("phone: verified")
        doc["verification"] = {"robustness": False}
        rated = _wait_done(api, api.post("/jobs", json=doc, headers=AUTH).json()["id"])
        assert rated["dlcc_kg"] is not None, rated
    page.set_viewport_size({"width": 390, "height": 844})
    page.goto("/")
    cell = page.locator(f"tr[data-job-id='{rated['id']}'] td.dlcc-col")
    box = cell.bounding_box()
    assert box is not None and box["x"] >= 0 and box["x"] + box["width"] <= 390, box
    assert f"{rated['dlcc_kg']:.4g} kg" in (cell.text_content() or "")
    verified = page.locator(f"tr[data-job-id='{rated['id']}'] td:visible").last.bounding_box()
    assert verified is not None and verified["x"] + verified["width"] <= 390, verified  # no column cut off
    # every controller and trajectory choice fits its select (text width + the arrow inside the box)
    fits = page.evaluate(
        """() => ['#f-controller-type', '#f-trajectory-type'].flatMap(id => {
        const s = document.querySelector(id);
        const c = document.createElement('canvas').getContext('2d'); c.font = getComputedStyle(s).font;
        return Array.from(s.options).map(o => [o.text, c.measureText(o.text).width + 28, s.clientWidth]); })"""
    )
    assert len(fits) == 8 and all(w <= room for _t, w, room in fits), fits
    screenshot(page, "jobs-phone", (390,))
    assert log.errors == []


def test_infeasible_job_says_why(
    browser_page: tuple[Any, ConsoleLog], api: httpx.Client, other_jobs: dict[str, str]
) -> None:
    page, log = browser_page
    job = _wait_done(api, other_jobs["heavy"])
    assert job["status"] == "infeasible", job
    page.goto(f"/jobs/{other_jobs['heavy']}")
    text = page.text_content("#verdict") or ""
    assert "Infeasible" in text and "joint" in text and "N m" in text and "t =" in text, text
    assert page.locator("#plots img").count() == 0  # no time series: no broken images either
    screenshot(page, "job-infeasible")
    assert log.errors == []


def test_malformed_form_shows_field_errors_and_creates_no_job(
    browser_page: tuple[Any, ConsoleLog], api: httpx.Client
) -> None:
    page, log = browser_page
    before = api.get("/jobs").json()["total"]
    page.goto("/")
    page.get_by_label("API token (DLCC_API_TOKEN)").fill(TOKEN)
    page.get_by_label("Amplitude (rad)").first.fill("one")
    page.get_by_role("button", name="Submit job").click()
    page.wait_for_selector("#error-summary")
    err = page.locator("#err-traj-harmonic-joints-0-amplitude")
    assert "not a number" in (err.text_content() or "")
    assert page.get_by_label("Amplitude (rad)").first.get_attribute("aria-invalid") == "true"

    # readable numbers the schema refuses: errors next to those fields, values kept
    page.get_by_label("Amplitude (rad)").first.fill("1")
    page.get_by_label("Tracking tolerance ε (rad)").fill("-0.1")
    page.get_by_label("Finite elements N").fill("1")
    page.get_by_label("API token (DLCC_API_TOKEN)").fill(TOKEN)
    page.get_by_role("button", name="Submit job").click()
    page.wait_for_selector("#error-summary")
    assert "greater than 0" in (page.text_content("#err-tolerance") or "")
    assert "greater than or equal to 2" in (page.text_content("#err-discretization-elements") or "")
    assert page.get_by_label("Tracking tolerance ε (rad)").input_value() == "-0.1"
    screenshot(page, "form-errors")

    # pasted JSON: a syntax error, then a document with a wrong field, then a missing token
    page.get_by_label("paste a JSON document").check()
    page.get_by_label("Job document (JSON", exact=False).fill('{"robot": ')
    page.get_by_label("API token (DLCC_API_TOKEN)").fill(TOKEN)
    page.get_by_role("button", name="Submit job").click()
    assert "not valid JSON" in (page.text_content("#err-document") or "")
    doc = quick_job("bad")
    doc["robot"]["links"][0]["mass"] = -2
    page.get_by_label("Job document (JSON", exact=False).fill(json.dumps(doc))
    page.get_by_role("button", name="Submit job").click()  # no token: refused before the document is read
    assert "token" in (page.text_content("#err-token") or "")
    page.get_by_label("API token (DLCC_API_TOKEN)").fill(TOKEN)
    page.get_by_role("button", name="Submit job").click()
    assert "robot.links.0.mass" in (page.text_content("#err-document") or "")
    page.get_by_label("Job document (JSON", exact=False).fill(json.dumps(quick_job("no token")))
    page.get_by_label("API token (DLCC_API_TOKEN)").fill("wrong")
    page.get_by_role("button", name="Submit job").click()
    assert "token" in (page.text_content("#err-token") or "")

    assert api.get("/jobs").json()["total"] == before
    assert api.post("/jobs", json=quick_job("x"), headers={"Authorization": "Bearer nope"}).status_code == 401
    assert AUTH  # the API itself still needs its token
    # the refused form comes back as 422 on purpose (scripts can tell); chromium logs that status
    assert [e for e in log.errors if "status of 422" not in e] == []
