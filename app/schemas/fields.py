"""Field types and the base models shared by the schemas: strict (the job document) and open (the result)."""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field

# strict: JSON numbers only (no booleans, no numeric strings); ints are accepted as floats.
Finite = Annotated[float, Field(allow_inf_nan=False, strict=True)]
Positive = Annotated[float, Field(gt=0, allow_inf_nan=False, strict=True)]
NonNegative = Annotated[float, Field(ge=0, allow_inf_nan=False, strict=True)]
StrictInt = Annotated[int, Field(strict=True)]
# a point or direction in 3-D (m, or m/s^2 for gravity, or rad for roll, pitch, yaw)
Vec3 = tuple[Finite, Finite, Finite]


class Strict(BaseModel):
    """Unknown keys are refused (a misspelt field is an error, never silently ignored)."""

    model_config = ConfigDict(extra="forbid")


class Open(BaseModel):
    """Typed fields plus whatever else the solver reports (kept on the wire, never dropped)."""

    model_config = ConfigDict(extra="allow", populate_by_name=True)
