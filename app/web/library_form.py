"""The guided form's library robots (:mod:`app.solver.robots.library`): choices ``library:<name>``, the
robot entry they stand for, and the paths the guided form offers them (a tool-space move or
waypoints; other paths: paste JSON). Actuators are left out: the solver derives them."""

from __future__ import annotations

from typing import Any

from app.solver.robots.library import ARMS

PREFIX = "library:"
CHOICES = {f"{PREFIX}{a.name}": f"{a.title} ({len(a.joints)} joints, example-robot-data)" for a in ARMS.values()}
TRAJECTORIES = ("point-to-point", "waypoints")


def is_library(choice: str) -> bool:
    return choice.startswith(PREFIX)


def robot(choice: str) -> tuple[dict[str, Any], int]:
    """The job's robot entry and its number of joints (0 for an unknown name: the solver then
    names ``robot.name`` and the choices)."""
    name = choice[len(PREFIX) :]
    arm = ARMS.get(name)
    return {"type": "library", "name": name}, len(arm.joints) if arm else 0


def choice_of(robot_doc: dict[str, Any]) -> str:
    return f"{PREFIX}{robot_doc.get('name', '')}"
