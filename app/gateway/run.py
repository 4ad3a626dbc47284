"""The controller run of the device model: the slot's law sampled at its tick, the torque held.

The rule is the solver's (:mod:`app.solver.verify.sampled`), so that for the same table the device's
figures equal the verification's:

* controller ticks ``t_k = t0 + k * sample_period`` (the table's rows), ``k = 0 .. T-2``; the run
  ends at the last row's time ``t_(T-1)``, which is reported as tick ``T-1`` without a new torque;
* at tick k the firmware reads the state ``x(t_k)`` and computes ONE torque from row k of its
  own float32 data (:meth:`SlotController.tick_torque`), with ``g(x) = D(q)^-1`` from the plant
  built from the slot's robot model at the slot's payload rating (the controller's knowledge);
* ``delay = 0``: that torque acts on ``[t_k, t_(k+1))``; ``delay = 1``: on ``[t_(k+1), t_(k+2))``,
  and on ``[t_0, t_1)`` the arm gets the tick-0 torque (the controller primed with the initial
  state);
* between ticks the torque is held (zero-order hold) and the plant is integrated by classical
  RK4 with ``substeps`` equal steps per tick (the plant is the open-loop arm under a constant
  torque there: smooth, not stiff);
* the tracking error ``max_k |q_k - q_d,k|`` is measured at every RK4 step point (``q_d`` linearly
  interpolated between the rows, as every time series of the table); ``tracking = "final"``:
  at the end of the run only;
* the envelope (:mod:`app.gateway.envelope`) is checked for the held torque at the speed of every
  step point of its hold, so a tick point is checked with the torque ending and the torque
  starting there.

The initial state is ``x_ref(t0)`` (row 0). Units: s, rad, rad/s, N m.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np

from app.export.native import NativeLaw
from app.export.slot import Slot
from app.gateway.envelope import envelope_violation
from app.gateway.law import SlotController
from app.solver.verify.plants import Plant
from app.solver.verify.sampled import SUBSTEPS, rk4_hold  # the solver's hold rule: RK4 steps per tick, integrator

__all__ = ["SUBSTEPS", "RunResult", "SampledRun", "Tick", "rk4_hold"]
DIVERGED_STATE = 1e6  # rad or rad/s: the simulated arm is declared diverged beyond this


@dataclass
class Tick:
    """What the firmware knows at one controller tick (telemetry)."""

    tick: int
    t: float  # s
    x: np.ndarray  # (2n,) state read at the tick
    torque: np.ndarray  # (n,) N m applied from this tick on (at the end of the run: the last one held)
    worst_tracking_error: float  # rad, so far
    worst_torque_violation: float  # N m, so far
    q_ref: np.ndarray  # (n,) rad, x_ref's position part at row ``tick``
    q_d: np.ndarray  # (n,) rad, the desired path at row ``tick``


@dataclass
class RunResult:
    """What one run recorded, one entry per tick (also mirrored in the telemetry registers)."""

    time: list[float] = field(default_factory=list)
    q: list[list[float]] = field(default_factory=list)
    torque: list[list[float]] = field(default_factory=list)
    worst_tracking_error: float = 0.0
    worst_torque_violation: float = 0.0
    wall_s: float = 0.0
    completed: bool = False
    diverged: bool = False
    law: str = "python"  # what computed the torques: "c" (the compiled export) or "python"


class SampledRun:
    """One run of ``slot`` on ``plant``; iterate :meth:`ticks` to advance it tick by tick and
    read :attr:`result` (filled as it goes)."""

    def __init__(self, slot: Slot, plant: Plant, substeps: int = SUBSTEPS, native: NativeLaw | None = None) -> None:
        if plant.dof != slot.dof:
            raise ValueError(f"the plant has {plant.dof} joints, the slot {slot.dof}")
        self.slot = slot
        self.plant = plant
        self.law = SlotController(slot)
        self.native = native  # the compiled export of the slot (app.gateway.native), else the Python law
        self.substeps = max(1, int(substeps))
        self.q_d = slot.q_d.astype(np.float64)  # row k: the desired path at tick k
        self.final_only = slot.tracking_mode == "final"
        self.result = RunResult(law="c" if native is not None else "python")
        self._worst = 0.0
        self._viol = 0.0

    def _commanded(self, k: int, x: np.ndarray) -> np.ndarray:
        if self.native is not None:
            return self.native.law(k, x)[0]
        n = self.slot.dof
        return self.law.tick_torque(k, x, self.plant.mass_matrix(x[:n], self.slot.payload_kg))

    def _report(self, k: int, x: np.ndarray, tau: np.ndarray) -> Tick:
        n, res = self.slot.dof, self.result
        t = self.slot.t0 + k * self.slot.sample_period
        res.time.append(t)
        res.q.append(x[:n].tolist())
        res.torque.append(tau.tolist())
        res.worst_tracking_error, res.worst_torque_violation = self._worst, self._viol
        q_ref = self.law.x_ref_row(k)[:n]
        return Tick(k, t, x, tau, self._worst, self._viol, q_ref, self.q_d[k])

    def _hold(self, k: int, x: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Integrate over tick k's hold, measuring at every step point; returns x(t_(k+1))."""
        n, K, slot = self.slot.dof, self.substeps, self.slot
        states = rk4_hold(self.plant, slot.payload_kg, x, tau, slot.sample_period / K, K)
        if not self.final_only:
            w = (np.arange(1, K + 1) / K)[:, None]
            q_d = (1.0 - w) * self.q_d[k] + w * self.q_d[k + 1]
            self._worst = max(self._worst, float(np.max(np.abs(states[:, :n] - q_d))))
        self._viol = max(self._viol, envelope_violation(slot, states[:, n:], tau))
        return states[-1].copy()

    def ticks(self) -> Iterator[Tick]:
        """Advance the run; yields each tick's :class:`Tick` before integrating its hold."""
        slot, n, res = self.slot, self.slot.dof, self.result
        last = slot.n_samples - 1
        x = self.law.x_ref_row(0).astype(np.float64).copy()
        pending: np.ndarray | None = None
        tau = np.zeros(n)
        for k in range(last):
            if not self.final_only:
                self._worst = max(self._worst, float(np.max(np.abs(x[:n] - self.q_d[k]))))
            computed = self._commanded(k, x)
            if slot.delay == 0:
                tau = computed
            else:
                tau = computed if pending is None else pending
                pending = computed
            self._viol = max(self._viol, envelope_violation(slot, x[n:], tau))
            yield self._report(k, x, tau)
            x = self._hold(k, x, tau)
            if not np.all(np.isfinite(x)) or float(np.max(np.abs(x))) > DIVERGED_STATE:
                res.diverged = True
                res.worst_tracking_error, res.worst_torque_violation = self._worst, self._viol
                return
        if self.final_only:
            self._worst = float(np.max(np.abs(x[:n] - self.q_d[last])))
        yield self._report(last, x, tau)
        res.completed = True
