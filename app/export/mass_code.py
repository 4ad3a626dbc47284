"""The robot's mass matrix D(q) as straight-line C, generated from the model's own CasADi graph.

The arm model the NLP uses (:func:`app.solver.robots.models.arm_from_spec` on the gain table's robot
document) gives ``D(q, m_p)`` as a CasADi SX function; with the payload fixed at the table's
rating, its instruction list (the algorithm CasADi's own code generator walks) is emitted one C
statement per instruction into a fixed work array: no malloc, no recursion, and only ``sin``,
``cos`` and ``sqrt`` from libm. The operation counts come from the same list, so the cost per
tick stated in the header is counted from the code itself.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from typing import Any

import casadi as ca

from app.solver.robots.models import arm_from_spec

_BINARY = {ca.OP_ADD: "+", ca.OP_SUB: "-", ca.OP_MUL: "*", ca.OP_DIV: "/"}
_UNARY = {
    ca.OP_NEG: "(-{0})",
    ca.OP_SQ: "({0}*{0})",
    ca.OP_TWICE: "(2*{0})",
    ca.OP_INV: "(1/{0})",
    ca.OP_SIN: "DLCC_SIN({0})",
    ca.OP_COS: "DLCC_COS({0})",
    ca.OP_SQRT: "DLCC_SQRT({0})",
    ca.OP_ASSIGN: "{0}",
}
_NAMES = {getattr(ca, k): k[3:].lower() for k in dir(ca) if k.startswith("OP_")}


class UnsupportedOperation(ValueError):
    """The model's D(q) uses an operation the export does not emit (named in the message)."""


@dataclass(frozen=True)
class MassCode:
    """C body of ``dlcc_mass_matrix`` and its operation counts per evaluation."""

    body: str
    work: int  # size of the work array (dlcc_real)
    operations: dict[str, int]  # "add", "mul", "sin", ... -> count


def mass_function(robot: dict[str, Any], actuators: list[dict[str, Any]], payload_kg: float) -> ca.Function:
    """``D(q)`` (kg m^2) at the payload ``payload_kg`` as an SX function of ``q`` (rad)."""
    arm = arm_from_spec(robot, actuators)
    q = ca.SX.sym("q", arm.dof)
    return ca.Function("dlcc_mass", [q], [arm.mass_matrix(q, float(payload_kg))])


def mass_code(f: ca.Function) -> MassCode:
    """C statements computing ``D`` (row-major, n x n, zeros off the sparsity) from ``q``."""
    n = f.size1_in(0)
    sp = f.sparsity_out(0)
    rows, cols = sp.get_triplet()
    filled = {r * n + c for r, c in zip(rows, cols, strict=True)}
    lines = [f"  D[{i}] = 0;" for i in range(n * n) if i not in filled]  # structural zeros only (no memset)
    counts: Counter[str] = Counter()
    for k in range(f.n_instructions()):
        op = f.instruction_id(k)
        args = [f"w[{i}]" for i in f.instruction_input(k)]
        out = f.instruction_output(k)
        if op == ca.OP_CONST:
            lines.append(f"  w[{out[0]}] = DLCC_R({float(f.instruction_constant(k))!r});")
        elif op == ca.OP_INPUT:
            lines.append(f"  w[{out[0]}] = q[{f.instruction_input(k)[1]}];")
        elif op == ca.OP_OUTPUT:
            nz = out[1]
            lines.append(f"  D[{rows[nz] * n + cols[nz]}] = w[{f.instruction_input(k)[0]}];")
        elif op in _BINARY:
            counts[_NAMES[op]] += 1
            lines.append(f"  w[{out[0]}] = {args[0]} {_BINARY[op]} {args[1]};")
        elif op in _UNARY:
            counts[_NAMES[op]] += 1
            lines.append(f"  w[{out[0]}] = {_UNARY[op].format(args[0])};")
        else:
            raise UnsupportedOperation(f"robot: the mass matrix uses the operation '{_NAMES.get(op, op)}'")
    return MassCode("\n".join(lines), max(1, f.sz_w()), dict(sorted(counts.items())))
