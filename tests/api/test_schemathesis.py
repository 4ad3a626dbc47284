"""Property-based fuzzing of the OpenAPI document with schemathesis against a real server.

No generated request (schema-valid or not, sent with the token) may produce a 5xx, and
responses must match the documented status codes, content types and schemas. At least 2000
cases are generated in total (positive and negative modes over every operation, the pages'
form and script routes included: those are sent with a page session, its CSRF token and the
API token, so that the fuzzing reaches past the page checks).
(schemathesis' pytest plugin does not support pytest 9, so hypothesis drives the strategies.)
"""

from __future__ import annotations

import os
import re
import time
from collections.abc import Iterator
from typing import Any

import httpx
import pytest
import schemathesis
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis.errors import Unsatisfiable
from schemathesis import GenerationMode
from schemathesis.checks import (
    content_type_conformance,
    not_a_server_error,
    response_schema_conformance,
    status_code_conformance,
)

from tests.api.harness import API, AUTH, TOKEN, Service

pytestmark = pytest.mark.full  # make test-all only: fuzzing

CSRF = re.compile(r'name="dlcc-csrf" content="([0-9a-f]+)"')

EXAMPLES = int(os.environ.get("DLCC_SCHEMATHESIS_EXAMPLES", "50"))
# Accepted job documents are checked in full (IK, model build: up to seconds each): fewer of them.
EXPENSIVE = {"POST /api/v1/jobs": max(1, EXAMPLES // 4)}
MIN_CASES = 2000


@pytest.fixture(scope="module")
def fuzz_service(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Service]:
    svc = Service(tmp_path_factory.mktemp("fuzz"), max_elements=200)
    svc.start_api()
    yield svc
    svc.stop()


def _page_session(svc: Service) -> tuple[dict[str, str], dict[str, str]]:
    """A browser's session cookie, and the headers our page scripts send with it."""
    r = httpx.get(f"{svc.base}/", timeout=30)
    csrf = CSRF.search(r.text)
    assert csrf is not None
    cookies = {"dlcc_session": r.cookies["dlcc_session"]}
    return cookies, {**AUTH, "X-DLCC-Page": "1", "X-DLCC-CSRF": csrf.group(1), "X-DLCC-Token": TOKEN}


def _operations(svc: Service) -> list:
    schema = schemathesis.openapi.from_url(f"{svc.base}{API}/openapi.json")
    return [r.ok() for r in schema.get_all_operations()]


@pytest.mark.slow
def test_openapi_fuzzing_finds_no_server_errors(fuzz_service: Service) -> None:
    ops = _operations(fuzz_service)
    assert len(ops) >= 20 and any(op.label == "POST /submit" for op in ops)
    cookies, headers = _page_session(fuzz_service)
    csrf = headers["X-DLCC-CSRF"]
    counted: list[str] = []
    checks = [
        not_a_server_error,
        status_code_conformance,
        content_type_conformance,
        response_schema_conformance,
    ]
    for op in ops:
        for mode in (GenerationMode.POSITIVE, GenerationMode.NEGATIVE):

            @settings(
                max_examples=EXPENSIVE.get(op.label, EXAMPLES),
                deadline=None,
                suppress_health_check=list(HealthCheck),
                phases=[Phase.explicit, Phase.generate],
                derandomize=True,
                database=None,
            )
            @given(case=op.as_strategy(generation_mode=mode))
            def run(case: Any) -> None:  # a schemathesis Case
                counted.append(case.operation.label)
                if case.operation.label == "POST /submit" and isinstance(case.body, dict):
                    case.body = {**case.body, "csrf": csrf, "token": TOKEN}
                response = case.call(base_url=fuzz_service.base, headers=headers, cookies=cookies, timeout=30)
                case.validate_response(response, checks=checks)

            started = time.perf_counter()
            try:
                run()
            except Unsatisfiable:  # nothing to negate (no parameters, e.g. /health)
                assert mode == GenerationMode.NEGATIVE, op.label
            print(f"{op.label} {mode.value}: {time.perf_counter() - started:.1f} s", flush=True)
    assert len(counted) >= MIN_CASES or EXAMPLES < 50, f"only {len(counted)} cases"
    print(f"schemathesis: {len(counted)} cases over {len(ops)} operations")
    assert "Traceback" not in fuzz_service.log("api.log")
