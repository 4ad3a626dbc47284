"""The job list and the compare page at the common desktop widths (issue 30, item 5), in a real
browser against a live service whose worker really solved the jobs (three single jobs and a study
of two points with a long name). At 1000, 1400 and 1920 px nothing scrolls sideways: the page and
every table fit the viewport, no header cell or cell of a checked column is clipped (its content
no wider than its box) and no two header texts overlap (their text boxes as chromium lays them
out). The values shown are the API's (solve time, names). On the compare page every job's column is
on screen for 2, 3 and 4 jobs, and the per-job plots are drawn at least 300 px wide and link to
their full-size image, whose pixel width the PNG itself states. The overlay charts of three
long-named jobs keep one legend each, below the panels, in their SVGs as chromium lays them out
(:mod:`tests.web.svg_layout`)."""

from __future__ import annotations

import struct
import time
from typing import Any

import httpx
import pytest

from app.web import plot_overlay
from tests.api.harness import AUTH, Service, quick_job, small_job
from tests.web.conftest import ConsoleLog, screenshot
from tests.web.svg_layout import LAYOUT_JS as SVG_LAYOUT_JS

pytestmark = pytest.mark.browser

WIDTHS = (1000, 1400, 1920)
STUDY_NAME = "tolerance and duration sweep of the seed arm, open-loop controller, for the list's width"
MIN_THUMB_PX = 300
OVERLAID = ("path", "angles", "velocities", "error", "torques")

# Layout of the elements matched by each selector: box (viewport px), whether the content is wider
# than the box, and the boxes of the text on screen inside it (a Range over each text node).
LAYOUT_JS = """(selectors) => {
  const out = {};
  for (const sel of selectors) {
    out[sel] = [...document.querySelectorAll(sel)].filter(e => e.getClientRects().length).map(e => {
      const r = e.getBoundingClientRect(), text = [];
      const walk = document.createTreeWalker(e, NodeFilter.SHOW_TEXT);
      for (let t = walk.nextNode(); t; t = walk.nextNode()) {
        if (t.parentElement.closest('.sr-only')) continue;  // clipped to nothing: not on screen
        const range = document.createRange();
        range.selectNodeContents(t);
        for (const q of range.getClientRects())
          if (q.width > 0 && q.height > 0) text.push([q.left, q.top, q.right, q.bottom]);
      }
      return {text: e.innerText.trim(), left: r.left, right: r.right, top: r.top, bottom: r.bottom,
              clipped: e.scrollWidth > e.clientWidth, textBoxes: text};
    });
  }
  return {inner: window.innerWidth, page: document.documentElement.scrollWidth, boxes: out,
          scrollers: [...document.querySelectorAll('.scroll')].map(s => [s.scrollWidth, s.clientWidth])};
}"""


def _hit(a: list[float], b: list[float]) -> bool:
    return min(a[2], b[2]) - max(a[0], b[0]) > 0.5 and min(a[3], b[3]) - max(a[1], b[1]) > 0.5


def _overlapping_heads(heads: list[dict[str, Any]]) -> list[tuple[str, str]]:
    """Pairs of header cells whose texts overlap on screen."""
    return [
        (a["text"], b["text"])
        for i, a in enumerate(heads)
        for b in heads[i + 1 :]
        if any(_hit(p, q) for p in a["textBoxes"] for q in b["textBoxes"])
    ]


def _assert_fits(layout: dict[str, Any], width: int) -> None:
    """Nothing scrolls sideways and every measured element is inside the viewport, unclipped."""
    assert layout["inner"] == width
    assert layout["page"] <= width, (width, layout["page"])
    for scroll_width, client_width in layout["scrollers"]:
        assert scroll_width <= client_width, (width, scroll_width, client_width)
    for sel, boxes in layout["boxes"].items():
        assert boxes, sel
        for b in boxes:
            assert b["left"] >= 0 and b["right"] <= width, (width, sel, b["text"], b["left"], b["right"])
            assert not b["clipped"], (width, sel, b["text"])


def _png_width(data: bytes) -> int:
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    return int(struct.unpack(">I", data[16:20])[0])


