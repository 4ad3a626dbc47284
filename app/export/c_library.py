"""The controller as a self-contained C99 library (docs/firmware.md).

:func:`c_library` turns a gain-table document into the files of ``dlcc export --c DIR``:

* ``dlcc_controller.h``: the API and the table's constants (units and signs in comments);
* ``dlcc_controller.c``: the law of :class:`app.solver.gains.table.GainTable` at one controller tick
  (the table's row of that tick, as :meth:`app.gateway.law.SlotController.tick_torque`), generic
  over the table's basis, with ``D(q)`` generated from the model (:mod:`app.export.mass_code`),
  ``D(q)^-1 v`` by a Cholesky solve, the computation delay and the torque envelope;
* ``dlcc_table.c``: the rows as ``const`` arrays; ``float`` when every value is float32-exact
  (the solver exports its rows rounded so, :func:`app.solver.gains.table.as_stored`), so the float32
  build reads the very numbers the double build and the verification used;
* ``example_main.c`` and a ``Makefile``: a desktop replay that prints torques.

The arithmetic is ``double`` unless the build defines ``DLCC_FLOAT=1`` (``float``, ``sinf``...).
Each file's C text is the Jinja template ``templates/<file>.j2``; this module computes the values.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jinja2
import numpy as np

from app.export.limits import Limits, check_size
from app.export.mass_code import mass_code, mass_function
from app.export.slot import crc32, encode_slot
from app.solver.gains.table import GainTable
from app.solver.robots.actuators import ENVELOPE_ALLOWANCE

FILES = ("dlcc_controller.h", "dlcc_controller.c", "dlcc_table.c", "example_main.c", "Makefile")

# the C text of each file is the template templates/<file>.j2; C has no ``<<``/``<%``/``<#`` there,
# while its braces would collide with Jinja's default ``{{``/``{%``/``{#``
_TEMPLATES = jinja2.Environment(
    loader=jinja2.FileSystemLoader(Path(__file__).parent / "templates"),
    block_start_string="<%",
    block_end_string="%>",
    variable_start_string="<<",
    variable_end_string=">>",
    comment_start_string="<#",
    comment_end_string="#>",
    keep_trailing_newline=True,
    autoescape=False,
    undefined=jinja2.StrictUndefined,
)


def _render(name: str, **values: str) -> str:
    """The file ``name`` rendered from its template with ``values`` (all strings, inserted verbatim)."""
    return _TEMPLATES.get_template(f"{name}.j2").render(**values)


@dataclass(frozen=True)
class CLibrary:
    """The generated files (name -> text) and what the header states about them."""

    files: dict[str, str]
    table_bytes: int
    operations: dict[str, int]  # per tick: D(q) plus the law, by operation
    crc32: int | None


def _lit(v: float) -> str:
    text = repr(float(v))
    return f"({text})" if text.startswith("-") else text


def _define(name: str, value: str, comment: str = "") -> str:
    """``#define NAME value`` with its comment aligned."""
    line = f"#define {name} {value}"
    return f"{line:<40} /* {comment} */" if comment else line


def _rows(a: np.ndarray, wrap: str = "DLCC_T") -> str:
    return ",\n".join("  {" + ", ".join(f"{wrap}({_lit(v)})" for v in row) + "}" for row in np.atleast_2d(a))


def _float_exact(*arrays: np.ndarray) -> bool:
    return all(np.array_equal(a.astype(np.float32).astype(np.float64), a) for a in arrays)


Term = tuple[int, int, int, tuple[int, ...]]


def _gradient_terms(basis: list[tuple[int, ...]], n: int) -> list[Term]:
    """``(basis index j, joint k, multiplier, exponents)`` of every nonzero ``dphi_j/dz_{n+k}``."""
    out = []
    for k in range(n):
        for j, e in enumerate(basis):
            p = e[n + k]
            if p > 0:
                red = list(e)
                red[n + k] -= 1
                out.append((j, k, int(p), tuple(red)))
    return out


