"""The study plots: which plot a study gets, and that each draws from a partly finished table
(pending, infeasible and unverified points) and any study name."""

from __future__ import annotations

from datetime import UTC, datetime

import pytest

from app.schemas.study import StudyAxis, StudyPointView, StudyView
from app.web import study_plots
from tests.studies.cases import goal_grid_study

STATUSES = ["succeeded", "infeasible", "running", "succeeded", "queued", "succeeded"]


def _view(paths: list[str], values: list[list], name: str = "s") -> StudyView:
    points = []
    for i, combo in enumerate(values):
        status = STATUSES[i % len(STATUSES)]
        cap = 1.0 + 0.1 * i if status == "succeeded" and i % 4 else None
        bound = 1.2 + 0.1 * i if status == "succeeded" else (0.0 if status == "infeasible" else None)
        points.append(StudyPointView(index=i, values=dict(zip(paths, combo, strict=True)), job_id=f"j{i}",
                                     status=status, dlcc_kg=cap, open_loop_dlcc_kg=bound))  # fmt: skip
    now = datetime.now(UTC)
    return StudyView(id=name, name=name, status="running", done=0, total=len(points), counts={},
                     axes=[StudyAxis(path=p, values=[0]) for p in paths], created_at=now, updated_at=now,
                     points=points)  # fmt: skip


def test_each_kind_of_study_gets_its_plot_and_draws() -> None:
    base = goal_grid_study()["base"]
    curve = _view(["trajectory.duration"], [[0.4 + 0.2 * i] for i in range(12)], name="cost $5 $x^2")
    goals = _view(list(study_plots.GOAL_AXES), [[x, y] for x in (-0.5, 0.0, 0.5) for y in (0.5, 1.0, 1.5)])
    grid = _view(["tolerance", "trajectory.duration"], [[t, d] for t in (0.1, 0.2) for d in (1, 2, 3)])
    assert [study_plots.kind(v, base) for v in (curve, goals, grid)] == ["curve", "map", "grid"]
    for view in (curve, goals, grid):
        png = study_plots.render(view, base)
        assert png.startswith(b"\x89PNG") and len(png) > 10_000


def test_a_study_over_text_values_has_no_plot() -> None:
    view = _view(["trajectory.elbow"], [["positive"], ["negative"]])
    assert study_plots.kind(view, {}) is None
    with pytest.raises(study_plots.NoPlot):
        study_plots.render(view, {})
