"""Solved tables of every arm kind deployed as firmware runs them, against the solver's verification.

The seed harmonic example (2R planar arm, path tracking) and the PUMA 560 (URDF arm, point to
point) are solved on a coarse mesh; the table is uploaded to the virtual gateway over a real
pseudo-terminal, its CRC-32 read back, armed and run. The oracle is the solver's own
verification (``app.solver.verify.verification.verify_table``: the independent plant, the table run as
deployed, sampled with the torque held):

* run on the table the device holds (its float32 rows, ``slot_to_document``) with the desired
  motion the table states (start ``x_ref(t0)``, ``q_d`` rows interpolated linearly, the goal its
  last ``q_d`` row), the device's figures must equal the verification's within 1e-6 relative;
* against the job's own figures: the solver exports its rows already rounded to the float32
  values the slot stores (``app.solver.gains.table.as_stored``), so the job verified the table the
  device holds and the device's figures equal the job's within 1e-6 relative too (the slot's
  float32 scalars, payload rating and link parameters, are all that differs);
* the device flags the envelope exactly when the verification's violation exceeds the solver's
  allowance, so a verified table is never flagged.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import pytest

from app.gateway import control_table as ct
from app.gateway.client import GatewayClient
from app.gateway.envelope import envelope_allowance
from app.gateway.virtual import VirtualGateway
from app.solver.robots.actuators import envelope_limit
from app.solver.robots.models import actuators_from_spec
from app.solver.verify.verification import verify_table
from tests.gateway.conftest import table_reference

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
CASES = {"seed-harmonic": 20, "puma560": 10}  # example -> collocation elements (coarse: fast)


# the 6-joint arm is one of the multi-arm runs kept for `make test-all`
PARAMS = [pytest.param(n, marks=pytest.mark.full) if n == "puma560" else n for n in sorted(CASES)]


@pytest.fixture(scope="module", params=PARAMS)
def solved(request: pytest.FixtureRequest) -> tuple[str, dict[str, Any]]:
    from app.solver.pipeline import solve_job

    name = request.param
    doc = json.loads((EXAMPLES / f"{name}.json").read_text())
    doc["discretization"] = {"elements": CASES[name], "degree": 3, "scheme": "radau"}
    doc["verification"] = {"robustness": False}
    t0 = time.monotonic()
    result = solve_job(doc)
    print(f"{name} solved in {time.monotonic() - t0:.1f} s: {result.get('message')}")
    assert result.get("gains") is not None, result.get("message")
    return name, result


def _deploy_and_run(gains: dict[str, Any]) -> tuple[dict[str, Any], Any, bytes]:
    data = ct.encode_slot(gains)
    with VirtualGateway(device_id=1, dof=gains["dof"]) as gw, GatewayClient(gw.port, device_id=1) as c:
        assert gw.port.startswith("/dev/pts/")
        report = c.upload(gains)
        assert report["verified"] and report["armed"] and report["bytes"] == len(data)
        assert report["crc32"] == ct.crc32(data) == c.read_u32(ct.ADDR_SLOT_CRC_COMPUTED)
        assert gw.device.slot_bytes == data and c.status()["state"] == "armed"
        c.run()
        tel = c.wait_run(timeout=120)
        run = gw.device.last_run
    assert tel["state"] == "done", tel
    assert tel["tick"] == len(gains["time"]) - 1 and tel["time"] == pytest.approx(gains["time"][-1], abs=1e-6)
    return tel, run, data


@pytest.mark.slow
def test_deployed_table_figures_equal_the_solvers(solved: tuple[str, dict[str, Any]]) -> None:
    name, result = solved
    gains, job_fig = result["gains"], result["verification"]
    if name == "puma560":
        assert gains["robot"]["type"] == "urdf"  # the URDF arm deploys: the slot carries its model
    tel, run, data = _deploy_and_run(gains)

    held = ct.slot_to_document(ct.decode_slot(data))
    if gains["robot"]["type"] == "urdf":
        assert held["robot"] == gains["robot"]  # the model blob is exact
    else:
        for a, b in zip(held["robot"]["links"], gains["robot"]["links"], strict=True):
            assert a == pytest.approx(b, rel=1e-7)  # float32 link parameters
    fig, _ = verify_table(held, table_reference(held), float(job_fig["tolerance"]))
    err, viol = float(fig["max_tracking_error"]), float(fig["max_torque_violation"])
    job_err = float(job_fig["max_tracking_error"])
    rel = abs(run.worst_tracking_error - err) / err
    rel_job = abs(run.worst_tracking_error - job_err) / job_err
    print(
        f"{name}: worst tracking error device {run.worst_tracking_error:.10g} rad, verification of the "
        f"deployed table {err:.10g} (relative {rel:.2e}), job {job_err:.10g} (relative {rel_job:.2e}); "
        f"torque violation device {run.worst_torque_violation:.6g} N m, verification {viol:.6g}, job "
        f"{job_fig['max_torque_violation']:.6g}; device run {run.wall_s:.2f} s wall"
    )
    assert err > 0 and rel <= 1e-6
    assert tel["worst_tracking_error"] == pytest.approx(err, rel=1e-6)  # the f32 register
    assert run.worst_torque_violation == pytest.approx(viol, rel=1e-6, abs=1e-9)
    # against the job's own figures: the job verified the rows the slot stores (float32 values)
    allowance = envelope_limit(actuators_from_spec(gains["actuators"]))
    assert held["coefficients"] == gains["coefficients"] and held["u_ff"] == gains["u_ff"]
    assert held["x_ref"] == gains["x_ref"] and held["R"] == gains["R"]
    assert rel_job <= 1e-6
    assert run.worst_torque_violation == pytest.approx(float(job_fig["max_torque_violation"]), rel=1e-6, abs=1e-9)

    # one envelope rule: the device flags exactly what the solver does not allow
    slot = ct.decode_slot(data)
    assert envelope_allowance(slot) == pytest.approx(allowance, rel=1e-6)
    assert ("envelope_violated" in tel["flags"]) == (viol > allowance)
    assert ("tolerance_exceeded" in tel["flags"]) == (err > gains["tolerance"])
    if job_fig["passed"]:
        assert "envelope_violated" not in tel["flags"] and "tolerance_exceeded" not in tel["flags"]
    assert "diverged" not in tel["flags"]
