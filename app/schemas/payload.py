"""The payload of a job document (``payload``): its body (``payload.com``, ``payload.inertia``,
``payload.shape``), a rigid body given per kg of payload, so that a heavier payload is the same
body scaled in mass (README, "The payload body"), and its mode: the largest mass searched
(``maximize``) or one mass rated (``fixed``)."""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from pydantic import Field, ValidationError, field_validator, model_validator

from app.schemas.fields import Finite, NonNegative, Positive
from app.schemas.fields import Strict as _Strict

# m: the farthest a payload's centre of mass may lie from the tool point (payload.com); farther is
# taken for a unit slip (mm for m) and refused
MAX_PAYLOAD_COM = 2.0
# m: the largest dimension of a payload shape (payload.shape)
MAX_PAYLOAD_SIZE = 10.0
# relative slack of the inertia checks (positive definite, triangle inequality) for rounding
INERTIA_SLACK = 1e-9


# ----------------------------------------------------------------------------- payload body
def inertia_from_six(v: tuple[float, ...] | list[float]) -> list[list[float]]:
    """The symmetric 3x3 inertia of ``(ixx, iyy, izz, ixy, ixz, iyz)`` (products of inertia as
    the off-diagonal entries, the URDF convention: ``I = [[ixx, ixy, ixz], [ixy, iyy, iyz],
    [ixz, iyz, izz]]``)."""
    ixx, iyy, izz, ixy, ixz, iyz = (float(x) for x in v)
    return [[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]


def inertia_problem(v: tuple[float, ...] | list[float]) -> str | None:
    """Why the per-kg inertia ``(ixx, iyy, izz, ixy, ixz, iyz)`` (m^2, about the centre of mass) is
    not that of a physical body, or ``None`` if it is: all zero (a point mass) or symmetric
    positive definite with principal moments obeying the triangle inequality
    ``I1 + I2 >= I3`` (each within :data:`INERTIA_SLACK` of the largest)."""
    import numpy as np

    M = np.asarray(inertia_from_six(v))
    if not np.any(M):
        return None
    eig = np.linalg.eigvalsh(M)
    scale = float(np.abs(eig).max())
    if eig[0] <= INERTIA_SLACK * scale:
        return (
            f"is not positive definite (principal moments {', '.join(f'{e:.4g}' for e in eig)} m^2 per kg): "
            "every principal moment of a body must be > 0 (all zero: a point mass)"
        )
    if eig[0] + eig[1] < eig[2] * (1.0 - INERTIA_SLACK):
        return (
            f"violates the triangle inequality: principal moments {eig[0]:.4g} + {eig[1]:.4g} < {eig[2]:.4g} m^2 "
            "per kg, which no mass distribution has"
        )
    return None


class BoxShape(_Strict):
    """A uniform box centred on ``payload.com``, edges along the tool frame's axes."""

    type: Literal["box"]
    size: tuple[Positive, Positive, Positive] = Field(
        description=f"Edge lengths along the tool frame's x, y, z (m), each > 0 and <= {MAX_PAYLOAD_SIZE:g}."
    )

    @field_validator("size")
    @classmethod
    def _not_huge(cls, v: tuple[float, float, float]) -> tuple[float, float, float]:
        if max(v) > MAX_PAYLOAD_SIZE:
            raise ValueError(f"edge of {max(v):g} m exceeds {MAX_PAYLOAD_SIZE:g} m")
        return v

    def inertia_per_kg(self) -> tuple[float, float, float, float, float, float]:
        """``(ixx, iyy, izz, 0, 0, 0)`` (m^2): ``(b^2 + c^2) / 12`` etc. for edges a, b, c."""
        a, b, c = self.size
        return ((b * b + c * c) / 12.0, (a * a + c * c) / 12.0, (a * a + b * b) / 12.0, 0.0, 0.0, 0.0)


class CylinderShape(_Strict):
    """A uniform solid cylinder centred on ``payload.com``, its axis along the tool frame's z."""

    type: Literal["cylinder"]
    radius: Positive = Field(le=MAX_PAYLOAD_SIZE, description="Radius (m), > 0.")
    length: Positive = Field(le=MAX_PAYLOAD_SIZE, description="Length along the tool frame's z (m), > 0.")

    def inertia_per_kg(self) -> tuple[float, float, float, float, float, float]:
        """``((3 r^2 + l^2) / 12, (3 r^2 + l^2) / 12, r^2 / 2, 0, 0, 0)`` (m^2)."""
        r, length = self.radius, self.length
        side = (3.0 * r * r + length * length) / 12.0
        return (side, side, r * r / 2.0, 0.0, 0.0, 0.0)


class SphereShape(_Strict):
    """A uniform solid sphere centred on ``payload.com``."""

    type: Literal["sphere"]
    radius: Positive = Field(le=MAX_PAYLOAD_SIZE, description="Radius (m), > 0.")

    def inertia_per_kg(self) -> tuple[float, float, float, float, float, float]:
        """``2 r^2 / 5`` (m^2) about every axis."""
        i = 2.0 * self.radius * self.radius / 5.0
        return (i, i, i, 0.0, 0.0, 0.0)


PayloadShape = Annotated[BoxShape | CylinderShape | SphereShape, Field(discriminator="type")]


class PayloadBodySpec(_Strict):
    """A rigid payload body per kg of payload: centre of mass and inertia about it, tool frame.

    ``com`` (m) is measured from the tool point: planar arms ``[x, y]`` in the last link's frame
    (x along the link, y normal to it in the plane; the tool point is the link's far end); urdf and
    library arms ``[x, y, z]`` in the tool link's frame (the tool point is the tool link's origin
    plus ``payload_offset`` / ``tool_offset``). ``inertia`` is about the centre of mass, per kg
    (m^2 = kg m^2 / kg): planar arms a scalar izz (normal to the plane), urdf and library arms
    ``[ixx, iyy, izz, ixy, ixz, iyz]`` in the tool frame's axes. Every inertial parameter of the
    body is then proportional to its mass m_p, so the dynamics stay affine in m_p. Defaults: the
    tool point and no inertia (a point mass)."""

    com: list[Finite] | None = Field(
        None,
        min_length=2,
        max_length=3,
        description="Centre of mass from the tool point (m): planar [x, y] in the last link's frame (x along it); "
        f"urdf/library [x, y, z] in the tool link's frame. At most {MAX_PAYLOAD_COM:g} m away. Default [0, 0(, 0)].",
    )
    inertia: NonNegative | list[Finite] | None = Field(
        None,
        description="Inertia about the centre of mass PER KG of payload (kg m^2 / kg = m^2), tool-frame axes: planar "
        "a scalar izz; urdf/library [ixx, iyy, izz, ixy, ixz, iyz]. Positive definite, triangle inequality; "
        "default 0 (a point mass).",
    )

    @field_validator("com")
    @classmethod
    def _com_plausible(cls, v: list[float] | None) -> list[float] | None:
        if v is not None:
            r = math.sqrt(sum(x * x for x in v))
            if r > MAX_PAYLOAD_COM:
                raise ValueError(
                    f"the centre of mass lies {r:.4g} m from the tool point; at most {MAX_PAYLOAD_COM:g} m is accepted "
                    "(lengths are in metres)"
                )
        return v

    @field_validator("inertia", mode="wrap")
    @classmethod
    def _inertia_form(cls, v: Any, handler: Any) -> Any:
        # one message at payload.inertia instead of one per branch of the union
        try:
            return handler(v)
        except ValidationError:
            if isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v):
                raise ValueError(f"izz per kg must be >= 0 (m^2), got {v:g}") from None
            if isinstance(v, list):
                raise ValueError("expected six finite numbers [ixx, iyy, izz, ixy, ixz, iyz] per kg (m^2)") from None
            raise ValueError(
                "expected a number >= 0 (planar: izz per kg, m^2) or six numbers [ixx, iyy, izz, ixy, ixz, iyz]"
            ) from None

    @field_validator("inertia")
    @classmethod
    def _inertia_physical(cls, v: float | list[float] | None) -> float | list[float] | None:
        if isinstance(v, list):
            if len(v) != 6:
                raise ValueError(f"{len(v)} values given; expected 6: [ixx, iyy, izz, ixy, ixz, iyz] per kg (m^2)")
            why = inertia_problem(v)
            if why is not None:
                raise ValueError(why)
        return v


