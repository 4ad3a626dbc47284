"""Issue 14, item 2: a transcription built for one job is reused by the next job of the same
process when they differ only in what reaches the NLP through its bounds, and the reused one
gives the same capacities as a fresh build (compared with a build in an emptied cache)."""

from __future__ import annotations

import copy
import json
from pathlib import Path

from app.solver.nlp import cache
from app.solver.pipeline import solve
from tests.api.harness import quick_job

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def _doc(tolerance: float) -> dict:
    doc = quick_job("cache")
    doc["tolerance"] = tolerance
    doc["discretization"] = {"elements": 8, "degree": 3}
    return doc


def test_a_tolerance_study_reuses_one_transcription_with_the_fresh_numbers() -> None:
    cache.clear()
    fresh = {}
    for tol in (0.1, 0.15):
        cache.clear()
        fresh[tol] = solve(_doc(tol))
    cache.clear()
    reused = {tol: solve(_doc(tol)) for tol in (0.1, 0.15, 0.1)}
    assert cache.stats()["builds"] == 1 and cache.stats()["hits"] == 2
    for tol, r in reused.items():
        assert r.status == fresh[tol].status == "succeeded"
        assert r.bounds.open_loop_dlcc_kg == fresh[tol].bounds.open_loop_dlcc_kg  # same iterates
        assert r.dlcc_kg == fresh[tol].dlcc_kg
    assert fresh[0.15].bounds.open_loop_dlcc_kg > fresh[0.1].bounds.open_loop_dlcc_kg * 1.01  # the bounds did change


def test_a_different_motion_builds_its_own_transcription() -> None:
    cache.clear()
    a = _doc(0.1)
    b = copy.deepcopy(a)
    b["trajectory"]["duration"] = 1.5
    solve(a)
    solve(b)
    assert cache.stats()["builds"] == 2 and cache.stats()["hits"] == 0


def _iterations(result) -> list[tuple[str, int]]:
    return [(s.stage, s.iterations) for s in result.stages]


def test_a_second_identical_job_takes_the_iterations_of_a_fresh_build() -> None:
    """Issue 27, item 3: the cached transcription comes back with the previous job's refinement
    points; the second job must still pose the NLPs of a fresh build (the oracle: a run in an
    emptied cache), so it takes no more iterations than the first and finds the same numbers."""
    doc = json.loads((EXAMPLES / "seed-harmonic.json").read_text())
    cache.clear()
    first = solve(doc)
    (tr,) = cache._entries.values()
    assert len(tr.extra_hold_times) > 0  # the first job refined: the reuse below is the warm case
    second = solve(doc)
    assert cache.stats()["hits"] == 1
    cache.clear()
    fresh = solve(doc)
    assert first.status == second.status == fresh.status == "succeeded"
    assert sum(i for _, i in _iterations(second)) <= sum(i for _, i in _iterations(first))
    assert _iterations(second) == _iterations(fresh)
    assert second.dlcc_kg == fresh.dlcc_kg and second.bounds.open_loop_dlcc_kg == fresh.bounds.open_loop_dlcc_kg
