"""The study plots: which plot a study gets, and that each draws from a partly finished table
(pending, infeasible and unverified points) and any study name."""

from __future__ import annotations

from datetime import UTC, datetime

import pytest

from app.schemas.study import StudyAxis, StudyPointView, StudyView, axis_label, is_load_diagram
from app.web import study_plots
from tests.studies.cases import goal_grid_study

STATUSES = ["succeeded", "infeasible", "running", "succeeded", "queued", "succeeded"]


def _view(paths: list[str], values: list[list], name: str = "s", binding: list[list[str]] | None = None) -> StudyView:
    points = []
    for i, combo in enumerate(values):
        status = STATUSES[i % len(STATUSES)]
        cap = 1.0 + 0.1 * i if status == "succeeded" and i % 4 else None
        bound = 1.2 + 0.1 * i if status == "succeeded" else (0.0 if status == "infeasible" else None)
        binds = binding[i] if binding else []
        points.append(StudyPointView(index=i, values=dict(zip(paths, combo, strict=True)), job_id=f"j{i}",
                                     status=status, dlcc_kg=cap, open_loop_dlcc_kg=bound, binding=binds))  # fmt: skip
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


def test_a_load_diagram_names_its_offset_axis_and_marks_what_binds() -> None:
    """Issue 26, item 2: an axis over the payload's centre of mass is labelled in words with its
    unit, and each point's bound is marked by the main limit that binds there (one legend entry
    per limit)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    assert axis_label("payload.com.0") == "payload centre of mass along tool x (m)"
    assert axis_label("payload.com.2") == "payload centre of mass along tool z (m)"
    assert axis_label("trajectory.duration") == "trajectory.duration"
    assert is_load_diagram(["payload.com.0", "payload.com.1"]) and not is_load_diagram(["payload.com.0", "tolerance"])
    binds = [["torque upper limit joint 1"]] * 3 + [["torque upper limit joint 2", "tracking tolerance joint 1"]] * 3
    view = _view(["payload.com.0"], [[0.1 * i] for i in range(6)], name="ld", binding=binds)
    assert study_plots.kind(view, {}) == "curve" and study_plots.render(view, {}).startswith(b"\x89PNG")
    fig = Figure()
    FigureCanvasAgg(fig)
    study_plots._curve(fig, view, {})
    ax = fig.axes[0]
    assert ax.get_xlabel() == "payload centre of mass along tool x (m)"
    assert "load diagram, capacity vs" in ax.get_title()
    labels = ax.get_legend_handles_labels()[1]
    # points 0, 3 and 5 succeeded and are marked; the others are infeasible or pending
    assert "binds: torque upper limit joint 1" in labels and "binds: torque upper limit joint 2" in labels
    assert not any("tracking" in t for t in labels)  # only each point's main limit


def test_a_long_study_name_keeps_the_title_inside_the_figure() -> None:
    """A study named after a long job (the UR5 gripper box's load diagram) gets a title of at most
    two lines whose drawn extent lies inside the figure, and what the plot shows stays whole."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    name = ("load diagram: UR5 with a gripper box (0.2 x 0.15 x 0.1 m, centre of mass 0.1 m along the "
            "flange axis), joint friction (stated estimate), 8 N m flange moment rating, joint-space "
            "harmonic path, 1.5 s")  # fmt: skip
    view = _view(["payload.com.2"], [[0.05 * i] for i in range(6)], name=name)
    for short in (name, "ld"):
        view.name = short
        fig = Figure(figsize=(8.0, 4.8), dpi=100)
        canvas = FigureCanvasAgg(fig)
        study_plots._curve(fig, view, {})
        fig.tight_layout()
        canvas.draw()
        title = fig.axes[0].title
        box = title.get_window_extent(canvas.get_renderer())
        assert box.x0 >= 0 and box.x1 <= fig.bbox.width and box.y1 <= fig.bbox.height, (short[:10], box)
        assert title.get_text().count("\n") <= 1
        assert title.get_text().replace("\n", " ").endswith("capacity vs payload centre of mass along tool z")
    assert "…" in study_plots._title(view.model_copy(update={"name": name}), "capacity")


def test_an_unchanged_study_is_drawn_once() -> None:
    """Issue 28, item 12: polling clients get the drawing of the same table state back (the same
    bytes object, no new render); a point that ends makes a new drawing."""
    view = _view(["trajectory.duration"], [[0.4 + 0.2 * i] for i in range(6)], name="cached")
    first = study_plots.render(view, {})
    assert study_plots.render(view, {}) is first
    points = list(view.points)
    points[2] = StudyPointView.model_validate(
        {**points[2].model_dump(), "status": "succeeded", "dlcc_kg": 1.5, "open_loop_dlcc_kg": 1.6}
    )
    ended = view.model_copy(update={"points": points})
    again = study_plots.render(ended, {})
    assert again is not first and again != first
