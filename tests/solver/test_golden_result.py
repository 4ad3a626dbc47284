"""The result document of a solved seed job, field by field, against a golden file.

``tests/golden/seed-harmonic.result.json`` is the document ``dlcc solve
examples/seed-harmonic.json --json`` wrote (robustness on, as in the example, the default),
pretty-printed with one-space indents so that a regeneration shows in ``git diff`` which values
moved. The test solves the same job again through :func:`app.solver.pipeline.solve_job` (what
``--json`` prints) and compares every field and value: the same keys, the same list lengths, the
same strings, booleans, integers and nulls, and every float within a relative tolerance of the
golden value, relative to the larger of its own size and the largest size of its field
(``gains.coefficients`` is one field: an entry near zero among entries of order one is held to
its tolerance of one, not of itself):

- ``RTOL`` = 1e-6 for the capacities (every ``*_kg``, ``ratio_to_open_loop``), the gain table's
  feedback ``coefficients``, the tracking errors, spectral radii and every other number;
- ``TRAJECTORY_RTOL`` = 1e-4 for what the NLP's torque and state profiles set beyond its
  optimum (:data:`TRAJECTORY_FIELDS`): the gain table's ``u_ff`` and ``x_ref``, the ``series``,
  the utilisation figures and the torque violations of the perturbed plants. IPOPT converges
  the NLP to a scaled error of 1e-8, which fixes the optimal payload far more tightly than the
  torque profile where no constraint binds: solving with an IPOPT tolerance of 1e-7, 1e-9 or
  1e-10 instead moves the capacities by 8e-8 and the coefficients by 3e-7, but ``u_ff``, the
  applied torque and the torque-rate utilisation by up to 2.3e-5 of their scale.

A restructuring, a faster NLP, a new backend: the capacities, the gain table, the verification,
the series stay where they were. On a failure the message names each field that moved (the path
with list indices), how many of its values moved, and the one that moved most.

Ignored, and why:

- ``solve_seconds``, ``verify_seconds`` and ``stages[*].seconds`` (with its parts
  ``function_seconds`` and ``kkt_seconds``): wall-clock times of this run on this machine;
- ``stages[*].iterations``: IPOPT's iteration counts change with any reformulation of the NLP
  that keeps its optimum (scaling, row order, exact derivatives); the stages' names, families,
  statuses, payloads and reasons are compared;
- ``versions``: the installed library versions, not the result.

Nothing else in the document depends on the machine: solved with one BLAS thread or with the
compiled-derivative cache (``DLCC_FUNCTION_CACHE``), the document is the same bit for bit.
Times of a worst value (``max_tracking_error_time``, ``leaves_tolerance_at``) and the binding
intervals are ticks and grid points, compared like any number: one moving to another tick is a
change in the result worth a look.

To regenerate on purpose (after a change that is meant to move the result, with the reason in
the commit message)::

    DLCC_UPDATE_GOLDEN=1 .venv/bin/python -m pytest tests/solver/test_golden_result.py

writes the freshly solved document to the golden file (and skips the comparison); review the
``git diff`` of the file before committing it.
"""

from __future__ import annotations

import json
import math
import os
import re
from collections import defaultdict
from pathlib import Path
from typing import Any

import pytest

from app.solver.pipeline import solve_job

REPO = Path(__file__).resolve().parents[2]
JOB = REPO / "examples" / "seed-harmonic.json"
GOLDEN = REPO / "tests" / "golden" / "seed-harmonic.result.json"
RTOL = 1e-6
TRAJECTORY_RTOL = 1e-4
#: the fields held to TRAJECTORY_RTOL (see the module docstring), matched against the field path
TRAJECTORY_FIELDS = re.compile(
    r"^(gains\.(u_ff|x_ref)|series\.\w+)\[|(utilisation\[\]\.(worst|limit|ratio)"
    r"|torque_violation_per_joint\[\]|max_torque_violation)$"
)
#: fields not compared (see the module docstring), as paths with list indices written ``[]``
IGNORED = {"solve_seconds", "verify_seconds", "stages[].seconds", "stages[].function_seconds", "stages[].kkt_seconds",
           "stages[].iterations", "versions"}  # fmt: skip


def _field(path: str) -> str:
    """``gains.coefficients[12][3]`` -> ``gains.coefficients[][]``: the field a value belongs to."""
    return re.sub(r"\[\d+\]", "[]", path)


def _leaves(doc: Any, path: str = "") -> dict[str, Any]:
    """Every scalar of a JSON document by its path; dicts and lists as their key set and length."""
    out: dict[str, Any] = {}
    if isinstance(doc, dict):
        out[path + "{}"] = sorted(doc)
        for key, value in doc.items():
            out.update(_leaves(value, f"{path}.{key}" if path else key))
    elif isinstance(doc, list):
        out[path + "#"] = len(doc)
        for i, value in enumerate(doc):
            out.update(_leaves(value, f"{path}[{i}]"))
    else:
        out[path] = doc
    return out


