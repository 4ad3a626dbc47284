"""Request examples shown in the OpenAPI document."""

from __future__ import annotations

from typing import Any

SEED_DOCUMENT: dict[str, Any] = {
    "name": "seed arm, polynomial path",
    "robot": {
        "type": "planar",
        "links": [
            {"length": 1.0, "com": 0.5, "mass": 2.0, "inertia": 0.166},
            {"length": 1.0, "com": 0.5, "mass": 2.0, "inertia": 0.166},
        ],
        "gravity": 9.81,
    },
    "actuators": [
        {"stall_torque": 50.0, "no_load_speed": 5.6},
        {"stall_torque": 50.0, "no_load_speed": 5.6},
    ],
    "trajectory": {"type": "expression", "joints": ["t**2", "1 - t**2"], "duration": 1.0},
    "tolerance": 0.1,
    "final_state": "free",
    "weights": {"Q": 0.1, "R": 1.0},
    "controller": {"type": "hjb-galerkin"},
    "payload": {"mode": "maximize"},
    "discretization": {"elements": 40, "degree": 3, "scheme": "radau"},
}

SEED_HARMONIC_SMALL: dict[str, Any] = {
    **{
        k: v
        for k, v in SEED_DOCUMENT.items()
        if k not in ("controller", "trajectory", "discretization", "name")
    },
    "name": "seed arm, harmonic path (quick)",
    "trajectory": {
        "type": "harmonic",
        "joints": [{"amplitude": 1, "frequency": 1}, {"amplitude": 1, "frequency": 1, "phase": 1.5707963}],
        "duration": 1,
    },
    "discretization": {"elements": 10, "degree": 3},
}

JOB_EXAMPLES: dict[str, dict[str, Any]] = {
    "seed": {
        "summary": "Seed arm, polynomial path (README, 'Reproducing the paper')",
        "description": "The paper's Table I arm on the path t^2, 1 - t^2 with the paper's HJB-Galerkin law.",
        "value": SEED_DOCUMENT,
    },
    "seed-harmonic-quick": {
        "summary": "Seed arm, harmonic path, coarse grid (seconds)",
        "description": "Default (verified) controller, 10 elements: a quick job.",
        "value": SEED_HARMONIC_SMALL,
    },
}
