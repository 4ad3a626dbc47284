"""Library robots on the pages: the guided form builds a library job the solver accepts, and a
solved spatial job draws the arm in two projections whose points are the arm's own kinematics."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from app.services.validation import check_document
from app.settings import Settings
from app.solver.errors import SpecError
from app.web import forms, plots

try:
    from app.solver.robots.library import robots_dir

    robots_dir()
except SpecError:  # pragma: no cover - the extra is part of dev
    pytest.skip("example-robot-data (dlcc[robots]) is not installed", allow_module_level=True)

ROOT = Path(__file__).resolve().parents[2]


def _guided(choice: str, kind: str) -> dict[str, str]:
    values = forms.values_from_document(forms.default_document())
    values.update({"robot_choice": choice, "trajectory.type": kind, "trajectory.duration": "1", "tolerance": "0.05"})
    values["final_state"] = ""
    values.update(
        {
            f"traj.point-to-point.{k}.{i}": str(x)
            for k, p in (("start", (0.3, 0, 0.3)), ("goal", (0.3, 0.2, 0.35)))
            for i, x in enumerate(p)
        }
    )
    values.update({"traj.waypoints.space": "tool", "traj.waypoints.times": "0, 0.5, 1"})
    values["traj.waypoints.points"] = "0.3, 0, 0.3\n0.3, 0.1, 0.33\n0.3, 0.2, 0.35"
    return values


@pytest.mark.parametrize("kind", ["point-to-point", "waypoints"])
def test_guided_form_builds_a_library_job_the_solver_accepts(kind: str) -> None:
    assert "library:z1" in forms.ROBOT_CHOICES and "library:panda" in forms.ROBOT_CHOICES
    read = forms.document_from_guided(_guided("library:z1", kind))
    assert read.errors == {}, read.errors
    doc = read.document
    assert doc["robot"] == {"type": "library", "name": "z1"} and "actuators" not in doc
    if kind == "point-to-point":
        assert doc["trajectory"]["start"] == [0.3, 0.0, 0.3] and doc["trajectory"]["goal"] == [0.3, 0.2, 0.35]
    assert check_document(doc, Settings()) == []
    back = forms.values_from_document(doc)
    assert back["mode"] == "guided" and back["robot_choice"] == "library:z1"
    assert forms.document_from_guided(back).document["robot"] == doc["robot"]


def test_guided_form_refuses_joint_paths_for_library_robots() -> None:
    read = forms.document_from_guided(_guided("library:ur5", "harmonic"))
    assert "trajectory.type" in read.errors


@pytest.mark.full  # make test-all only: a library arm solved and drawn
def test_arm_3d_projections_of_a_solved_library_job() -> None:
    from app.solver.pipeline import solve_job
    from app.solver.robots.models import arm_from_spec

    doc = json.loads(json.dumps(forms.document_from_guided(_guided("library:z1", "point-to-point")).document))
    doc["controller"] = {"type": "open-loop"}
    doc["discretization"] = {"elements": 8, "degree": 3}
    doc["verification"] = {"robustness": False}
    result = solve_job(doc)
    assert result["status"] == "succeeded", result["message"]
    assert "spatial" in plots.available(result)
    png = plots.render(result, "spatial", "png")
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    assert (int.from_bytes(png[16:20], "big"), int.from_bytes(png[20:24], "big")) == plots.pixel_size("spatial")
    svg = plots.render(result, "spatial", "svg").decode()
    assert "top view (x-y)" in svg and "side view (x-z)" in svg
    # the drawn tool path is the simulated one, and the arm's last point is the tool at t = 0
    arm = arm_from_spec(result["gains"]["robot"])
    q0 = np.asarray(result["series"]["q"][0])
    assert np.allclose(arm.link_points(q0)[-1], result["series"]["tool_xyz"][0], atol=1e-9)
    assert "spatial" not in plots.available({"series": {"time": [0, 1], "tool_xy": [[0, 0], [1, 1]]}})
