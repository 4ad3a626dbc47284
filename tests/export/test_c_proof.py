"""The exported C library is the verified controller (issue 31, item 2).

For each case the export is compiled with the system ``cc -std=c99 -Wall -Wextra -Werror -O2``
(double and ``-DDLCC_FLOAT=1``), fed the states of the job's own as-deployed verification run
tick by tick, and compared with the solver's law (``GainTable.torque`` with ``D(q)`` from the
independent plant: what the verification evaluated); then the verification is re-run with the
C law in the loop. Cases: the seed harmonic solved on a coarse mesh, the stored robust seed
result (``tests/web/fixtures``), and the UR5 (``full``: its solve takes about a minute).

Bounds: double ``<= 1e-9`` relative to the tick's largest torque; float32 ``<= FLOAT32_BOUND``
relative (measured: 2.1e-5 on the seed arms; the law's error coordinates ``z = x - x_ref``
cancel digits, so the bound is far above float32's 6e-8 rounding), and the float32 loop within
``FLOAT32_LOOP_RAD`` of the verification's tracking error and with its verdict.
"""

from __future__ import annotations

import json
import subprocess
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from app.solver.verify.plants import independent_plant
from tests.export.conftest import Exported, export

ROOT = Path(__file__).resolve().parents[2]
FLOAT32_BOUND = 1e-4  # relative, per tick
FLOAT32_LOOP_RAD = 1e-6  # max tracking error, float32 law in the loop vs the verification's

CASES = {"seed-harmonic": 20, "ur5": 12, "seed-harmonic-robust": None}  # collocation elements; None: stored
PARAMS = [pytest.param(n, marks=pytest.mark.full) if n == "ur5" else n for n in CASES]
TWO_JOINT = [n for n in CASES if n != "ur5"]  # the C is the same for every arm: one run of each build check


def _result(name: str) -> dict[str, Any]:
    if CASES[name] is None:
        return json.loads((ROOT / "tests/web/fixtures" / f"{name}.result.json").read_text())
    from app.solver.pipeline import solve_job

    doc = json.loads((ROOT / "examples" / f"{name}.json").read_text())
    doc["discretization"] = {"elements": CASES[name], "degree": 3, "scheme": "radau"}
    doc["verification"] = {"robustness": False}
    t0 = time.monotonic()
    result = solve_job(doc)
    print(f"{name} solved in {time.monotonic() - t0:.1f} s: {result.get('message')}")
    assert result.get("gains") is not None, result.get("message")
    return result


@pytest.fixture(scope="module", params=PARAMS)
def case(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Exported:
    name = request.param
    return export(name, _result(name), tmp_path_factory.mktemp(name))


def _relative(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b).max(axis=1) / np.maximum(np.abs(b).max(axis=1), 1e-12)))


def test_double_build_equals_the_python_law_tick_by_tick(case: Exported) -> None:
    X, P = case.tick_states(), case.python_torques()
    C = np.array([case.double.law(k, x)[0] for k, x in enumerate(X)])
    rel = _relative(C, P)
    print(f"{case.name}: {len(X)} ticks, double build max relative difference {rel:.3g}")
    assert len(X) >= 100 and rel <= 1e-9


def test_float32_build_within_its_stated_bound(case: Exported) -> None:
    X, P = case.tick_states(), case.python_torques()
    F = np.array([case.single.law(k, x)[0] for k, x in enumerate(X)])
    rel = _relative(F, P)
    print(f"{case.name}: float32 build max relative difference {rel:.3g}, absolute {np.abs(F - P).max():.3g} N m")
    assert 1e-9 < rel <= FLOAT32_BOUND  # really float32 arithmetic, and within the bound


