"""dlcc_step's own rules against the verification's: a computation delay of one tick (the
torque the as-deployed simulation applies on each hold) and the envelope clamp (the solver's
speed-dependent envelope, ``app.solver.robots.actuators.envelope``). The stored robust seed result is
the table (no solve)."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest

from app.export.native import NativeLaw, build
from app.solver.robots.actuators import ENVELOPE_ALLOWANCE, envelope
from app.solver.robots.models import actuators_from_spec
from app.solver.verify.sampled import SUBSTEPS
from tests.export.conftest import Exported, export

FIXTURE = Path(__file__).resolve().parents[1] / "web" / "fixtures" / "seed-harmonic-robust.result.json"


@pytest.fixture(scope="module")
def delayed(tmp_path_factory: pytest.TempPathFactory) -> Exported:
    result = json.loads(FIXTURE.read_text())
    result = copy.deepcopy(result)
    result["gains"]["sampled"]["delay"] = 1
    return export("delay-1", result, tmp_path_factory.mktemp("delay"))


def test_delay_one_tick_is_the_simulations(delayed: Exported) -> None:
    sim, lib = delayed.sim, delayed.double
    assert delayed.figures["delay"] == 1
    X = delayed.tick_states()
    applied = sim.u[1::SUBSTEPS][: len(X)]  # the torque held over each tick's first step
    lib.init()
    C = np.array([lib.step(k, x)[0] for k, x in enumerate(X)])
    scale = np.maximum(np.abs(applied).max(axis=1), 1e-12)
    assert np.max(np.abs(C - applied).max(axis=1) / scale) <= 1e-9
    assert not np.allclose(C[1:], np.array([lib.law(k, x)[0] for k, x in enumerate(X)])[1:], rtol=1e-6)


def test_delay_table_in_the_loop_gives_the_verifications_figures(delayed: Exported) -> None:
    fig = delayed.verify(delayed.double.loop_law(float(delayed.gains["rate_hz"])))
    assert fig["passed"] == delayed.figures["passed"]
    assert abs(fig["max_tracking_error"] - delayed.figures["max_tracking_error"]) <= 1e-6


def test_clamp_build_clips_into_the_solvers_envelope(delayed: Exported) -> None:
    g = delayed.gains
    n = g["dof"]
    lib = NativeLaw(build(delayed.directory, out="libdlcc_clamp.so", extra=("-DDLCC_CLAMP=1",)), n)
    acts = actuators_from_spec(g["actuators"])
    allowance = ENVELOPE_ALLOWANCE * max(a.joint_stall_torque for a in acts)
    x = delayed.tick_states()[0].copy()
    for speed in (0.0, 3.0, -3.0, 40.0, -40.0):
        x[n:] = speed
        lib.init()
        tau, flags = lib.step(0, x)
        raw = lib.law(0, x)[0]
        lo, hi = (np.asarray(v)[0] for v in envelope(acts, x[n:][None, :]))
        assert np.allclose(tau, np.clip(raw, lo, hi), rtol=1e-12, atol=1e-12)
        assert bool(flags & 1) == bool(np.any((raw > hi + allowance) | (raw < lo - allowance)))
    assert flags & 1  # 40 rad/s is far outside the motors' speed range