@pytest.fixture(scope="module")
def jobs(service: Service) -> dict[str, Any]:
    """Three jobs and a two-point study, solved by the worker; the API's job records by id."""
    poly = quick_job("seed arm, polynomial path, a rather long job name for the list and compare pages")
    poly["trajectory"] = {"type": "polynomial", "coefficients": [[0, 0, 1], [1, 0, -1]], "duration": 1}
    verified = small_job("seed arm, verified controller")
    verified["verification"] = {"robustness": False}
    with service.client() as c:
        ids = [service.submit(c, d)["id"] for d in (quick_job("seed arm, harmonic (quick)"), poly, verified)]
        body = {
            "name": STUDY_NAME,
            "base": quick_job(),
            "axes": [{"path": "tolerance", "values": [0.1, 0.15]}, {"path": "trajectory.duration", "values": [1.2]}],
        }
        r = c.post("/studies", json=body, headers=AUTH)
        assert r.status_code == 201, r.text
        study = r.json()["id"]
        deadline = time.monotonic() + 240
        while c.get(f"/studies/{study}").json()["status"] != "finished":
            assert time.monotonic() < deadline
            time.sleep(0.3)
        done = {i: service.wait_status(c, i, {"succeeded", "infeasible", "failed"}, timeout=240) for i in ids}
        assert all(j["status"] == "succeeded" for j in done.values()), done
        listed = c.get("/jobs", params={"limit": 100}).json()["items"]
    return {"compared": ids, "all": {j["id"]: j for j in listed}}


def test_the_job_list_fits_1000_to_1920_px_with_every_head_and_solve_time_whole(
    browser_page: tuple[Any, ConsoleLog], jobs: dict[str, Any]
) -> None:
    page, log = browser_page
    points = [j for j in jobs["all"].values() if j["name"].startswith(STUDY_NAME)]
    assert len(points) == 2 and len(jobs["all"]) == 5, list(jobs["all"])
    for width in WIDTHS:
        page.set_viewport_size({"width": width, "height": 900})
        page.goto("/")
        heads = [h.strip() for h in page.locator("#jobs-table thead th:visible").all_inner_texts()]
        assert page.inner_text("#jobs-table th.solve") == "Solve time", heads
        assert ("Submitted" in heads) == (width >= 1200), (width, heads)  # the first column to go
        layout = page.evaluate(
            LAYOUT_JS,
            ["#jobs-table thead th", "#jobs-table td.solve", "#jobs-table td.dlcc-col", "#jobs-table td.name"],
        )
        _assert_fits(layout, width)
        overlaps = _overlapping_heads(layout["boxes"]["#jobs-table thead th"])
        assert overlaps == [], (width, overlaps)

        for job_id, job in jobs["all"].items():
            row = page.locator(f"tr[data-job-id='{job_id}']")
            seconds = job["summary"]["solve_seconds"]
            assert row.locator("td.solve").inner_text() == f"{seconds:.3g} s", (width, job_id)
            link = row.locator("a.job-name")
            assert link.get_attribute("title") == job["name"]
            lines = link.evaluate(
                "a => [...a.children].reduce((n, s) => n + s.getBoundingClientRect().height"
                " / parseFloat(getComputedStyle(s).lineHeight), 0)"
            )
            assert lines <= 3.05, (width, job["name"], lines)  # at most 3 lines, never 4 or more
        for p in points:  # a point's values (what tells the points apart) are never cut
            values = page.locator(f"tr[data-job-id='{p['id']}'] a.job-name .point")
            assert p["name"].endswith(values.inner_text()), (width, values.inner_text())
            assert values.evaluate("s => s.scrollHeight <= s.clientHeight"), (width, p["name"])
    screenshot(page, "jobs-widths", (1000, 1400))
    assert log.errors == [], log.errors


