"""The pages and ``dlcc solve`` say how a job was verified (as deployed: rate, hold, delay), show
the sampled loop's spectral radius, nominal and robust capacity side by side, and the error tube
over the uncertainty set.

The robust and continuous results are real solver outputs on the seed harmonic job (20 elements),
written by ``tools/make_robust_fixture.py``; the expected words are the product's specification,
and the expected numbers are computed here from the documents' own fields (ratios, formatting,
the uncertainty set's initial-angle offset), never copied from a rendered page.
"""

from __future__ import annotations

import io
import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient
from rich.console import Console

from app.cli.solve import summary_table
from app.main import create_app
from app.services import as_deployed
from app.settings import Settings
from app.web import explain, plot_tube, plots
from app.web.plot_data import PlotUnavailable

DATA = Path(__file__).resolve().parent / "fixtures"
ZOH_WORDS = "verified as deployed at 1 kHz (zero-order hold)"
CONTINUOUS_WORDS = "continuous-time check (diagnostic)"


def _load(name: str) -> tuple[dict[str, Any], dict[str, Any]]:
    return (
        json.loads((DATA / f"{name}.job.json").read_text()),
        json.loads((DATA / f"{name}.result.json").read_text()),
    )


@pytest.fixture(scope="module")
def robust() -> tuple[dict[str, Any], dict[str, Any]]:
    return _load("seed-harmonic-robust")


@pytest.fixture(scope="module")
def continuous() -> tuple[dict[str, Any], dict[str, Any]]:
    return _load("seed-harmonic-continuous")


# ---------------------------------------------------------------------------- words
def test_the_words_say_how_the_controller_was_run() -> None:
    zoh = {"hold": "zoh", "rate_hz": 1000.0, "delay": 0}
    assert as_deployed.verified_how(zoh) == ZOH_WORDS
    assert as_deployed.verified_how({**zoh, "delay": 1}) == (
        "verified as deployed at 1 kHz (zero-order hold, +1 tick delay)"
    )
    assert as_deployed.verified_how({**zoh, "rate_hz": 500.0}) == "verified as deployed at 500 Hz (zero-order hold)"
    assert as_deployed.verified_how({**zoh, "rate_hz": 2500.0}).startswith("verified as deployed at 2.5 kHz")
    assert as_deployed.verified_how({"hold": "continuous", "rate_hz": 1000.0}) == f"verified by a {CONTINUOUS_WORDS}"
    assert as_deployed.verified_how({"max_tracking_error": 0.1}) is None  # older results do not say
    default = as_deployed.controller_how({"controller": {"type": "hjb-tracking"}})
    assert default == "as deployed at 1 kHz (zero-order hold)"
    assert as_deployed.spectral_words({"max_spectral_radius": 0.99699}) == (
        "max spectral radius of the sampled loop: 0.997 (< 1: stable)"
    )
    assert as_deployed.spectral_words({"max_spectral_radius": 1.07}).startswith(
        "max spectral radius of the sampled loop: 1.070 (>= 1"
    )


def test_the_verdict_says_as_deployed_or_continuous(robust, continuous) -> None:
    _, zoh = robust
    ok = explain.verdict("succeeded", zoh, None)
    assert ok["tone"] == "ok" and ok["title"].startswith("Verified as deployed at 1 kHz (zero-order hold): DLCC")
    assert any(ZOH_WORDS in d for d in ok["details"])
    rho = zoh["verification"]["max_spectral_radius"]
    assert any(f"{rho:.3f} (< 1: stable)" in d for d in ok["details"])
    _, cont = continuous
    diag = explain.verdict("succeeded", cont, None)
    assert CONTINUOUS_WORDS in diag["title"] and "as deployed" not in diag["title"]


# ---------------------------------------------------------------------------- the error tube
def test_the_tube_band_spans_every_plant_and_encloses_the_nominal_error(robust) -> None:
    job, result = robust
    tube = plot_tube.tube_data(result)
    assert tube is not None
    s = result["series"]
    nominal = np.max(np.abs(np.asarray(s["q"]) - np.asarray(s["q_d"])), axis=1)
    t = np.asarray(s["time"])
    np.testing.assert_allclose(tube.time, t)
    np.testing.assert_allclose(tube.nominal, nominal)
    scenarios = result["robust"]["scenarios"]
    assert len(tube.cases) == len(scenarios) == 8  # the 2^3 corners of {payload, link mass, q0}
    for sc in scenarios:
        mine = np.interp(t, sc["error_series"]["time"], sc["error_series"]["error"])
        assert np.all(tube.low <= mine + 1e-15) and np.all(mine <= tube.high + 1e-15), sc["case"]
    assert np.all(tube.low <= nominal) and np.all(nominal <= tube.high)
    # At t = 0 every corner starts off the path by the set's initial-angle offset, the nominal on it.
    assert tube.high[0] == pytest.approx(job["uncertainty"]["initial_angle"], abs=1e-12)
    assert nominal[0] == pytest.approx(0.0, abs=1e-12)
    # The band is a real spread, and it stays inside the tolerance like every verified corner.
    assert float(np.max(tube.high - tube.low)) > 0.01
    worst = result["robust"]["worst_tracking_error"]
    assert 0.99 * worst <= tube.high.max() <= worst + 1e-12 < result["verification"]["tolerance"]


