"""Documents that are slow to check but pass the service limits (the attack benchmark and the
hardening tests share them): a 12-joint URDF arm with tool-space waypoints, each point a
numerical IK solve at validation."""

from __future__ import annotations

import math
from typing import Any


def chain_urdf(joints: int = 12, length: float = 0.2) -> str:
    """A serial chain of ``joints`` revolute joints (axes alternating z, y), links ``length`` m
    along x, 1 kg each, plus a fixed ``tool0``."""
    parts = ['<?xml version="1.0"?>', '<robot name="chain">', '  <link name="base"/>']
    parent = "base"
    for i in range(1, joints + 1):
        axis = "0 0 1" if i % 2 else "0 1 0"
        offset = "0 0 0" if i == 1 else f"{length} 0 0"
        parts += [
            f'  <joint name="j{i}" type="revolute"><parent link="{parent}"/><child link="l{i}"/>',
            f'    <origin xyz="{offset}" rpy="0 0 0"/><axis xyz="{axis}"/>',
            '    <limit lower="-3.1" upper="3.1" effort="500" velocity="6"/></joint>',
            f'  <link name="l{i}"><inertial><origin xyz="{length / 2} 0 0" rpy="0 0 0"/><mass value="1"/>',
            '    <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.004" iyz="0" izz="0.004"/></inertial></link>',
        ]
        parent = f"l{i}"
    parts += [
        f'  <joint name="tool_joint" type="fixed"><parent link="{parent}"/><child link="tool0"/>',
        f'    <origin xyz="{length} 0 0" rpy="0 0 0"/></joint>',
        '  <link name="tool0"/>',
        "</robot>",
    ]
    return "\n".join(parts)


def slow_document(joints: int = 12, waypoints: int = 40, name: str = "slow to check") -> dict[str, Any]:
    """``joints``-joint chain following ``waypoints`` tool-space (x, y, z) points on an arc."""
    reach = (joints + 1) * 0.2
    times = [round(4.0 * i / (waypoints - 1), 6) for i in range(waypoints)]
    points = []
    for i in range(waypoints):
        a = 0.2 + 1.0 * i / (waypoints - 1)
        r = 0.5 * reach
        points.append([round(r * math.cos(a), 6), round(r * math.sin(a), 6), round(0.1 * reach * math.sin(2 * a), 6)])
    return {
        "name": name,
        "robot": {
            "type": "urdf",
            "urdf": chain_urdf(joints),
            "joints": [f"j{i}" for i in range(1, joints + 1)],
            "tool": "tool0",
        },
        "actuators": [{"stall_torque": 500.0, "no_load_speed": 6.0} for _ in range(joints)],
        "trajectory": {"type": "waypoints", "space": "tool", "times": times, "points": points},
        "tolerance": 0.1,
        "weights": {"Q": 0.1, "R": 1.0},
        "payload": {"mode": "maximize"},
        "discretization": {"elements": 20, "degree": 3},
    }
