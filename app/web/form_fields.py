"""Which form field shows a problem reported for a document path, and the fields' labels.

The guided form's field names are not the document's paths (``traj.harmonic.joints.1.frequency``
for ``trajectory.joints.1.frequency``); :func:`field_for` maps one to the other so every error is
shown next to the field that caused it, :func:`known_fields` lists the form's fields and
:func:`field_label` names them for people.
"""

from __future__ import annotations

from collections.abc import Mapping

MAX_JOINTS = 3  # rows of the guided form; more links: paste JSON
LINK_FIELDS = ("length", "com", "mass", "inertia")
HARMONIC_FIELDS = ("amplitude", "frequency", "phase", "offset")



# ---------------------------------------------------------------------------- errors -> fields
def field_for(path: str, form: Mapping[str, str], known: set[str]) -> str:
    """The form field that shows the problem reported for document ``path``."""
    if form.get("mode") == "json":
        return "document"
    key = path
    if path.startswith("trajectory.") and path != "trajectory.duration" and path != "trajectory.type":
        key = f"traj.{form.get('trajectory.type', 'harmonic')}." + path[len("trajectory.") :]
    if path in ("robot", "robot.name", "robot.type"):
        return "robot_choice"
    if path == "robot.links":
        return "n_links"
    if path == "actuators" and form.get("robot_choice") != "planar":
        return "robot_choice"
    parts = key.split(".")
    while parts:
        cand = ".".join(parts)
        if cand in known:
            return cand
        # a whole-row problem (robot.links.0) goes to the row's first field
        for k in sorted(known):
            if k.startswith(cand + "."):
                return k
        parts.pop()
    return "form"


def known_fields() -> set[str]:
    """Every field name of the guided and JSON forms (for :func:`field_for`)."""
    keys = {
        "mode",
        "document",
        "token",
        "name",
        "robot_choice",
        "n_links",
        "robot.gravity",
        "trajectory.type",
        "trajectory.duration",
        "tolerance",
        "final_state",
        "weights.Q",
        "weights.R",
        "controller.type",
        "payload.mode",
        "payload.mass",
        "payload.method",
        "discretization.elements",
        "discretization.degree",
        "discretization.scheme",
        "verification.robustness",
    }
    for i in range(MAX_JOINTS):
        keys |= {f"robot.links.{i}.{f}" for f in LINK_FIELDS}
        keys |= {f"actuators.{i}.{f}" for f in ("stall_torque", "no_load_speed")}
        keys |= {f"traj.harmonic.joints.{i}.{f}" for f in HARMONIC_FIELDS}
        keys |= {f"traj.polynomial.coefficients.{i}", f"traj.expression.joints.{i}"}
    keys |= {
        "traj.expression.parameters",
        "traj.point-to-point.elbow",
        "traj.waypoints.space",
        "traj.waypoints.times",
        "traj.waypoints.points",
        "traj.waypoints.elbow",
    }
    keys |= {f"traj.point-to-point.{k}.{i}" for k in ("start", "goal") for i in range(3)}
    return keys


def field_label(key: str) -> str:
    """A readable name for a form field key (``traj.harmonic.joints.0.amplitude`` -> ``joint 1
    amplitude (harmonic path)``)."""
    if key in ("form", "document", "token"):
        return {"form": "form", "document": "job document", "token": "API token"}[key]
    parts = key.split(".")
    suffix = ""
    if parts[0] == "traj" and len(parts) > 2:
        suffix = f" ({parts[1]} path)"
        parts = parts[2:]
    words = []
    i = 0
    while i < len(parts):
        p = parts[i]
        if p in ("start", "goal") and i + 1 < len(parts):
            words.append(f"{p} {'xyz'[int(parts[i + 1]) % 3]}")
            i += 2
            continue
        if i + 1 < len(parts) and parts[i + 1].isdigit():
            singular = {"links": "link", "joints": "joint", "actuators": "actuator", "coefficients": "joint"}
            words.append(f"{singular.get(p, p)} {int(parts[i + 1]) + 1}")
            i += 2
            continue
        if p.isdigit():
            words.append(("x", "y")[int(p)] if int(p) < 2 else p)
        elif p not in ("robot", "traj"):
            words.append(p.replace("_", " "))
        i += 1
    return " ".join(words) + suffix