def test_the_tube_plot_renders_only_for_a_robust_result(robust, continuous) -> None:
    _, result = robust
    assert "tube" in plots.available(result)
    png = plots.render(result, "tube", "png")
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000
    assert (int.from_bytes(png[16:20], "big"), int.from_bytes(png[20:24], "big")) == plots.pixel_size("tube")
    assert b"<svg" in plots.render(result, "tube", "svg")[:1000]
    _, plain = continuous
    assert "tube" not in plots.available(plain)
    with pytest.raises(PlotUnavailable):
        plots.render(plain, "tube", "png")


# ---------------------------------------------------------------------------- pages
@pytest.fixture(scope="module")
def pages(tmp_path_factory: pytest.TempPathFactory, robust, continuous) -> Iterator[tuple[TestClient, dict[str, str]]]:
    app = create_app(Settings(env="development", data_dir=tmp_path_factory.mktemp("pages"), max_elements=500))
    with TestClient(app, base_url="http://localhost") as client:  # an allowed Host (DLCC_ALLOWED_HOSTS)
        store = app.state.store
        ids = {}
        for name, (job, result) in {"robust": robust, "continuous": continuous}.items():
            row, _ = store.create(job)
            claim = store.claim(row.id, "test-worker")
            assert claim is not None and store.finish(claim, "succeeded", result, None)
            ids[name] = row.id
        yield client, ids


def _kg(v: float) -> str:
    return f"{v:.4g} kg"


def test_the_job_page_shows_robust_and_nominal_capacity_and_the_tube(pages, robust) -> None:
    client, ids = pages
    _, result = robust
    html = client.get(f"/jobs/{ids['robust']}").text
    assert ZOH_WORDS in html
    rho = result["verification"]["max_spectral_radius"]
    assert f"max spectral radius of the sampled loop: {rho:.3f} (&lt; 1: stable)" in html
    robust_kg, bound, nominal = result["robust_dlcc_kg"], result["robust_bound_kg"], result["nominal_dlcc_kg"]
    assert robust_kg < nominal and robust_kg <= bound
    for value in (robust_kg, bound, nominal):
        assert _kg(value) in html
    assert f"{100 * robust_kg / bound:.2f} %" in html
    assert 'id="robust-set"' in html and 'id="plot-tube"' in html
    for sc in result["robust"]["scenarios"]:
        assert sc["case"] in html
    png = client.get(f"/api/v1/jobs/{ids['robust']}/plots/tube.png")
    assert png.status_code == 200 and png.content[:8] == b"\x89PNG\r\n\x1a\n" and len(png.content) > 20_000


def test_a_job_without_uncertainty_has_no_robust_section(pages) -> None:
    client, ids = pages
    html = client.get(f"/jobs/{ids['continuous']}").text
    assert CONTINUOUS_WORDS in html and ZOH_WORDS not in html
    assert 'id="robust-set"' not in html and 'id="plot-tube"' not in html
    assert "Robust capacity" not in html and "Nominal capacity" not in html
    assert client.get(f"/api/v1/jobs/{ids['continuous']}/plots/tube.png").status_code == 409


def test_the_list_shows_the_robust_capacity_and_how_jobs_are_verified(pages, robust) -> None:
    client, ids = pages
    html = client.get("/").text
    assert "Robust capacity" in html and 'id="verified-legend"' in html
    rows = {i: html[html.index(f'data-job-id="{i}"') :].split("</tr>", 1)[0] for i in ids.values()}
    assert _kg(robust[1]["robust_dlcc_kg"]) in rows[ids["robust"]]
    assert 'title="' + ZOH_WORDS + '"' in rows[ids["robust"]]
    assert 'robust-dlcc">–<' in rows[ids["continuous"]]
    assert 'title="verified by a ' not in rows[ids["continuous"]]
    assert CONTINUOUS_WORDS in rows[ids["continuous"]]


# ---------------------------------------------------------------------------- dlcc solve
def _table_text(result: dict[str, Any]) -> str:
    console = Console(width=200, record=True, file=io.StringIO())
    console.print(summary_table(result))
    return console.export_text()


def test_the_cli_table_has_the_robust_rows(robust, continuous) -> None:
    _, result = robust
    text = _table_text(result)
    assert ZOH_WORDS in text
    assert f"{result['verification']['max_spectral_radius']:.3f} (< 1: stable)" in text
    for key in ("nominal_dlcc_kg", "robust_dlcc_kg", "robust_bound_kg"):
        assert _kg(result[key]) in text
    assert f"{100 * result['robust_dlcc_kg'] / result['robust_bound_kg']:.2f} %" in text
    lines = [ln for ln in text.splitlines() if "payload " in ln and "violation" in ln]
    assert len(lines) == len(result["robust"]["scenarios"]) == 8
    for sc, line in zip(result["robust"]["scenarios"], lines, strict=True):
        assert sc["case"] in line and f"error {sc['max_tracking_error']:.4g} rad" in line and "passed" in line
    plain = _table_text(continuous[1])
    assert CONTINUOUS_WORDS in plain and "robust capacity" not in plain