class PayloadBodyFields(PayloadBodySpec):
    shape: PayloadShape | None = Field(
        None,
        description="Instead of inertia: a uniform box (size [x, y, z]), cylinder (radius, length along tool z) or "
        "sphere (radius), centred on com (m); its per-kg inertia follows in closed form.",
    )

    @model_validator(mode="after")
    def _inertia_or_shape(self) -> PayloadBodyFields:
        if self.shape is not None and self.inertia is not None:
            raise ValueError("give payload.inertia or payload.shape, not both")
        return self

    def has_body(self) -> bool:
        """Whether any body field is given (a non-default body may still be a point)."""
        return self.com is not None or self.inertia is not None or self.shape is not None


# ----------------------------------------------------------------------------- payload mode
class MaximizePayload(PayloadBodyFields):
    mode: Literal["maximize"] = "maximize"
    method: Literal["nlp", "bisection"] = Field("nlp", description="nlp: m_p a decision variable.")
    max_mass: Positive = Field(1000.0, description="Upper bound on the payload searched (kg).")


class FixedPayload(PayloadBodyFields):
    mode: Literal["fixed"]
    mass: NonNegative = Field(le=1e5, description="Payload (kg).")


PayloadSpec = Annotated[MaximizePayload | FixedPayload, Field(discriminator="mode")]