def test_the_compare_page_shows_every_column_and_readable_plots_at_1000_to_1920_px(
    browser_page: tuple[Any, ConsoleLog], jobs: dict[str, Any], api: httpx.Client
) -> None:
    page, log = browser_page
    ids = jobs["compared"]
    study_point = next(i for i, j in jobs["all"].items() if j["name"].startswith(STUDY_NAME))
    for n, chosen in ((2, ids[:2]), (3, ids), (4, [*ids, study_point])):
        for width in WIDTHS:
            page.set_viewport_size({"width": width, "height": 900})
            page.goto("/compare?ids=" + ",".join(chosen))
            cols = page.eval_on_selector_all("th.compare-col", "els => els.map(e => e.dataset.jobId)")
            assert cols == chosen, (n, width, cols)
            page.wait_for_function("[...document.querySelectorAll('#per-job img')].every(i => i.complete)")
            layout = page.evaluate(
                LAYOUT_JS, ["table.compare th.compare-col", "table.compare > tbody > tr > td", "#per-job img"]
            )
            _assert_fits(layout, width)
            assert len(layout["boxes"]["table.compare th.compare-col"]) == n
            assert _overlapping_heads(layout["boxes"]["table.compare th.compare-col"]) == [], (n, width)

            for i, job_id in enumerate(chosen):  # each summary's solve time, whole and the API's
                cell = page.locator(f"table.compare > tbody > tr:nth-child(2) > td:nth-child({i + 1})")
                solve = cell.locator("tr", has_text="Solve time").locator("td")
                assert solve.inner_text() == f"{jobs['all'][job_id]['summary']['solve_seconds']:.3g} s"
                box = solve.bounding_box()
                assert box is not None and box["x"] >= 0 and box["x"] + box["width"] <= width, (n, width, box)
                assert solve.evaluate("e => e.scrollWidth <= e.clientWidth")

            thumbs = page.eval_on_selector_all(
                "#per-job figure img",
                "els => els.map(i => [i.closest('figure').dataset.jobId, i.getBoundingClientRect().width,"
                " i.naturalWidth, i.closest('a').getAttribute('href'), i.getAttribute('src')])",
            )
            assert {t[0] for t in thumbs} == set(chosen), (n, width)  # every job's coefficient plot
            for job_id, shown, natural, href, src in thumbs:
                assert shown >= MIN_THUMB_PX and natural > 0, (n, width, job_id, shown, natural)
                assert href == src and href.startswith(f"/api/v1/jobs/{job_id}/plots/"), href
            if width == 1000:  # not room for two: one a row, the page's width
                assert all(t[1] >= layout["inner"] - 40 for t in thumbs), thumbs
        if n == 3:
            screenshot(page, "compare-3-jobs", (1000, 1400))

    png = api.get(thumbs[0][3].removeprefix("/api/v1"))  # the full-size image a thumbnail opens
    assert png.status_code == 200 and png.headers["content-type"] == "image/png"
    assert _png_width(png.content) == thumbs[0][2] > MIN_THUMB_PX
    assert log.errors == [], log.errors


def test_the_overlay_charts_of_three_long_named_jobs_keep_their_one_legend_below_the_data(
    browser_page: tuple[Any, ConsoleLog], jobs: dict[str, Any]
) -> None:
    """The compare page's overlays of the polynomial job and the study's two points (names of 80
    and 130 characters, the points' differing only in their values): each chart's img is the
    size the page states, and in each chart's SVG as chromium lays it out there is one legend,
    inside the figure, covering no axes' data area and no text, no two texts overlap, and the
    legend names each job in at most LABEL_CHARS characters, a study point by its values."""
    page, log = browser_page
    points = sorted((j for j in jobs["all"].values() if j["name"].startswith(STUDY_NAME)), key=lambda j: j["name"])
    chosen = [jobs["compared"][1], *(p["id"] for p in points)]
    names = [jobs["all"][i]["name"] for i in chosen]
    assert min(len(n) for n in names) > plot_overlay.LABEL_CHARS * 2, names
    query = "ids=" + ",".join(chosen)
    for width in (1000, 1400):
        page.set_viewport_size({"width": width, "height": 900})
        page.goto(f"/compare?{query}")
        page.wait_for_function("[...document.querySelectorAll('#overlays img')].every(i => i.complete)")
        imgs = page.eval_on_selector_all(
            "#overlays figure img",
            "els => els.map(i => [i.closest('figure').id, i.naturalWidth, i.naturalHeight,"
            " +i.getAttribute('width'), +i.getAttribute('height'), i.getBoundingClientRect().right])",
        )
        assert [i[0] for i in imgs] == [f"overlay-{n}" for n in OVERLAID], imgs
        for fig_id, natural_w, natural_h, w, h, right in imgs:
            assert (natural_w, natural_h) == (w, h) and natural_w > 0, (width, fig_id)  # no reflow on load
            assert right <= width, (width, fig_id, right)
        caption = page.text_content("#overlay-angles figcaption") or ""
        assert all(n in caption for n in names), caption  # the page names each job whole
    screenshot(page, "compare-overlays-long-names", (1000, 1400))
    assert log.errors == [], log.errors

    want = plot_overlay.labels(names, chosen)
    assert all(len(w) <= plot_overlay.LABEL_CHARS and w.count("…") == 1 for w in want), want
    assert want[1:] == ["…[tolerance=0.1, duration=1.2]", "…[tolerance=0.15, duration=1.2]"], want
    for name in OVERLAID:
        page.goto(f"/api/v1/compare/plots/{name}.svg?{query}")
        layout = page.evaluate(SVG_LAYOUT_JS)
        assert layout["legends"] == 1, (name, layout["legends"])
        assert layout["overlaps"] == [], (name, layout["overlaps"])
        assert layout["legend_on_axes"] == [], (name, layout["legend_on_axes"])
        assert layout["legend_outside"] == [], name
        assert layout["empty"] == [], (name, layout["empty"])
        assert layout["legend_texts"] == [want + (["base"] if name == "path" else [])], (name, layout)
