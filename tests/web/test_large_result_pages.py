"""Issue 13, item 2 (last clause): pages and listings never load a job's ``series`` or ``gains``.

A real solver result (the seed harmonic job) is stored twice through the store on a real SQLite
file: as it is, and with its series padded to megabytes. Every byte the database hands to
Python is counted (a ``sqlite3`` cursor that measures what it fetches). Oracles: the stored JSON
itself (its size, the numbers it holds), and the page of the unpadded twin (the same HTML).
"""

from __future__ import annotations

import json
import re
import sqlite3
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from app.db.engine import make_engine
from app.db.migrate import upgrade
from app.db.repo import JobStore
from app.main import create_app
from app.settings import Settings
from app.web import explain, plots

DATA = Path(__file__).parent / "fixtures"
PADDING = 400_000  # samples of padding in the big series: about 8 MB of JSON


class CountingCursor(sqlite3.Cursor):
    """Counts the bytes of every text/blob value fetched (the large JSON columns are text)."""

    fetched = 0
    statements: list[str] = []

    def execute(self, sql: str, *args: Any) -> Any:  # type: ignore[override]
        CountingCursor.statements.append(sql)
        return super().execute(sql, *args)

    def _count(self, rows: list[Any]) -> list[Any]:
        for row in rows:
            CountingCursor.fetched += sum(len(v) for v in row if isinstance(v, str | bytes))
        return rows

    def fetchone(self) -> Any:
        row = super().fetchone()
        if row is not None:
            self._count([row])
        return row

    def fetchmany(self, size: int | None = None) -> list[Any]:  # type: ignore[override]
        return self._count(super().fetchmany(size) if size is not None else super().fetchmany())

    def fetchall(self) -> list[Any]:
        return self._count(super().fetchall())


class CountingConnection(sqlite3.Connection):
    def cursor(self, factory: Any = CountingCursor) -> Any:  # type: ignore[override]
        return super().cursor(factory)


def fetched_by(fn: Any) -> tuple[Any, int, list[str]]:
    """``fn()``, the bytes it fetched from the database and the statements it ran."""
    CountingCursor.fetched, CountingCursor.statements = 0, []
    out = fn()
    return out, CountingCursor.fetched, list(CountingCursor.statements)


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[TestClient, dict[str, Any]]]:
    job = json.loads((DATA / "seed-harmonic-continuous.job.json").read_text())
    result = json.loads((DATA / "seed-harmonic-continuous.result.json").read_text())
    big = json.loads(json.dumps(result))
    big["series"]["padding"] = [0.123456789012345] * PADDING  # a series nobody draws: bytes only
    settings = Settings(env="development", data_dir=tmp_path_factory.mktemp("big"), max_elements=500)
    upgrade(settings.resolved_database_url)
    store = JobStore(make_engine(settings.resolved_database_url, connect_args={"factory": CountingConnection}))
    ids = {}
    for name, stored in (("plain", result), ("big", big)):
        row, _ = store.create(job, name=job.get("name", ""))
        claim = store.claim(row.id, "test-worker")
        assert claim is not None and store.finish(claim, "succeeded", stored, None)
        ids[name] = row.id
    size = len(store.result_text(ids["big"]) or "")
    assert size > 8_000_000  # the stored result really is large
    app = create_app(settings)
    with TestClient(app, base_url="http://localhost") as client:
        app.state.store.dispose()
        app.state.store = store  # the app reads through the counting connection
        yield client, {"ids": ids, "result": result, "big": big, "size": size}
    store.dispose()


def _same_page(html: str, job_id: str) -> str:
    html = html.replace(job_id, "JOB")
    html = re.sub(r'content="[0-9a-f]{32,}"', 'content="CSRF"', html)
    return re.sub(r"\d{4}-\d{2}-\d{2}[T ]\d{2}:\d{2}:\d{2}[^\"<]*", "TIME", html)


def test_the_job_page_reads_no_series_or_gains_and_shows_the_same_numbers(site) -> None:
    client, d = site
    ids, result = d["ids"], d["result"]
    page, fetched, sql = fetched_by(lambda: client.get(f"/jobs/{ids['big']}"))
    assert page.status_code == 200
    assert fetched < 100_000 < d["size"] / 80, f"the page fetched {fetched} bytes"
    assert not any(re.search(r"jobs\.result\b(?!_)", s) for s in sql), sql
    twin = client.get(f"/jobs/{ids['plain']}")
    assert _same_page(page.text, ids["big"]) == _same_page(twin.text, ids["plain"])
    # the numbers of the result document itself
    assert explain.kg(result["dlcc_kg"]) in page.text
    for name in plots.available(result):  # the plots the full result can draw, each offered
        assert f"/plots/{name}.png" in page.text
    assert 'id="dl-gains-csv"' in page.text and f"/jobs/{ids['big']}/animation.json" in page.text


