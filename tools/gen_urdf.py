"""Generate the shipped example URDFs (examples/urdf/*.urdf) from published parameters.

Run: ``.venv/bin/python tools/gen_urdf.py`` (rewrites the files; deterministic).

Conventions: standard (distal) Denavit-Hartenberg, ``T_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``.
The URDF frame of link i is DH frame {i-1} rotated by theta_i (joint i turns about its z axis);
joint i+1 is placed at ``Tz(d_i) Tx(a_i) Rx(alpha_i)`` in it; a fixed joint places ``tool0`` at DH
frame {6}. Centres of mass and inertias given in DH frame {i} are transformed into the URDF
frame of link i.

Sources:

* ``puma560.urdf``: Peter Corke, Robotics Toolbox for MATLAB, ``mdl_puma560`` (standard DH),
  which takes its kinematics and link inertial parameters from B. Armstrong, O. Khatib,
  J. Burdick, "The explicit dynamic model and inertial parameters of the PUMA 560 arm",
  IEEE ICRA 1986, as collected in P. I. Corke and B. Armstrong-Helouvry, "A search for consensus
  among model parameters reported for the PUMA 560 robot", IEEE ICRA 1994/1995. As published,
  two links are no rigid body: link 1 has zero mass and only its waist moment (0.35 kg m^2), and
  link 3's moments (0.066, 0.086, 0.0125) break the triangle inequality. Two changes make every
  link physical without changing the dynamics (see :func:`puma560`): ``PUMA_REGROUP`` = 0.01
  kg m^2 moves from link 1's waist moment to link 3's two moments normal to joint 3, and link 1
  gets a nominal mass on the waist axis with transverse moments half its waist moment.
  Position limits (qlim) from the toolbox. Motor (rotor) inertia and gear ratios are in
  examples/puma560.json, not in the URDF (URDF has no armature field).
* ``ur5.urdf``: Universal Robots, "Parameters for calculations of kinematics and dynamics"
  (UR5 DH table, link masses and centres of mass). UR publishes no link inertia tensors; these
  are uniform solid-cylinder approximations (radius and length per link, as in ROS
  ``ur_description``). Effort (150/150/150/28/28/28 N m) and velocity (3.15 rad/s) limits as in
  ``ur_description``'s UR5 joint_limits.yaml; position limits +-2 pi.
* ``seed2r.urdf``: Table I of the paper (two 1 m links, 2 kg, com 0.5 m, Izz 0.166 kg m^2),
  revolute-Z joints in the xy plane; use with gravity (0, -9.81, 0).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

OUT = Path(__file__).resolve().parents[1] / "examples" / "urdf"
PI = math.pi
DEG = PI / 180


def rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _f(x: float) -> str:
    return f"{0.0 if abs(x) < 1e-12 else x:.10g}"


def _vec(v) -> str:
    return " ".join(_f(float(x)) for x in v)


def _inertial(mass: float, com: np.ndarray, inertia: np.ndarray) -> str:
    i = inertia
    return (
        f'    <inertial>\n      <origin xyz="{_vec(com)}" rpy="0 0 0"/>\n      <mass value="{_f(mass)}"/>\n'
        f'      <inertia ixx="{_f(i[0, 0])}" ixy="{_f(i[0, 1])}" ixz="{_f(i[0, 2])}" iyy="{_f(i[1, 1])}" '
        f'iyz="{_f(i[1, 2])}" izz="{_f(i[2, 2])}"/>\n    </inertial>\n'
    )


def dh_urdf(name: str, dh: list[dict], comment: str) -> str:
    """dh: per joint {a, d, alpha, mass, com (in DH frame i), inertia (3x3 about com, DH frame i),
    lower, upper, effort, velocity}."""
    out = [f'<?xml version="1.0"?>\n<!-- {comment} -->\n<robot name="{name}">\n  <link name="base_link"/>\n']
    prev = "base_link"
    origin = (np.zeros(3), 0.0)
    for i, j in enumerate(dh, start=1):
        xyz, roll = origin
        out.append(
            f'  <joint name="joint{i}" type="revolute">\n    <parent link="{prev}"/>\n    <child link="link{i}"/>\n'
            f'    <origin xyz="{_vec(xyz)}" rpy="{_f(roll)} 0 0"/>\n    <axis xyz="0 0 1"/>\n'
            f'    <limit lower="{_f(j["lower"])}" upper="{_f(j["upper"])}" effort="{_f(j["effort"])}" '
            f'velocity="{_f(j["velocity"])}"/>\n  </joint>\n'
        )
        # DH frame i = link-i URDF frame * Tz(d) Tx(a) Rx(alpha)
        R = rot_x(j["alpha"])
        p = np.array([j["a"], 0.0, j["d"]])
        com = p + R @ np.asarray(j["com"], dtype=float)
        inertia = R @ np.asarray(j["inertia"], dtype=float) @ R.T
        out.append(f'  <link name="link{i}">\n{_inertial(j["mass"], com, inertia)}  </link>\n')
        prev = f"link{i}"
        origin = (p, j["alpha"])
    xyz, roll = origin
    out.append(
        f'  <joint name="tool_joint" type="fixed">\n    <parent link="{prev}"/>\n    <child link="tool0"/>\n'
        f'    <origin xyz="{_vec(xyz)}" rpy="{_f(roll)} 0 0"/>\n  </joint>\n  <link name="tool0"/>\n</robot>\n'
    )
    return "".join(out)


# PUMA 560 drive data. Gear ratios |G| and rotor inertias Jm: Corke's mdl_puma560 / Puma560.py.
# Joint torque limits: the figures widely used in the literature for the PUMA 560 (not traced to
# a Unimation datasheet here). Motor no-load speeds: an assumption (about 2400 rpm for the joint
# 1-3 motors, 4800 rpm for the wrist motors), giving joint no-load speeds of 2.3-6.9 rad/s.
PUMA_GEAR = [62.6111, 107.815, 53.7063, 76.0364, 71.923, 76.686]
PUMA_ROTOR = [200e-6, 200e-6, 200e-6, 33e-6, 33e-6, 33e-6]
PUMA_JOINT_TORQUE = [97.6, 186.4, 89.4, 24.2, 20.1, 21.3]
PUMA_MOTOR_NO_LOAD = [250.0, 250.0, 250.0, 500.0, 500.0, 500.0]
# Link inertia moved from link 1's waist moment to link 3 (kg m^2) and link 1's nominal mass (kg):
# see the module docstring; neither changes M(q), C or G.
PUMA_REGROUP = 0.01
PUMA_LINK1_MASS = 13.0


def puma_actuators() -> list[dict]:
    """Actuator entries of examples/puma560.json (at the motor)."""
    return [
        {"stall_torque": round(t / g, 6), "no_load_speed": w, "gear_ratio": g, "rotor_inertia": j}
        for t, w, g, j in zip(PUMA_JOINT_TORQUE, PUMA_MOTOR_NO_LOAD, PUMA_GEAR, PUMA_ROTOR, strict=True)
    ]


def puma560() -> str:
    # Corke, mdl_puma560: a, d, alpha; m; r (com, DH frame i); I = [Ixx Iyy Izz] (products zero);
    # qlim (Wang & Chen 1991, via the toolbox). Effort/velocity: joint torque limit and joint
    # no-load speed of the drives above (the job's actuator entries override them).
    a = [0, 0.4318, 0.0203, 0, 0, 0]
    d = [0, 0, 0.15005, 0.4318, 0, 0]
    alpha = [PI / 2, 0, -PI / 2, PI / 2, -PI / 2, 0]
    m = [PUMA_LINK1_MASS, 17.4, 4.8, 0.82, 0.34, 0.09]
    r = [[0, 0, 0], [-0.3638, 0.006, 0.2275], [-0.0203, -0.0141, 0.070], [0, 0.019, 0], [0, 0, 0], [0, 0, 0.032]]
    # DH frame 1's y axis is the waist axis, DH frame 3's y axis is joint 3's axis. Joint 3 is
    # parallel to joint 2, hence always normal to the waist axis: link 3's angular velocity is
    # q1' z_waist + (q2' + q3') z_3 with z_waist . z_3 = 0, so adding d (I - z_3 z_3') to link 3
    # adds d q1'^2 / 2 to the kinetic energy, exactly what taking d from link 1's waist moment
    # removes. Link 1 turns about the waist axis only: its transverse moments and its mass (centre
    # on the axis) enter no joint torque; they are chosen to be physical.
    d3 = PUMA_REGROUP
    waist = 0.35 - d3
    inertia = [
        [waist / 2, waist, waist / 2],
        [0.13, 0.524, 0.539],
        [0.066 + d3, 0.086, 0.0125 + d3],
        [1.8e-3, 1.3e-3, 1.8e-3],
        [0.3e-3, 0.4e-3, 0.3e-3],
        [0.15e-3, 0.15e-3, 0.04e-3],
    ]
    qlim = [(-160, 160), (-45, 225), (-225, 45), (-110, 170), (-100, 100), (-266, 266)]
    effort = PUMA_JOINT_TORQUE
    velocity = [w / g for w, g in zip(PUMA_MOTOR_NO_LOAD, PUMA_GEAR, strict=True)]
    dh = []
    for i in range(6):
        dh.append(
            {
                "a": a[i],
                "d": d[i],
                "alpha": alpha[i],
                "mass": m[i],
                "com": r[i],
                "inertia": np.diag(inertia[i]),
                "lower": qlim[i][0] * DEG,
                "upper": qlim[i][1] * DEG,
                "effort": effort[i],
                "velocity": velocity[i],
            }
        )
    return dh_urdf(
        "puma560",
        dh,
        "PUMA 560, standard DH and inertial parameters of Corke's mdl_puma560 "
        "(Armstrong, Khatib, Burdick 1986; Corke and Armstrong-Helouvry 1995), link 1 and 3 inertias "
        "regrouped into physical ones with the same dynamics. Generated by tools/gen_urdf.py.",
    )


def _cylinder(mass: float, radius: float, length: float, axis: int) -> np.ndarray:
    ia = 0.5 * mass * radius**2
    it = mass * (3 * radius**2 + length**2) / 12
    diag = [it, it, it]
    diag[axis] = ia
    return np.diag(diag)


def ur5() -> str:
    a = [0, -0.425, -0.39225, 0, 0, 0]
    d = [0.089159, 0, 0, 0.10915, 0.09465, 0.0823]
    alpha = [PI / 2, 0, 0, PI / 2, -PI / 2, 0]
    m = [3.7, 8.393, 2.33, 1.219, 1.219, 0.1879]
    com = [
        [0, -0.02561, 0.00193],
        [0.2125, 0, 0.11336],
        [0.15, 0, 0.0265],
        [0, -0.0018, 0.01634],
        [0, 0.0018, 0.01634],
        [0, 0, -0.001159],
    ]
    # (radius, length, axis of the cylinder in DH frame i)
    shape = [
        (0.06, 0.15, 1),
        (0.054, 0.425, 0),
        (0.04, 0.39225, 0),
        (0.045, 0.12, 1),
        (0.045, 0.12, 1),
        (0.0375, 0.0345, 2),
    ]
    effort = [150, 150, 150, 28, 28, 28]
    dh = []
    for i in range(6):
        dh.append(
            {
                "a": a[i],
                "d": d[i],
                "alpha": alpha[i],
                "mass": m[i],
                "com": com[i],
                "inertia": _cylinder(m[i], *shape[i]),
                "lower": -2 * PI,
                "upper": 2 * PI,
                "effort": effort[i],
                "velocity": 3.15,
            }
        )
    return dh_urdf(
        "ur5",
        dh,
        "UR5, DH table, masses and centres of mass published by Universal Robots; "
        "cylinder-approximated inertias; ur_description limits. Generated by tools/gen_urdf.py.",
    )


def seed2r() -> str:
    def link(name: str) -> str:
        return (
            f'  <link name="{name}">\n    <inertial>\n      <origin xyz="0.5 0 0" rpy="0 0 0"/>\n'
            f'      <mass value="2"/>\n      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.166" iyz="0" izz="0.166"/>\n'
            f"    </inertial>\n  </link>\n"
        )

    return (
        '<?xml version="1.0"?>\n<!-- Seed 2R arm of the paper (Table I) in the xy plane; gravity (0, -9.81, 0). '
        "Generated by tools/gen_urdf.py. -->\n"
        '<robot name="seed2r">\n  <link name="base_link"/>\n'
        '  <joint name="shoulder" type="continuous">\n    <parent link="base_link"/>\n    <child link="upper"/>\n'
        '    <origin xyz="0 0 0" rpy="0 0 0"/>\n    <axis xyz="0 0 1"/>\n  </joint>\n'
        + link("upper")
        + '  <joint name="elbow" type="continuous">\n    <parent link="upper"/>\n    <child link="fore"/>\n'
        '    <origin xyz="1 0 0" rpy="0 0 0"/>\n    <axis xyz="0 0 1"/>\n  </joint>\n'
        + link("fore")
        + '  <joint name="tool_joint" type="fixed">\n    <parent link="fore"/>\n    <child link="tool"/>\n'
        '    <origin xyz="1 0 0" rpy="0 0 0"/>\n  </joint>\n  <link name="tool"/>\n</robot>\n'
    )


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    for name, text in (("puma560", puma560()), ("ur5", ur5()), ("seed2r", seed2r())):
        (OUT / f"{name}.urdf").write_text(text)
        print(f"wrote {OUT / name}.urdf")
    job = OUT.parent / "puma560.json"  # the example job embeds the URDF text
    doc = json.loads(job.read_text())
    doc["robot"]["urdf"] = (OUT / "puma560.urdf").read_text()
    job.write_text(json.dumps(doc, indent=2) + "\n")
    print(f"updated {job}")
    print("puma560 actuators:", json.dumps(puma_actuators()))


if __name__ == "__main__":
    main()
