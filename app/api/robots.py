"""``GET /api/v1/robots``: the arms a job can name with ``robot: {"type": "library", ...}``."""

from __future__ import annotations

from fastapi import APIRouter

from app.services.robots import RobotList, robot_list

router = APIRouter(tags=["robots"])


@router.get("/robots", summary="Robot arms by name (example-robot-data)", response_model=RobotList)
def list_robots() -> RobotList:
    """Name, DOF, joint limits and default tool link of every library arm; empty, with the
    install command in ``message``, when the optional extra ``dlcc[robots]`` is missing."""
    return robot_list()
