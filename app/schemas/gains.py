"""Pydantic model of the gain table document (format ``dlcc-gain-table/1``; README, "The gain
table"; ``GET /api/v1/jobs/{id}/gains``, the result's ``gains``): the exported controller,
complete on its own. The law and its sign convention are in :mod:`app.solver.gains`, which
builds the document (:meth:`GainTable.to_document`) and reads it back.

Units: time s, torques N m, angles rad, speeds rad/s, ``R`` 1/(N m)^2, rates Hz, payload kg.
Time series have one row per sample of ``time`` (``T`` rows, uniform at ``rate_hz``).
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, Field


class _Closed(BaseModel):
    model_config = ConfigDict(extra="forbid")


class SampledLoop(_Closed):
    """How the arm runs the table: sampled at ``rate_hz``, the torque held between ticks."""

    rate_hz: float = Field(1000.0, description="Rate of the law (Hz).")
    hold: str = Field("zoh", description="'zoh' (torque held between ticks) or 'continuous' (diagnostic).")
    delay: int = Field(0, description="Computation delay (ticks, 0 or 1).")
    max_spectral_radius: float | None = Field(
        None, description="Largest spectral radius of the sampled error dynamics over the table; null if not computed."
    )
    feedback_design: str = Field("", description="How P(t) was obtained, e.g. 'riccati-sweep'.")
    rule: str = Field("", description="The sampling rule, in words.")


class GainTableUnits(_Closed):
    time: str
    u_ff: str
    x_ref: str
    q_d: str
    R: str
    tolerance: str


class GainTableDocument(_Closed):
    """The gain table: ``u = u_ff(t) + sign * 1/2 * R^-1 * g(x)^T * sum_j c_j(t) dphi_j/dz``."""

    format: str = Field("dlcc-gain-table/1", description="Document format.")
    controller: str = Field("", description="Controller family, e.g. 'hjb-tracking', 'open-loop'.")
    law: str = Field("", description="The control law, in words.")
    dof: int = Field(description="Number of joints n.")
    coordinates: str = Field(description="'state' (z = x) or 'error' (z = x - x_ref(t)).")
    sign: float = Field(description="+1 (the paper's law) or -1 (value-function coefficients).")
    R: list[list[float]] = Field(description="Torque weight (n x n, 1/(N m)^2).")
    basis: list[list[int]] = Field(description="Exponents of each monomial phi_j over z (2n each).")
    basis_names: list[str] | None = Field(None, description="The monomials in words, e.g. 'z1*z3'.")
    reaches_torque: list[bool] | None = Field(None, description="Per basis function: whether it moves the torque.")
    rate_hz: float = Field(1000.0, description="Sample rate of the table and of the law (Hz).")
    sampled: SampledLoop | None = None
    interpolation: str = Field("linear", description="Between samples: 'linear'; the end rows hold outside.")
    time: list[float] = Field(description="Sample times (s), T rows.")
    coefficients: list[list[float]] = Field(description="c_j(t): T rows of one coefficient per basis function.")
    u_ff: list[list[float]] = Field(description="Feedforward torque (N m): T rows of n.")
    x_ref: list[list[float]] = Field(description="Reference state (rad, rad/s): T rows of 2n.")
    payload_kg: float = Field(description="Payload the table was designed for (kg).")
    q_d: list[list[float]] | None = Field(None, description="Desired path (rad), T rows of n; for monitoring only.")
    tolerance: float | None = Field(None, description="Tracking tolerance the table was verified against (rad).")
    tracking: str = Field("path", description="'path': |q - q_d| at all times; 'final': at the last sample only.")
    robot: dict[str, Any] = Field(description="The robot document the law's g(x) uses (open: every robot type).")
    actuators: list[dict[str, Any]] = Field(description="One actuator document per joint (stall torque N m, ...).")
    units: GainTableUnits | None = None

    def document(self) -> dict[str, Any]:
        """The wire form (JSON-compatible dict), as :meth:`GainTable.to_document` built it."""
        return self.model_dump(mode="json")
