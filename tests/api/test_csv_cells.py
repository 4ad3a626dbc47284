"""Issue 28, items 11 and 10, through HTTP (the in-process app with its real document checker).

A study's CSV never carries a cell a spreadsheet would run as a formula: a study over the job
name with formula-like values comes back with each such cell escaped by a leading ``'``, while
the numbers of a numeric axis stay numbers (a negative value is not escaped). Deeply nested
JSON posted to the page's deploy proxy is a 400, not a 500."""

from __future__ import annotations

import csv
import io
from pathlib import Path

from tests.api.harness import AUTH, small_job
from tests.api.security_app import app_client

HOSTILE = ['=HYPERLINK("http://example.invalid","x")', "@SUM(1+1)", "+1+1", "-2+3", "\tTAB", "plain name"]


def test_formula_cells_are_escaped_and_numbers_are_not(tmp_path: Path) -> None:
    with app_client(tmp_path) as c:
        body = {"name": "cells", "base": small_job(), "axes": [{"path": "name", "values": HOSTILE}]}
        r = c.post("/api/v1/studies", json=body, headers=AUTH)
        assert r.status_code == 201, r.text
        text = c.get(f"/api/v1/studies/{r.json()['id']}/table", params={"format": "csv"}).text
        names = [row["name"] for row in csv.DictReader(io.StringIO(text))]
        assert names == ["'" + v if v[0] in "=+-@\t" else v for v in HOSTILE], names
        assert all(not n.startswith(("=", "+", "-", "@", "\t", "\r")) for n in names)

        axis = {"path": "trajectory.joints.0.offset", "values": [-0.5, 0.25]}
        numeric = {"name": "numbers", "base": small_job(), "axes": [axis]}
        r = c.post("/api/v1/studies", json=numeric, headers=AUTH)
        assert r.status_code == 201, r.text
        text = c.get(f"/api/v1/studies/{r.json()['id']}/table", params={"format": "csv"}).text
        offsets = [row["trajectory.joints.0.offset"] for row in csv.DictReader(io.StringIO(text))]
        assert offsets == ["-0.5", "0.25"]


def test_deeply_nested_json_to_the_page_deploy_proxy_is_a_400(tmp_path: Path) -> None:
    """Issue 28, item 10: 50 000 nested arrays posted to ``/jobs/{id}/deploy`` (with a valid page
    session, CSRF token and API token) are answered 400 with a reason, not a 500, and the
    service goes on answering."""
    from tests.api.harness import TOKEN
    from tests.api.security_app import page_csrf

    with app_client(tmp_path) as c:
        headers = {"X-DLCC-Page": "1", "X-DLCC-CSRF": page_csrf(c), "X-DLCC-Token": TOKEN}
        deep = "[" * 50_000 + "]" * 50_000
        r = c.post("/jobs/some-job/deploy", content=deep, headers={**headers, "Content-Type": "application/json"})
        assert r.status_code == 400 and "nested too deeply" in r.json()["detail"], r.text
        assert c.get("/health").status_code == 200
