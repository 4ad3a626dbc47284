"""The robot library as the API lists it (``GET /api/v1/robots``): every arm of
:mod:`app.solver.robots.library` with its joints (limits in rad, rad/s, N m) and default tool link.

When the optional extra is missing the listing is empty and says how to install it.
"""

from __future__ import annotations

from functools import lru_cache

from pydantic import BaseModel, Field

from app.solver.errors import SpecError


class LibraryJoint(BaseModel):
    name: str
    lower: float | None = Field(None, description="Position limit (rad); none for continuous joints.")
    upper: float | None = Field(None, description="Position limit (rad).")
    velocity: float | None = Field(None, description="Velocity limit (rad/s).")
    effort: float | None = Field(None, description="Effort limit (N m).")


class LibraryRobot(BaseModel):
    name: str = Field(description="The robot.name of a library job.")
    title: str
    dof: int
    tool_link: str = Field(description="Default tool link (the payload sits at its origin).")
    links: list[str] = Field(description="Links on the chain, root to tool (possible tool_link values).")
    joints: list[LibraryJoint]
    source: str = Field(description="URDF file inside example-robot-data.")


class RobotList(BaseModel):
    installed: bool = Field(description="Whether the optional extra dlcc[robots] is installed.")
    message: str = ""
    robots: list[LibraryRobot] = Field(default_factory=list)


@lru_cache(maxsize=1)
def robot_list() -> RobotList:
    """Every library arm (cached: the URDFs of an installed wheel do not change)."""
    from app.solver.robots.library import ARMS, library_urdf
    from app.solver.robots.urdf_parse import parse_chain

    robots = []
    try:
        for entry in ARMS.values():
            text, joints, tool = library_urdf(entry.name)
            chain = parse_chain(text, joints, tool)
            robots.append(
                LibraryRobot(
                    name=entry.name,
                    title=entry.title,
                    dof=len(chain.joints),
                    tool_link=tool,
                    links=list(chain.chain_links),
                    joints=[
                        LibraryJoint(name=j.name, lower=j.lower, upper=j.upper, velocity=j.velocity, effort=j.effort)
                        for j in chain.joints
                    ],
                    source=entry.file,
                )
            )
    except SpecError as exc:
        return RobotList(installed=False, message=exc.reason)
    return RobotList(installed=True, robots=robots)