def test_the_listings_and_the_compare_page_read_no_series_or_gains(site) -> None:
    client, d = site
    ids = d["ids"]
    for path in ("/", "/api/v1/jobs", f"/api/v1/jobs/{ids['big']}", f"/compare?ids={ids['big']},{ids['plain']}"):
        r, fetched, sql = fetched_by(lambda p=path: client.get(p))
        assert r.status_code == 200, path
        assert fetched < 100_000, f"{path} fetched {fetched} bytes"
        assert not any(re.search(r"jobs\.result\b(?!_)", s) for s in sql), (path, sql)
    listed = client.get("/api/v1/jobs").json()["items"]
    assert {j["id"]: j["dlcc_kg"] for j in listed}[ids["big"]] == d["big"]["dlcc_kg"]


def test_the_large_parts_are_served_by_their_own_routes(site) -> None:
    client, d = site
    ids, big = d["ids"], d["big"]
    r, fetched, _ = fetched_by(lambda: client.get(f"/api/v1/jobs/{ids['big']}/result"))
    assert r.status_code == 200 and r.headers["content-type"].startswith("application/json")
    assert json.loads(r.content) == big and fetched >= d["size"]  # the document as stored
    anim = client.get(f"/jobs/{ids['big']}/animation.json").json()
    assert anim["time"] == big["series"]["time"] and anim["q"] == big["series"]["q"]
    assert anim["lengths"] == [lk["length"] for lk in big["gains"]["robot"]["links"]]
    gains = client.get(f"/api/v1/jobs/{ids['big']}/gains").json()
    assert gains == big["gains"]
    plot = client.get(f"/api/v1/jobs/{ids['big']}/plots/{plots.available(big)[0]}.png")
    assert plot.status_code == 200 and plot.content[:8] == b"\x89PNG\r\n\x1a\n"


def _resampled(table: dict[str, Any], rate_hz: float) -> dict[str, Any]:
    """``table`` on a finer uniform grid (rows linearly interpolated: the law's own rule)."""
    import numpy as np

    t = np.asarray(table["time"], dtype=float)
    fine = np.linspace(t[0], t[-1], int(round((t[-1] - t[0]) * rate_hz)) + 1)
    out = dict(table, time=fine.tolist(), rate_hz=rate_hz)
    for key in ("coefficients", "u_ff", "x_ref", "q_d"):
        rows = np.asarray(table[key], dtype=float)
        out[key] = np.column_stack([np.interp(fine, t, rows[:, j]) for j in range(rows.shape[1])]).tolist()
    return out


def test_gain_table_downloads_are_rendered_once_then_streamed(site, tmp_path_factory) -> None:
    """Issue 28, item 2: a 20 kHz gain table (~7 MB of JSON) is read from the database and
    converted once per format; every later JSON or CSV download reads only the job's light
    columns (a few kB) and answers the same bytes; the overlay plot never reads the table.
    Oracles: the stored table itself and its own CSV writer."""
    from app.solver.gains.table import GainTable

    client, d = site
    result = json.loads(json.dumps(d["result"]))
    result["gains"] = _resampled(result["gains"], 20_000.0)
    app_store = client.app.state.store
    job = json.loads((DATA / "seed-harmonic-continuous.job.json").read_text())
    row, _ = app_store.create(job, name="20 kHz table")
    claim = app_store.claim(row.id, "test-worker")
    assert claim is not None and app_store.finish(claim, "succeeded", result, None)
    table_bytes = len(json.dumps(result["gains"]))
    assert table_bytes > 7_000_000
    url = f"/api/v1/jobs/{row.id}/gains"
    first, fetched_first, _ = fetched_by(lambda: client.get(url, params={"format": "csv"}))
    assert first.status_code == 200 and first.headers["content-type"].startswith("text/csv")
    assert fetched_first > table_bytes / 2  # the table was read once, to render the file
    assert first.text == GainTable.from_document(result["gains"]).to_csv()
    first_json, fetched_first, _ = fetched_by(lambda: client.get(url))  # no worker here to prerender it
    assert json.loads(first_json.content) == result["gains"] and fetched_first > table_bytes / 2
    for fmt in ("csv", "json", "csv", "json"):
        again, fetched, sql = fetched_by(lambda f=fmt: client.get(url, params={"format": f}))
        assert again.status_code == 200
        assert fetched < 100_000, f"a repeated {fmt} download fetched {fetched} bytes"
        assert not any(re.search(r"jobs\.result\b(?!_)", s) for s in sql), sql
        if fmt == "csv":
            assert again.content == first.content
        else:
            assert json.loads(again.content) == result["gains"]
    overlay, fetched, _ = fetched_by(lambda: client.get("/api/v1/compare/plots/angles.png", params={"ids": row.id}))
    assert overlay.status_code == 200 and overlay.content[:8] == b"\x89PNG\r\n\x1a\n"
    assert fetched < table_bytes / 4, f"the overlay fetched {fetched} bytes: it read the gain table"
    cached, fetched, _ = fetched_by(lambda: client.get("/api/v1/compare/plots/angles.png", params={"ids": row.id}))
    assert cached.content == overlay.content and fetched < 100_000  # a finished job's overlay is kept
