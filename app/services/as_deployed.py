"""How a job was verified, and its robust capacity, in words and rows (reads result documents only).

Shared by the pages (:mod:`app.web.explain`, the templates) and the ``dlcc solve`` summary table
(:mod:`app.cli.solve`), so this module imports nothing from FastAPI or the database.

- :func:`verified_how`: "verified as deployed at 1 kHz (zero-order hold)" from the result's
  ``verification.rate_hz`` (Hz), ``hold`` (``"zoh"`` or ``"continuous"``) and ``delay`` (ticks);
  "verified by a continuous-time check (diagnostic)" when the law was evaluated at every instant.
- :func:`spectral_words`: the largest spectral radius of the sampled error dynamics (dimensionless;
  below 1 means the sampled loop contracts the error at every tick of the table).
- :func:`capacities`: nominal and robust capacity (kg) side by side, with robust / robust bound.
- :func:`scenario_rows`: one row per plant of the uncertainty set (case, worst error in rad,
  worst torque violation in N m, passed).
"""

from __future__ import annotations

from typing import Any

from app.schemas.result import ResultDocument, is_verified, read_summary
from app.schemas.robust import RobustScenario
from app.schemas.verification import Figures, figures_of


def rate_words(rate_hz: Any) -> str:
    """A controller rate for reading: ``1 kHz``, ``2.5 kHz``, ``500 Hz``."""
    rate = float(rate_hz)
    if rate >= 1000.0:
        return f"{rate / 1000.0:g} kHz"
    return f"{rate:g} Hz"


def check_how(ver: Figures) -> str | None:
    """How the controller was run in verification, e.g. ``as deployed at 1 kHz (zero-order hold)``;
    None for a result that does not say (written before verification was done as deployed)."""
    fig = figures_of(ver)
    if fig is None:
        return None
    if fig.hold == "continuous":
        return "continuous-time check (diagnostic)"
    if fig.hold != "zoh" or fig.rate_hz is None:
        return None
    extra = ", +1 tick delay" if (fig.delay or 0) == 1 else ""
    return f"as deployed at {rate_words(fig.rate_hz)} (zero-order hold{extra})"


def verified_how(ver: Figures) -> str | None:
    """``verified as deployed at 1 kHz (zero-order hold)`` (or ``... +1 tick delay``), or
    ``verified by a continuous-time check (diagnostic)``; None when the result does not say how."""
    how = check_how(ver)
    if how is None:
        return None
    return f"verified by a {how}" if how.startswith("continuous") else f"verified {how}"


def controller_how(doc: dict[str, Any] | None) -> str | None:
    """:func:`check_how` from a job document's ``controller`` (the list page has documents, not
    results); the schema defaults apply: 1000 Hz, zero-order hold, no delay."""
    ctrl = (doc or {}).get("controller") or {}
    return check_how(
        {"hold": ctrl.get("hold", "zoh"), "rate_hz": ctrl.get("rate_hz", 1000.0), "delay": ctrl.get("delay", 0)}
    )


def spectral_words(ver: Figures) -> str | None:
    """``max spectral radius of the sampled loop: 0.997 (< 1: stable)``; None when not reported."""
    fig = figures_of(ver)
    rho = None if fig is None else fig.max_spectral_radius
    if rho is None:
        return None
    verdict = "< 1: stable" if rho < 1.0 else ">= 1: not stable as sampled"
    return f"max spectral radius of the sampled loop: {rho:.3f} ({verdict})"


def capacities(result: ResultDocument | dict[str, Any] | None) -> dict[str, float | None] | None:
    """``{"nominal_kg", "robust_kg", "robust_bound_kg", "ratio"}`` (kg, kg, kg, robust / bound) of a
    job run with an ``uncertainty`` set; None for a job without one (or a malformed document)."""
    r = result if isinstance(result, ResultDocument) else read_summary(result)
    if r is None or (r.robust is None and r.robust_dlcc_kg is None):
        return None
    robust, bound = r.robust_dlcc_kg, r.robust_bound_kg
    return {
        "nominal_kg": r.nominal_dlcc_kg,
        "robust_kg": robust,
        "robust_bound_kg": bound,
        "ratio": robust / bound if robust is not None and bound else None,
    }


def scenario_rows(result: ResultDocument | dict[str, Any] | None) -> list[RobustScenario]:
    """The plants of the uncertainty set as verified: ``case``, ``payload_kg`` (real payload, kg),
    ``max_tracking_error`` (rad), ``max_torque_violation`` (N m), ``max_spectral_radius``, ``passed``."""
    r = result if isinstance(result, ResultDocument) else read_summary(result)
    return list(r.robust.scenarios) if r is not None and r.robust is not None else []


# The helpers the templates call (registered by :mod:`app.web.routes`).
TEMPLATE_GLOBALS = {
    "is_verified": is_verified,
    "verified_how": verified_how,
    "check_how": check_how,
    "controller_how": controller_how,
    "spectral_words": spectral_words,
    "capacities": capacities,
    "scenario_rows": scenario_rows,
}
