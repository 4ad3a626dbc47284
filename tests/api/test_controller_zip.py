"""``GET /api/v1/jobs/{id}/controller.zip`` (issue 31): the C99 library of a stored, verified
result, with the gain table's token rules; an unverified controller is a 409 with the reason
unless ``?force=true``; the job page links it only for a verified controller. The archive is
compiled with the system ``cc`` and its law compared with the solver's at the verification's
own initial state and perturbations of it."""

from __future__ import annotations

import copy
import io
import json
import re
import zipfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from app.export.native import NativeLaw, build, compiler
from app.main import create_app
from app.solver.gains.table import GainTable
from app.solver.verify.sampled import controller_law
from tests.api.harness import AUTH
from tests.api.security_app import settings_for

FIXTURES = Path(__file__).resolve().parents[1] / "web" / "fixtures"


@pytest.fixture(scope="module")
def service(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[TestClient, dict[str, str], dict[str, Any]]]:
    job = json.loads((FIXTURES / "seed-harmonic-robust.job.json").read_text())
    result = json.loads((FIXTURES / "seed-harmonic-robust.result.json").read_text())
    failed = copy.deepcopy(result)
    failed["verification"]["passed"] = False
    failed["verification"]["max_tracking_error"] = 0.2
    app = create_app(settings_for(tmp_path_factory.mktemp("zip"), protect_reads=True))
    with TestClient(app, base_url="http://localhost") as client:
        store = app.state.store
        ids = {}
        for name, res in {"verified": result, "unverified": failed}.items():
            row, _ = store.create({**job, "name": name})
            claim = store.claim(row.id, "test-worker")
            assert claim is not None and store.finish(claim, "succeeded", res, None)
            ids[name] = row.id
        yield client, ids, result


def _members(body: bytes) -> dict[str, str]:
    with zipfile.ZipFile(io.BytesIO(body)) as z:
        return {name.split("/", 1)[1]: z.read(name).decode() for name in z.namelist()}


def test_the_archive_compiles_to_the_verified_law(service: Any, tmp_path: Path) -> None:
    client, ids, result = service
    r = client.get(f"/api/v1/jobs/{ids['verified']}/controller.zip", headers=AUTH)
    assert r.status_code == 200, r.text
    assert r.headers["content-type"] == "application/zip"
    assert f'filename="controller-{ids["verified"]}.zip"' in r.headers["content-disposition"]
    files = _members(r.content)
    assert set(files) == {"dlcc_controller.h", "dlcc_controller.c", "dlcc_table.c", "example_main.c", "Makefile"}
    assert "#define DLCC_FORCED 0" in files["dlcc_controller.h"]
    if compiler() is None:
        pytest.skip("no C compiler (cc) on this machine")
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    gains = result["gains"]
    lib = NativeLaw(build(tmp_path), gains["dof"])
    table = GainTable.from_document(gains)
    law = controller_law(table)
    rng = np.random.default_rng(7)
    x_ref = np.asarray(gains["x_ref"])
    for k in (0, 1, 250, 999, 1000):
        x = x_ref[k] + rng.normal(scale=0.02, size=2 * gains["dof"])
        expect = law(k / table.rate_hz, x)
        assert np.abs(lib.law(k, x)[0] - expect).max() <= 1e-9 * np.abs(expect).max()
    again = client.get(f"/api/v1/jobs/{ids['verified']}/controller.zip", headers=AUTH)
    assert again.content == r.content  # rendered once, streamed from the file


def test_the_gain_tables_token_rules(service: Any) -> None:
    client, ids, _ = service
    for path in ("gains", "controller.zip"):
        assert client.get(f"/api/v1/jobs/{ids['verified']}/{path}").status_code == 401
        bad = {"Authorization": "Bearer not-the-token-at-all-but-long-enough-to-be-one"}
        assert client.get(f"/api/v1/jobs/{ids['verified']}/{path}", headers=bad).status_code == 401
    missing = "/api/v1/jobs/00000000-0000-0000-0000-000000000000/controller.zip"
    assert client.get(missing, headers=AUTH).status_code == 404


def test_an_unverified_controller_is_refused_unless_forced(service: Any) -> None:
    client, ids, _ = service
    url = f"/api/v1/jobs/{ids['unverified']}/controller.zip"
    r = client.get(url, headers=AUTH)
    assert r.status_code == 409, r.text
    detail = r.json()["detail"]
    assert "did not pass verification" in detail and "0.2 rad" in detail and "force=true" in detail
    forced = client.get(url, params={"force": "true"}, headers=AUTH)
    assert forced.status_code == 200
    header = _members(forced.content)["dlcc_controller.h"]
    assert "#define DLCC_FORCED 1" in header and "EXPORTED UNVERIFIED" in header and "0.2 rad" in header
    assert client.get(url, params={"force": "maybe"}, headers=AUTH).status_code == 422


def test_the_job_page_links_the_archive_of_a_verified_controller_only(tmp_path: Path) -> None:
    job = json.loads((FIXTURES / "seed-harmonic-robust.job.json").read_text())
    app = create_app(settings_for(tmp_path, env="development"))
    with TestClient(app, base_url="http://localhost") as client:
        store = app.state.store
        result = json.loads((FIXTURES / "seed-harmonic-robust.result.json").read_text())
        row, _ = store.create(job)
        claim = store.claim(row.id, "test-worker")
        assert claim is not None and store.finish(claim, "succeeded", result, None)
        page = client.get(f"/jobs/{row.id}").text
        link = re.search(r'<a id="dl-controller-zip"[^>]*href="([^"]+)"', page)
        assert link and link.group(1) == f"/api/v1/jobs/{row.id}/controller.zip"
        result["verification"]["passed"] = False
        row2, _ = store.create({**job, "name": "unverified"})
        claim = store.claim(row2.id, "test-worker")
        assert claim is not None and store.finish(claim, "succeeded", result, None)
        assert 'id="dl-controller-zip"' not in client.get(f"/jobs/{row2.id}").text
        r = client.get(link.group(1))
        assert r.status_code == 200 and r.content[:2] == b"PK"
