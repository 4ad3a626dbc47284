"""Service limits at validation (issue 13, items 1, 2, 8): documents that would exhaust memory or
CPU are refused before any model is built, each with the field to change named."""

from __future__ import annotations

import copy
import time
from pathlib import Path
from typing import Any

import pytest

from app.services.validation import check, check_document
from app.settings import Settings
from tests.api.harness import small_job

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def fields(doc: dict[str, Any], settings: Settings) -> dict[str, str]:
    """{field: its reasons joined by ' | '}"""
    out: dict[str, str] = {}
    for name, reason in check_document(doc, settings):
        out[name] = f"{out[name]} | {reason}" if name in out else reason
    return out


@pytest.fixture
def limits(tmp_path: Path) -> Settings:
    return Settings(data_dir=tmp_path)


def test_a_60_million_row_table_is_refused_at_rate_hz(limits: Settings) -> None:
    doc = small_job()
    doc["controller"] = {"type": "open-loop", "rate_hz": 100_000}
    doc["trajectory"]["duration"] = 600
    got = fields(doc, Settings(data_dir=limits.data_dir, max_rate_hz=100_000))
    # 100 kHz x 600 s, both ends sampled
    assert "60000001 gain-table rows" in got["controller.rate_hz"]


def test_the_default_rate_over_the_longest_duration_still_fits(limits: Settings) -> None:
    doc = small_job()
    doc["controller"] = {"type": "open-loop", "rate_hz": 1000}
    doc["trajectory"]["duration"] = 600
    assert fields(doc, limits) == {}


def test_rate_above_the_service_limit_is_refused(limits: Settings) -> None:
    doc = small_job()
    doc["controller"] = {"type": "open-loop", "rate_hz": 50_000}
    assert "50000 Hz; this service accepts at most 20000 Hz" in fields(doc, limits)["controller.rate_hz"]


def test_a_result_too_large_is_refused_before_solving(limits: Settings) -> None:
    doc = small_job()
    doc["controller"] = {"type": "hjb-tracking", "rate_hz": 1000}
    doc["trajectory"]["duration"] = 100
    # measured: a 1001-row tracking result of this arm is 523 kB of JSON (gains 374 kB);
    # 100001 rows then need about 37 MB for the gains alone
    small = Settings(data_dir=limits.data_dir, max_result_bytes=30 * 2**20)
    assert "MiB" in fields(doc, small)["controller.rate_hz"]
    assert fields(doc, Settings(data_dir=limits.data_dir, max_result_bytes=60 * 2**20)) == {}


def test_720k_nlp_variables_are_refused_naming_the_mesh(limits: Settings) -> None:
    doc = small_job()
    doc["robot"]["links"] = [copy.deepcopy(doc["robot"]["links"][0]) for _ in range(12)]
    doc["actuators"] = [copy.deepcopy(doc["actuators"][0]) for _ in range(12)]
    doc["trajectory"]["joints"] = [{"amplitude": 0.1, "frequency": 1} for _ in range(12)]
    doc["discretization"] = {"elements": 2000, "degree": 9}
    got = fields(doc, Settings(data_dir=limits.data_dir, max_collocation_points=10**6))
    # states 2n at N(K+1) points and torques n at NK points: 2000*10*24 + 2000*9*12 + 1
    assert "about 696001 NLP variables" in got["discretization.elements"]


def test_degree_and_elements_x_degree_have_service_limits(limits: Settings) -> None:
    doc = small_job()
    doc["discretization"] = {"elements": 1000, "degree": 9}
    strict = Settings(data_dir=limits.data_dir, max_degree=5)
    got = fields(doc, strict)
    assert "degree 9; this service accepts at most 5" == got["discretization.degree"]
    assert "9000 collocation points" in fields(doc, limits)["discretization.elements"]


def test_max_links_applies_to_presets_and_urdf(limits: Settings) -> None:
    preset = {**small_job(), "robot": {"type": "preset", "name": "seed-2r"}}
    preset.pop("actuators")
    one_link = Settings(data_dir=limits.data_dir, max_links=1)
    assert "at most 1" in fields(preset, one_link)["robot.name"]
    urdf = __import__("json").loads((EXAMPLES / "ur5.json").read_text())
    got = fields(urdf, Settings(data_dir=limits.data_dir, max_links=5))
    assert got["robot.joints"] == "6 moving joints; this service accepts at most 5"
    # fixed frames count too, up to 4 <link>s per allowed moving link
    urdf["robot"]["urdf"] = urdf["robot"]["urdf"].replace(
        "</robot>", "".join(f'<link name="frame{i}"/>' for i in range(30)) + "</robot>"
    )
    links = urdf["robot"]["urdf"].count("<link ")
    got = fields(urdf, Settings(data_dir=limits.data_dir, max_links=6))
    assert got["robot.urdf"] == f"the URDF declares {links} links; this service accepts at most 24"


def test_time_limit_attempts_and_parameters_have_service_limits(limits: Settings) -> None:
    doc = small_job()
    doc["time_limit"] = 86_400
    doc["controller"] = {"type": "hjb-tracking", "max_attempts": 10}
    doc["payload"] = {"mode": "maximize", "method": "bisection", "max_mass": 1000}
    got = fields(doc, limits)
    assert "86400 s per solve" in got["time_limit"]
    # 1 + 2 x 10 stages, each bisected: 1 + ceil(log2 1000) + 1 + ceil(log2 1e4) = 26 solves
    assert "up to 546 NLP solves" in got["payload.method"]
    expr = {**small_job(), "trajectory": {"type": "expression", "joints": ["t", "t"], "duration": 1}}
    expr["trajectory"]["parameters"] = {f"p{i}": 1.0 for i in range(65)}
    assert "65 parameters" in fields(expr, limits)["trajectory.parameters"]


def test_ik_work_is_capped_before_any_ik_runs(limits: Settings) -> None:
    """The 12-joint, 40-waypoint case of issue 13 took 33 s to check: refused at once now."""
    urdf = __import__("json").loads((EXAMPLES / "ur5.json").read_text())
    n = len(urdf["robot"]["joints"])
    urdf["trajectory"] = {
        "type": "waypoints",
        "space": "tool",
        "times": [float(i) for i in range(40)],
        "points": [[0.4, 0.1 * (i % 3), 0.3] for i in range(40)],
    }
    tight = Settings(data_dir=limits.data_dir, max_ik_work=100_000)
    t0 = time.monotonic()
    got = fields(urdf, tight)
    elapsed = time.monotonic() - t0
    # (9 starts for the first target + 39 x 5) x 100 n evaluations x n joints
    expected = (9 + 39 * 5) * 100 * n * n
    assert f"up to {expected} units" in got["trajectory.points"]
    assert elapsed < 2.0
    assert check(urdf, tight).job is not None


def test_the_default_ik_cap_refuses_the_33_second_case_and_keeps_a_six_joint_path() -> None:
    from app.solver.robots.spatial_ik import ik_work

    assert ik_work(12, 40) > Settings().max_ik_work  # 12 joints, 40 tool waypoints: 33 s to check
    assert ik_work(6, 20) <= Settings().max_ik_work
    assert ik_work(6, 2, point_to_point=True) == 18 * 100 * 36
