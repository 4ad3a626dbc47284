"""A model check that crashes answers the caller with a fixed reason, never the exception's
words (they are logged): in the service's own check, so every caller (the API's checker
processes, a page's submit, a study's points) reads the same."""

from __future__ import annotations

import logging
from pathlib import Path

import pytest

import app.solver.problem.build as problem
from app.services import validation
from app.settings import Settings
from tests.api.harness import quick_job


def test_a_crashed_model_check_gives_the_fixed_reason_and_logs_the_words(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    def crash(job: object) -> None:
        raise KeyError("links.secret_internal_name")

    monkeypatch.setattr(problem, "build_problem", crash)
    with caplog.at_level(logging.ERROR, logger="dlcc.services"):
        for settings in (Settings(data_dir=tmp_path, env="test"), None):
            checked = validation.check(quick_job("crash"), settings)
            assert checked.problems == [
                ("(document)", "the document could not be checked (an internal error, logged on the server)")
            ]
    assert "secret_internal_name" in caplog.text