def test_mass_matrix_equals_the_independent_plants(case: Exported) -> None:
    g = case.gains
    plant = independent_plant(g["robot"], actuators=g["actuators"])
    for x in case.tick_states()[:: max(1, len(case.tick_states()) // 25)]:
        q = x[: g["dof"]]
        D = plant.mass_matrix(q, g["payload_kg"])
        assert np.abs(case.double.mass_matrix(q) - D).max() <= 1e-12 * np.abs(D).max()


def test_verification_with_the_c_law_in_the_loop(case: Exported) -> None:
    rate = float(case.gains["rate_hz"])
    ref = case.figures
    assert ref["max_tracking_error"] == pytest.approx(case.result["verification"]["max_tracking_error"], rel=1e-9)
    c = case.verify(case.double.loop_law(rate))
    f = case.verify(case.single.loop_law(rate))
    print(f"{case.name}: verification {ref['max_tracking_error']:.9g} rad passed={ref['passed']}; C double"
          f" {c['max_tracking_error']:.9g}, float32 {f['max_tracking_error']:.9g} rad")  # fmt: skip
    assert c["passed"] == ref["passed"] == case.result["verification"]["passed"]
    assert abs(c["max_tracking_error"] - ref["max_tracking_error"]) <= 1e-6
    assert c["max_torque_violation"] == pytest.approx(ref["max_torque_violation"], abs=1e-6)
    assert f["passed"] == ref["passed"]
    assert abs(f["max_tracking_error"] - ref["max_tracking_error"]) <= FLOAT32_LOOP_RAD


def test_step_adds_the_delay_the_envelope_and_the_end_of_the_table(case: Exported) -> None:
    """dlcc_step against the verification's rules: delay (the table's), the envelope
    (app.solver.robots.actuators.envelope, the verification's) and the end row held."""
    from app.solver.robots.actuators import envelope
    from app.solver.robots.models import actuators_from_spec

    g, lib = case.gains, case.double
    n, rows = g["dof"], len(g["time"])
    X = case.tick_states()
    lib.init()
    prev = None
    for k, x in enumerate(X[:50]):
        tau, flags = lib.step(k, x)
        law = lib.law(k, x)[0]
        expect = law if g["sampled"]["delay"] == 0 or prev is None else prev
        assert np.array_equal(tau, expect) and flags == 0
        prev = law
    # far past the end: the last row, flagged
    tau, flags = lib.law(rows + 500, X[-1])
    assert np.array_equal(tau, lib.law(rows - 1, X[-1])[0]) and flags == 2
    # a speed that puts the torque outside the envelope of the verification's actuators
    acts = actuators_from_spec(g["actuators"])
    x = X[0].copy()
    x[n:] = 50.0
    lib.init()
    tau, flags = lib.step(0, x)
    lo, hi = (np.asarray(v) for v in envelope(acts, x[n:][None, :]))
    outside = bool(np.any((tau > hi[0] + 1e-3) | (tau < lo[0] - 1e-3)))
    assert outside and flags & 1


@pytest.mark.parametrize("case", TWO_JOINT, indirect=True)
def test_example_replays_the_verification_states_under_sanitizers(case: Exported, tmp_path: Path) -> None:
    """example_main.c built with -fsanitize=address,undefined, fed the recorded states on stdin:
    its printed torques are the solver's law's (the desktop replay a user runs first)."""
    d = case.directory
    cmd = ["cc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-O1", "-g", "-fsanitize=address,undefined",
           "-fno-sanitize-recover=all", "-o", str(tmp_path / "example_san"), "dlcc_controller.c", "dlcc_table.c",
           "example_main.c", "-lm"]  # fmt: skip
    subprocess.run(cmd, cwd=d, check=True, capture_output=True, text=True)
    X = case.tick_states()[:300]
    lines = "\n".join(f"{k} " + " ".join(repr(float(v)) for v in x) for k, x in enumerate(X))
    run = subprocess.run([str(tmp_path / "example_san"), "-"], input=lines, capture_output=True, text=True,
                         check=True, timeout=60)  # fmt: skip
    assert run.stderr == ""
    out = np.array([[float(v) for v in line.split()] for line in run.stdout.splitlines()])
    assert out.shape == (len(X), case.gains["dof"] + 2)
    assert np.array_equal(out[:, 0], np.arange(len(X)))
    P = case.python_torques()[: len(X)]
    assert _relative(out[:, 1:-1], P) <= 1e-9


@pytest.mark.parametrize("case", TWO_JOINT, indirect=True)
def test_makefile_builds_both_examples(case: Exported) -> None:
    run = subprocess.run(["make", "-s", "all"], cwd=case.directory, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    ref = subprocess.run(["./example"], cwd=case.directory, capture_output=True, text=True, check=True)
    single = subprocess.run(["./example_f32"], cwd=case.directory, capture_output=True, text=True, check=True)
    a = np.array([[float(v) for v in ln.split()] for ln in ref.stdout.splitlines()])
    b = np.array([[float(v) for v in ln.split()] for ln in single.stdout.splitlines()])
    assert a.shape == b.shape == (len(case.gains["time"]), case.gains["dof"] + 2)
    assert 0 < np.abs(a[:, 1:-1] - b[:, 1:-1]).max() <= FLOAT32_BOUND * np.abs(a[:, 1:-1]).max()
