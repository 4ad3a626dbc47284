"""Fast checks without a browser or server: the form <-> document round trip, error placement,
result wording, and that every plot renders (PNG and SVG) from a small synthetic result."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import pytest

from app.services.validation import check_document
from app.settings import Settings
from app.web import explain, forms, plot_overlay, plots
from app.web.plot_data import PlotUnavailable


@pytest.mark.parametrize("name", sorted(forms.examples()))
def test_every_example_round_trips_through_the_guided_form(name: str) -> None:
    doc = forms.examples()[name]
    values = forms.values_from_document(doc)
    if values["mode"] == "json":  # beyond the guided form: the JSON box holds the document
        assert json.loads(values["document"]) == doc
        return
    read = forms.document_from_guided(values)
    assert read.errors == {}, read.errors
    assert check_document(read.document, Settings()) == []
    got = read.document
    assert got["robot"] == doc["robot"]
    assert got["trajectory"]["type"] == doc["trajectory"]["type"]
    assert got["tolerance"] == doc["tolerance"]
    assert got["discretization"]["elements"] == doc["discretization"]["elements"]


def test_unreadable_fields_are_reported_by_form_field() -> None:
    values = forms.values_from_document(forms.default_document())
    values["traj.harmonic.joints.0.amplitude"] = "one"
    values["discretization.elements"] = "2.5"
    values["tolerance"] = ""
    read = forms.document_from_guided(values)
    assert read.document is not None  # still checked, so every other problem is named too
    assert read.document["trajectory"]["joints"][0].get("amplitude") is None
    assert "not a number" in read.errors["traj.harmonic.joints.0.amplitude"][0]
    assert "whole number" in read.errors["discretization.elements"][0]
    assert "required" in read.errors["tolerance"][0]


@pytest.mark.parametrize(
    "key", ["traj.harmonic.joints.0.amplitude", "traj.harmonic.joints.1.phase", "robot.gravity"]
)
def test_a_cleared_field_is_an_error_not_a_silent_default(key: str) -> None:
    values = forms.values_from_document(forms.default_document())
    values["robot_choice"] = "planar"
    values[key] = ""
    read = forms.document_from_guided(values)
    assert read.errors.get(key) == ["required: enter a number"], read.errors


def test_fix_n_fields_counts_fields() -> None:
    guided = {"tolerance": ["must be > 0"], "trajectory.duration": ["required", "too long"]}
    assert forms.problem_count(guided) == 2
    pasted = {"document": ["tolerance: must be > 0", "robot.links.0.mass: must be >= 0", "tolerance: again"]}
    assert forms.problem_count(pasted) == 2
    assert forms.problem_count({"document": ["not valid JSON: Expecting value at line 1, column 2"]}) == 1


def test_document_errors_land_next_to_their_field() -> None:
    known = forms.known_fields()
    form = {"mode": "guided", "trajectory.type": "harmonic", "robot_choice": "planar"}
    assert forms.field_for("robot.links.0.mass", form, known) == "robot.links.0.mass"
    assert forms.field_for("trajectory.joints.1.frequency", form, known) == "traj.harmonic.joints.1.frequency"
    assert forms.field_for("trajectory.joints", form, known).startswith("traj.harmonic.joints.0")
    assert forms.field_for("trajectory.duration", form, known) == "trajectory.duration"
    assert forms.field_for("robot.links.1", form, known) == "robot.links.1.com"
    assert forms.field_for("(document)", form, known) == "form"
    assert forms.field_for("tolerance", {**form, "mode": "json"}, known) == "document"


def test_json_syntax_errors_say_where() -> None:
    read = forms.document_from_json('{"robot": [1,\n')
    assert read.document is None and "line 2" in read.errors["document"][0]
    assert forms.document_from_json("[1]").errors["document"] == ["the job document must be a JSON object"]


def _result(n_time: int = 41) -> dict[str, Any]:
    t = [i / (n_time - 1) for i in range(n_time)]
    q = [[math.sin(x), math.cos(x)] for x in t]
    qd = [[math.cos(x), -math.sin(x)] for x in t]
    tool = [[math.cos(a) + math.cos(a + b), math.sin(a) + math.sin(a + b)] for a, b in q]
    basis = [[2, 0, 0, 0], [1, 1, 0, 0], [0, 2, 0, 0], [1, 0, 1, 0], [0, 0, 2, 0], [0, 0, 0, 2]]
    return {
        "status": "succeeded",
        "controller": "hjb-tracking",
        "payload_mode": "maximize",
        "dlcc_kg": 1.5,
        "ratio_to_open_loop": 0.95,
        "bounds": {"open_loop_dlcc_kg": 1.58, "static_dlcc_kg": 1.0},
        "verification": {
            "max_tracking_error": 0.09,
            "max_torque_violation": 0.0,
            "passed": True,
            "tolerance": 0.1,
            "torque_limit": 0.005,
            "robustness": [
                {"case": "payload +5%", "max_tracking_error": 0.11, "max_torque_violation": 1.0, "passed": False}
            ],
        },
        "series": {
            "time": t,
            "q": q,
            "qdot": qd,
            "q_d": q,
            "qdot_d": qd,
            "q_ref": None,
            "torque": [[10.0, -5.0]] * n_time,
            "torque_min": [[-50.0, -50.0]] * n_time,
            "torque_max": [[50.0, 50.0]] * n_time,
            "tool_xy": tool,
            "tool_xy_d": tool,
        },
        "gains": {
            "controller": "hjb-tracking",
            "coordinates": "error",
            "dof": 2,
            "basis": basis,
            "basis_names": ["z1^2", "z1*z2", "z2^2", "z1*z3", "z3^2", "z4^2"],
            "reaches_torque": [False, False, False, True, True, True],
            "time": t,
            "coefficients": [[float(j) for j in range(6)]] * n_time,
            "u_ff": [[1.0, 2.0]] * n_time,
            "robot": {
                "type": "planar",
                "gravity": 9.81,
                "links": [{"length": 1.0, "com": 0.5, "mass": 2.0, "inertia": 0.166}] * 2,
            },
        },
        "binding": [{"constraint": "torque upper limit", "joint": 1, "from": 0.1, "to": 0.9}],
    }


# spatial: test_arms_3d; robust (the error tube over an uncertainty set): test_as_deployed_pages
@pytest.mark.parametrize("name", [n for n, p in plots.PLOTS.items() if p.needs not in ("spatial", "robust")])
def test_every_plot_renders_png_and_svg(name: str) -> None:
    result = _result()
    assert name in plots.available(result)
    png = plots.render(result, name, "png")
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    width = int.from_bytes(png[16:20], "big")
    assert (width, int.from_bytes(png[20:24], "big")) == plots.pixel_size(name) and width >= 1000
    assert b"<svg" in plots.render(result, name, "svg")[:1000]


@pytest.mark.parametrize("name", sorted(plot_overlay.OVERLAYS))
def test_overlay_draws_every_job_on_one_chart_with_its_label(name: str) -> None:
    names = ["fast path", "slow path", "heavy"]
    jobs = []
    for k, label in enumerate(names):
        r = _result(21 + 10 * k)
        r["series"]["torque"] = [[10.0 + k, -5.0 - k]] * len(r["series"]["time"])
        jobs.append((label, r))
    svg = plot_overlay.render_overlay(jobs, name, "svg").decode()
    assert svg.count("<svg") == 1  # one figure
    series = {m.split("-")[1] for m in re.findall(r'id="(job-\d+-[a-z0-9-]+)"', svg)}
    assert series == {"0", "1", "2"}, series  # one labelled series per job
    legend = re.findall(r"<text[^>]*>([^<]*)</text>|<!-- ([^>]*) -->", svg)
    words = " ".join(a or b for a, b in legend)
    assert all(label in words for label in names), words
    png = plot_overlay.render_overlay(jobs, name, "png")
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    size = (int.from_bytes(png[16:20], "big"), int.from_bytes(png[20:24], "big"))
    assert size == plot_overlay.pixel_size(name, names)  # what the compare page's img tag states


def test_overlay_labels_tell_repeated_names_apart() -> None:
    ids = ["aaaaaaaa-1", "bbbbbbbb-2", "cccccccc-3"]
    assert plot_overlay.labels(["seed", "seed", ""], ids) == ["seed (aaaaaaaa)", "seed (bbbbbbbb)", "cccccccc"]
    long = ["seed arm, harmonic path, continuous-time controller " + end for end in ("A", "B")]
    got = plot_overlay.labels(long, ids[:2])  # the same once cut: told apart by their ids
    assert got == ["seed arm, harmonic path… (aaaaaaaa)", "seed arm, harmonic path… (bbbbbbbb)"]


@pytest.mark.parametrize(
    ("name", "label"),
    [
        ("seed arm, harmonic (quick)", "seed arm, harmonic (quick)"),
        ("seed arm, polynomial path, a rather long job name", "seed arm, polynomial path, a rather…"),
        ("sweep of the seed arm's tolerance [tolerance=0.1]", "sweep of the seed a… [tolerance=0.1]"),
        (
            "tolerance and duration sweep of the seed arm [tolerance=0.1, trajectory.duration=1.2]",
            "…[tolerance=0.1, duration=1.2]",
        ),
    ],
)
def test_long_job_names_are_cut_with_an_ellipsis_keeping_a_study_points_values(name: str, label: str) -> None:
    assert plot_overlay.short_label(name) == label
    assert len(label) <= plot_overlay.LABEL_CHARS


@pytest.mark.parametrize("chars", [4, 20, 36, -36])  # -36: 36 of the widest letter, W
@pytest.mark.parametrize("jobs", [1, 3, 6])
@pytest.mark.parametrize("name", ["path", "angles"])
def test_the_overlay_legend_fits_below_the_panels_in_the_columns_chosen(name: str, jobs: int, chars: int) -> None:
    """The one legend as matplotlib lays it out (the renderer's measure of its text) lies inside
    the figure and below every axes with its labels; three jobs share one row (of the 11 in wide
    joint plots even at LABEL_CHARS characters each)."""
    labels = [f"{k} {'Wide names 0.1 ' * 3}"[:chars] if chars > 0 else f"{k}" + "W" * -chars for k in range(jobs)]
    result = _result()
    fig = plot_overlay.overlay_figure([(label, result) for label in labels], name)
    renderer = fig.canvas.get_renderer()
    (legend,) = fig.legends
    assert not any(ax.get_legend() for ax in fig.axes)  # one legend per figure
    box = legend.get_window_extent(renderer)
    assert 0 <= box.x0 and box.x1 <= fig.bbox.x1 and 0 <= box.y0, (box, fig.bbox)
    for ax in fig.axes:  # the axes' tight box: its data area, tick labels and axis labels
        assert box.y1 <= ax.get_tightbbox(renderer).y0, (box, ax.get_tightbbox(renderer))
    entries = jobs + (name == "path")
    rows = -(-entries // legend._ncols)
    if entries <= 3 and 0 < chars and (chars <= 20 or name == "angles"):
        assert rows == 1, (legend._ncols, entries)
    assert legend._ncols == -(-entries // rows)  # rows balanced: none holds two fewer than another
    assert [t.get_text() for t in legend.get_texts()] == labels + (["base"] if name == "path" else [])


def test_velocity_plot_title_says_angular_velocities() -> None:
    title = _title_text("velocities")
    assert title.startswith("Joint angular velocities:") and "velocitys" not in title, title
    assert _title_text("angles").startswith("Joint angles:")


def _title_text(name: str) -> str:
    """The figure's suptitle as drawn (text, not glyph paths)."""
    from matplotlib.figure import Figure

    fig = Figure()
    plots.PLOTS[name].draw(fig, _result())
    return fig.get_suptitle()


def test_plots_are_cached_once(tmp_path: Path) -> None:
    result = _result()
    p = plots.cached_plot(tmp_path, "job-1", result, "error", "png")
    stamp = p.stat().st_mtime_ns
    assert plots.cached_plot(tmp_path, "job-1", {}, "error", "png") == p  # served from the cache
    assert p.stat().st_mtime_ns == stamp and p.parent == tmp_path / "plots" / "job-1"


def test_results_without_series_have_no_plots() -> None:
    assert plots.available({"status": "infeasible", "series": None, "gains": None, "verification": None}) == []
    with pytest.raises(PlotUnavailable):
        plots.render({"series": None}, "path")


def test_verdicts_in_words() -> None:
    ok = explain.verdict("succeeded", _result(), None)
    assert ok["tone"] == "ok" and "1.5 kg" in ok["title"]
    inf = explain.verdict(
        "infeasible",
        {
            "status": "infeasible",
            "infeasibility": {
                "reason": "joint 1 needs 104 N m",
                "binding": [
                    {
                        "constraint": "torque upper limit",
                        "joint": 1,
                        "time": 0.0,
                        "needed_torque": 104.4,
                        "limit": 41.07,
                        "excess": 63.4,
                    }
                ],
            },
        },
        None,
    )
    assert inf["tone"] == "bad" and any("t = 0.000 s" in d and "joint 1" in d for d in inf["details"])
    assert explain.verdict("failed", None, "worker died")["details"] == ["worker died"]
    assert explain.binding_words(_result()["binding"]) == [
        "joint 1, torque upper limit active from t = 0.100 s to 0.900 s"
    ]


def test_every_plot_renders_for_a_urdf_job() -> None:
    """URDF arms are spatial: the path plot draws the x-y projection (it crashed on 3-D points)."""
    import json as _json
    from pathlib import Path as _Path

    from app.solver.pipeline import solve_job
    from app.web.plots import available, render

    root = _Path(__file__).resolve().parents[2]
    doc = _json.loads((root / "examples" / "seed-harmonic.json").read_text())
    doc["robot"] = {
        "type": "urdf",
        "urdf": (root / "examples" / "urdf" / "seed2r.urdf").read_text(),
        "joints": ["shoulder", "elbow"],
        "tool": "tool",
        "gravity": [0.0, -9.81, 0.0],
    }
    doc["actuators"] = [{"stall_torque": 50.0, "no_load_speed": 5.6}] * 2
    doc["discretization"]["elements"] = 10
    doc["verification"] = {"robustness": False}
    result = solve_job(doc)
    assert result["status"] == "succeeded"
    names = available(result)
    assert "path" in names
    for name in names:
        png = render(result, name, "png")
        assert png[:8] == b"\x89PNG\r\n\x1a\n"