def _ignored(path: str) -> bool:
    field = _field(path).removesuffix("{}").removesuffix("#")
    return any(field == i or field.startswith((i + ".", i + "[")) for i in IGNORED)


def differences(
    new: dict[str, Any], golden: dict[str, Any], rtol: float = RTOL, trajectory_rtol: float = TRAJECTORY_RTOL
) -> dict[str, list[str]]:
    """The fields of ``new`` that differ from ``golden``, each with its moved values in words,
    the one that moved most (relative to its tolerance's scale) first."""
    a = {p: v for p, v in _leaves(new).items() if not _ignored(p)}
    b = {p: v for p, v in _leaves(golden).items() if not _ignored(p)}
    scale: dict[str, float] = defaultdict(float)
    for p, v in b.items():
        if isinstance(v, float) and math.isfinite(v):
            scale[_field(p)] = max(scale[_field(p)], abs(v))
    moved: dict[str, list[tuple[float, str]]] = defaultdict(list)  # (how far, in words) per field
    for p in sorted(a.keys() | b.keys()):
        x, y = a.get(p, "<absent>"), b.get(p, "<absent>")
        if isinstance(x, int | float) and isinstance(y, float) and not isinstance(x, bool):
            size = max(abs(y), scale[_field(p)])
            tol = trajectory_rtol if TRAJECTORY_FIELDS.search(_field(p)) else rtol
            if abs(x - y) <= tol * size + 1e-12:
                continue
            off = abs(x - y) / (size or 1.0)
            moved[_field(p)].append((off, f"{p}: {x!r} vs golden {y!r} ({off:.2e} of {size:.3g}, tolerance {tol:g})"))
        elif type(x) is not type(y) or x != y:
            moved[_field(p)].append((math.inf, f"{p}: {x!r} vs golden {y!r}"))
    return {field: [text for _, text in sorted(values, key=lambda v: -v[0])] for field, values in moved.items()}


def _report(moved: dict[str, list[str]]) -> str:
    lines = [f"{len(moved)} field(s) of the result document moved from {GOLDEN.name}:"]
    for field, values in moved.items():
        lines.append(f"  {field}: {len(values)} value(s), most: {values[0]}")
    return "\n".join(lines)


def test_the_seed_job_solves_to_the_golden_document() -> None:
    result = json.loads(json.dumps(solve_job(json.loads(JOB.read_text()))))  # the wire form --json prints
    if os.environ.get("DLCC_UPDATE_GOLDEN", "") not in ("", "0"):
        GOLDEN.write_text(json.dumps(result, indent=1) + "\n")
        pytest.skip(f"rewrote {GOLDEN.relative_to(REPO)}: review its git diff")
    golden = json.loads(GOLDEN.read_text())
    assert golden["status"] == "succeeded" and golden["verification"]["robustness"], "the golden file is a solved job"
    moved = differences(result, golden)
    assert not moved, _report(moved)


def test_a_moved_value_is_named_by_its_field() -> None:
    """The comparison is not vacuous: a capacity moved by 1e-5, a feedback coefficient moved by
    2e-6 of the table's largest one, a feed-forward torque moved by 2e-4 of its scale and a new
    key are named; moves within the tolerances and in the ignored fields are not."""
    golden = json.loads(GOLDEN.read_text())
    new = json.loads(json.dumps(golden))
    new["dlcc_kg"] *= 1 + 1e-5
    new["bounds"]["static_dlcc_kg"] *= 1 + 5e-7  # within RTOL
    big = max(abs(c) for row in golden["gains"]["coefficients"] for c in row)
    new["gains"]["coefficients"][500][0] += 2e-6 * big
    u_ff = max(abs(u) for row in golden["gains"]["u_ff"] for u in row)
    new["gains"]["u_ff"][10][0] += 2e-5 * u_ff  # within TRAJECTORY_RTOL
    new["gains"]["u_ff"][20][1] -= 2e-4 * u_ff
    new["series"]["torque"][30][0] += 2e-5 * u_ff  # within TRAJECTORY_RTOL
    new["stages"][0]["iterations"] += 7  # ignored
    new["stages"][0]["seconds"] *= 3  # ignored
    new["verification"]["extra"] = 1.0
    moved = differences(new, golden)
    named = {"dlcc_kg", "gains.coefficients[][]", "gains.u_ff[][]", "verification{}", "verification.extra"}
    assert set(moved) == named, moved
    assert "gains.coefficients[500][0]" in moved["gains.coefficients[][]"][0]
    assert [v.split(":")[0] for v in moved["gains.u_ff[][]"]] == ["gains.u_ff[20][1]"]
    assert differences(golden, golden) == {}