def _table_crc(gains: dict[str, Any]) -> int | None:
    try:
        return crc32(encode_slot(gains))
    except Exception:  # a table the gateway's slot format cannot hold: no slot CRC to state
        return None


def c_library(gains: dict[str, Any], *, limits: Limits | None = None, forced: str | None = None) -> CLibrary:
    """The C99 library of the gain-table document ``gains``. Raises
    :class:`app.export.limits.ExportRefused` for a table over ``limits`` or one the C law cannot
    run (the field named). ``forced``: the reason an unverified controller was exported anyway,
    recorded in the header."""
    from app.export.limits import ExportRefused

    table = GainTable.from_document(gains)
    n, T, m = table.dof, len(table.time), len(table.basis)
    if T > 1 and abs((table.time[1] - table.time[0]) * table.rate_hz - 1.0) > 1e-9:
        raise ExportRefused("gains.time", "the rows are not one per controller tick (1 / rate_hz apart)")
    if abs(float(table.time[0])) > 1e-12:
        raise ExportRefused("gains.time", "the first row must be at t = 0 (tick 0)")
    exact = _float_exact(table.coefficients, table.u_ff, table.x_ref)
    width = 4 if exact else 8
    table_bytes = width * T * (m + 3 * n)
    check_size(T, table_bytes, limits or Limits())
    code = mass_code(mass_function(table.robot, table.actuators, table.payload_kg))
    terms = _gradient_terms(table.basis, n)
    ops = _law_operations(code.operations, terms, n)
    crc = _table_crc(gains)
    values = {
        "N": n,
        "ROWS": T,
        "BASIS": m,
        "TERMS": len(terms),
        "table_bytes": table_bytes,
        "exact": exact,
        "crc": crc,
        "ops": ops,
        "forced": forced,
    }
    files = {
        "dlcc_controller.h": _header(table, values),
        "dlcc_controller.c": _source(table, terms, code.body, code.work),
        "dlcc_table.c": _table(table, exact),
        "example_main.c": _render("example_main.c"),
        "Makefile": _render("Makefile"),
    }
    return CLibrary(files, table_bytes, ops, crc)


def _law_operations(mass_ops: dict[str, int], terms: list[Term], n: int) -> dict[str, int]:
    """Floating-point operations of one ``dlcc_law`` call: D(q), the bracket, the Cholesky solve
    and ``u_ff + s/2 R^-1 g`` (the error coordinates' subtraction included)."""
    ops = dict(mass_ops)
    bracket_mul = sum(1 + sum(e) for _, _, _, e in terms)  # mult * c, then one product per power
    chol = {"mul": n * (n - 1) * (n + 1) // 3 + n * (n - 1), "sub": n * (n - 1) * (n + 1) // 3 + n * (n - 1),
            "div": 2 * n, "sqrt": n}  # fmt: skip
    extra = {"add": len(terms) + n * n, "sub": 2 * n, "mul": bracket_mul + n * n + n}
    for part in (chol, extra):
        for k, v in part.items():
            ops[k] = ops.get(k, 0) + v
    return dict(sorted(ops.items()))


def _defines(table: GainTable, v: dict[str, Any]) -> str:
    """The header's ``#define`` lines of the table's constants, their comments aligned."""
    tol = -1.0 if table.tolerance is None else table.tolerance
    crc = f"0x{v['crc']:08X}u" if v["crc"] is not None else "0x00000000u"
    crc_note = "CRC-32 of the gateway slot of this table" if v["crc"] is not None else "no gateway slot holds it"
    return "\n".join(
        _define(*d)
        for d in (
            ("DLCC_N", str(v["N"]), "joints"),
            ("DLCC_ROWS", f"{v['ROWS']}u", "table rows, one per tick"),
            ("DLCC_BASIS", str(v["BASIS"]), "basis functions phi_j"),
            ("DLCC_RATE_HZ", _lit(table.rate_hz), "controller rate (Hz)"),
            ("DLCC_DELAY_TICKS", str(table.delay), "computation delay: 1 = a tick's torque acts one tick later"),
            ("DLCC_PAYLOAD_KG", _lit(table.payload_kg), "payload rating the table was verified at (kg)"),
            ("DLCC_TOLERANCE_RAD", _lit(tol), "tracking tolerance it was verified against (rad; -1: none)"),
            ("DLCC_TRACKING_FINAL", str(int(table.tracking == "final")), "1: the tolerance holds at the end only"),
            ("DLCC_ERROR_COORDINATES", str(int(table.coordinates == "error")), "1: z = x - x_ref; 0: z = x"),
            ("DLCC_SIGN", _lit(table.sign), "s of the law"),
            ("DLCC_TABLE_CRC32", crc, crc_note),
            ("DLCC_TABLE_BYTES", f"{v['table_bytes']}u", "bytes of the const table (dlcc_table.c)"),
            ("DLCC_FORCED", str(int(bool(v["forced"]))), "1: exported without passing verification"),
        )
    )


