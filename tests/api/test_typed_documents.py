"""The typed documents carry the result exactly: the seed quick open-loop job solved by a real
worker behind a real API process answers, on ``/result`` and ``/gains``, the document the solver
builds in process for the same job, field by field (none lost, none added, no value changed;
only the wall-clock seconds differ), and the pydantic models read that JSON and write it back
unchanged."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest

from app.schemas import GainTableDocument, ResultDocument, Series
from app.solver.gains.table import GainTable
from app.solver.pipeline import solve_job
from tests.api.harness import AUTH, Service, quick_job

pytestmark = pytest.mark.slow
CLOCK = {"solve_seconds", "verify_seconds", "seconds", "function_seconds", "kkt_seconds"}  # wall-clock figures of a run


def differences(a: Any, b: Any, path: str = "") -> list[str]:
    """Every field where ``b`` differs from ``a``: added, lost, or another value or JSON type."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = [f"lost {path}.{k}" for k in a.keys() - b.keys()] + [f"added {path}.{k}" for k in b.keys() - a.keys()]
        for k in a.keys() & b.keys():
            if k not in CLOCK:
                out += differences(a[k], b[k], f"{path}.{k}")
        return out
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"length {path}: {len(a)} != {len(b)}"]
        return [d for i, (x, y) in enumerate(zip(a, b, strict=True)) for d in differences(x, y, f"{path}.{i}")]
    same = a == b and type(a) is type(b)
    return [] if same else [f"changed {path}: {a!r} != {b!r}"]


@pytest.fixture(scope="module")
def solved(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[dict[str, Any], dict[str, Any]]]:
    """(the API's result JSON, the API's gain table JSON) of the quick job."""
    svc = Service(tmp_path_factory.mktemp("typed"), max_elements=500)
    svc.start_api()
    svc.start_worker()
    try:
        with svc.client() as c:
            job = svc.submit(c, quick_job("typed documents"))
            svc.wait_status(c, job["id"], {"succeeded", "failed", "infeasible"}, timeout=180)
            result = c.get(f"/jobs/{job['id']}/result", headers=AUTH)
            gains = c.get(f"/jobs/{job['id']}/gains", headers=AUTH)
        assert result.status_code == 200 and gains.status_code == 200, (result.text[:500], gains.text[:500])
        yield result.json(), gains.json()
    finally:
        svc.stop()


def test_the_api_answers_the_solvers_document_field_by_field(solved: tuple[dict[str, Any], dict[str, Any]]) -> None:
    api, api_gains = solved
    mine = solve_job(quick_job("typed documents"))
    assert api["status"] == mine["status"] == "succeeded"
    assert differences(mine, api) == []
    assert isinstance(api["solve_seconds"], float) and isinstance(api["verification"]["max_tracking_error"], float)
    assert differences(mine["gains"], api_gains) == []  # /gains is the result's table, unchanged
    # the table as the solver's own writer builds it, without the pydantic model in between
    assert differences(GainTable.from_document(api_gains).to_document(), api_gains) == []


def test_the_models_read_and_write_the_document_unchanged(solved: tuple[dict[str, Any], dict[str, Any]]) -> None:
    api, api_gains = solved
    doc = ResultDocument.from_json(api)
    assert doc.to_json() == api  # clock figures included: nothing rounded or reordered away
    assert differences(api, doc.to_json()) == []
    table = GainTableDocument.model_validate(api_gains)
    assert differences(api_gains, table.document()) == []
    # read by attribute, the same numbers as the JSON
    assert doc.verification is not None and doc.gains is not None and isinstance(doc.series, Series)
    assert doc.verification.max_tracking_error == api["verification"]["max_tracking_error"]
    assert doc.verification.hold == "zoh" and doc.verification.rate_hz == 1000.0
    assert table.coefficients == api_gains["coefficients"] and len(table.coefficients) == len(table.time)
    assert all(len(row) == len(table.basis) for row in table.coefficients)
    assert table.sampled is not None and table.sampled.rate_hz == table.rate_hz == 1000.0
    assert len(doc.series.q) == len(doc.series.time) and len(doc.series.q[0]) == table.dof == 2
    assert doc.verified is (doc.verification.passed and doc.status == "succeeded")
