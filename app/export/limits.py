"""What may be exported: the verification gate and the size limits of the C table."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from app.schemas.result import ResultDocument

MAX_ROWS = 100_000  # table rows (ticks)
MAX_BYTES = 1 << 20  # bytes of the const table arrays (flash on a microcontroller)


class ExportRefused(ValueError):
    """An export the rules refuse; ``field`` names what is wrong, ``reason`` why."""

    def __init__(self, field: str, reason: str) -> None:
        super().__init__(f"{field}: {reason}")
        self.field = field
        self.reason = reason


@dataclass(frozen=True)
class Limits:
    """Largest table accepted: ``max_rows`` rows, ``max_bytes`` bytes of const arrays."""

    max_rows: int = MAX_ROWS
    max_bytes: int = MAX_BYTES


def require_gains(result: dict[str, Any]) -> dict[str, Any]:
    """The gain table of ``result``; :class:`ExportRefused` naming ``gains`` when it has none."""
    if not isinstance(result.get("gains"), dict) or not result["gains"]:
        raise ExportRefused("gains", f"the result ({result.get('status', 'no status')}) has no gain table to export")
    return result["gains"]


def unverified_reason(result: dict[str, Any]) -> str | None:
    """Why ``result`` (a ``dlcc-result/1`` document, or its summary without ``gains`` and
    ``series``) must not be exported unforced, or ``None`` when its controller passed the
    independent verification (:attr:`ResultDocument.verified`)."""
    try:
        doc = ResultDocument.from_json({k: v for k, v in result.items() if k not in ("gains", "series")})
    except ValueError:
        return "the result document is not a well-formed dlcc-result/1"
    if doc.verified:
        return None
    status = doc.status.value if hasattr(doc.status, "value") else str(doc.status)
    if status != "succeeded":
        return f"the job {status}: {doc.message or 'no controller was verified'}"
    v = doc.verification
    if v is None:
        return "the controller was not verified"
    parts = [f"worst tracking error {v.max_tracking_error} rad (tolerance {v.tolerance})",
             f"torque violation {v.max_torque_violation} N m",
             f"spectral radius {v.max_spectral_radius}"]  # fmt: skip
    return "the controller did not pass verification: " + ", ".join(parts) + (f"; {v.message}" if v.message else "")


def check_size(rows: int, table_bytes: int, limits: Limits) -> None:
    """Raise :class:`ExportRefused` naming the field when the table is over ``limits``."""
    if rows > limits.max_rows:
        raise ExportRefused("gains.time", f"{rows} rows exceed the limit of {limits.max_rows} (--max-rows)")
    if table_bytes > limits.max_bytes:
        raise ExportRefused(
            "gains.coefficients",
            f"the table needs {table_bytes} bytes, over the limit of {limits.max_bytes} (--max-bytes)",
        )