def _header(table: GainTable, v: dict[str, Any]) -> str:
    return _render(
        "dlcc_controller.h",
        controller=table.controller or "?",
        n=str(v["N"]),
        payload=repr(table.payload_kg),
        forced=v["forced"] or "",
        ops=", ".join(f"{k} {c}" for k, c in v["ops"].items()),
        table_real="float" if v["exact"] else "double",
        defines=_defines(table, v),
    )


def _envelope(table: GainTable) -> dict[str, str]:
    """The actuator envelope's C initialisers per joint (:mod:`app.gateway.envelope`): stall
    torque (N m, motor side), its slope over the no-load speed (N m s/rad), the gear ratio, whether
    the joint is checked, and the allowance (N m) past which a torque is flagged."""
    n = table.dof
    a = np.array([[float(x.get("stall_torque", 0.0)), float(x.get("no_load_speed", 0.0)),
                   float(x.get("gear_ratio", 1.0) or 1.0)] for x in table.actuators]).reshape(-1, 3)  # fmt: skip
    if len(a) != n:
        a = np.zeros((n, 3))
    known = (a[:, 0] > 0) & (a[:, 1] > 0) & (a[:, 2] > 0)
    slope = np.where(known, a[:, 0] / np.where(known, a[:, 1], 1.0), 0.0)
    allowance = ENVELOPE_ALLOWANCE * float(np.max(np.where(known, a[:, 0] * a[:, 2], 0.0), initial=0.0))

    def vec(x: np.ndarray) -> str:
        return ", ".join(f"DLCC_R({_lit(v)})" for v in x)

    return {
        "act_stall": vec(a[:, 0]),
        "act_slope": vec(slope),
        "act_ratio": vec(a[:, 2]),
        "act_known": ", ".join(str(int(k)) for k in known),
        "allowance": _lit(allowance),
    }


def _source(table: GainTable, terms: list[Term], mass_body: str, work: int) -> str:
    grad_exp = ",\n".join("  {" + ", ".join(str(p) for p in t[3]) + "}" for t in terms)
    return _render(
        "dlcc_controller.c",
        terms=str(len(terms)),
        grad_count=str(max(1, len(terms))),
        grad_basis=", ".join(str(t[0]) for t in terms) or "0",
        grad_joint=", ".join(str(t[1]) for t in terms) or "0",
        grad_mult=", ".join(str(t[2]) for t in terms) or "0",
        grad_exp=grad_exp or "  {" + ", ".join(["0"] * 2 * table.dof) + "}",
        r_inverse=_rows(table.R_inverse, "DLCC_R"),
        work=str(work),
        mass_body=mass_body,
        **_envelope(table),
    )


def _table(table: GainTable, exact: bool) -> str:
    return _render(
        "dlcc_table.c",
        rows=str(len(table.time)),
        rate=f"{table.rate_hz:g}",
        values_are="float32-exact" if exact else "double",
        cast="float" if exact else "double",
        coefficients=_rows(table.coefficients),
        u_ff=_rows(table.u_ff),
        x_ref=_rows(table.x_ref),
    )
