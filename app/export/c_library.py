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
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from app.export.limits import Limits, check_size
from app.export.mass_code import mass_code, mass_function
from app.export.slot import crc32, encode_slot
from app.solver.gains.table import GainTable
from app.solver.robots.actuators import ENVELOPE_ALLOWANCE

FILES = ("dlcc_controller.h", "dlcc_controller.c", "dlcc_table.c", "example_main.c", "Makefile")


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


def _gradient_terms(basis: list[tuple[int, ...]], n: int) -> list[tuple[int, int, int, tuple[int, ...]]]:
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
        "example_main.c": EXAMPLE_MAIN,
        "Makefile": MAKEFILE,
    }
    return CLibrary(files, table_bytes, ops, crc)


Term = tuple[int, int, int, tuple[int, ...]]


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


def _header(table: GainTable, v: dict[str, Any]) -> str:
    n = v["N"]
    tol = -1.0 if table.tolerance is None else table.tolerance
    ops = ", ".join(f"{k} {c}" for k, c in v["ops"].items())
    forced = (
        f"\n * EXPORTED UNVERIFIED (dlcc export --force): {v['forced']}\n"
        if v["forced"]
        else "\n * Verified: the job's controller passed its independent as-deployed verification.\n"
    )
    crc = f"0x{v['crc']:08X}u" if v["crc"] is not None else "0x00000000u"
    crc_note = "CRC-32 of the gateway slot of this table" if v["crc"] is not None else "no gateway slot holds it"
    defines = "\n".join(
        _define(*d)
        for d in (
            ("DLCC_N", str(n), "joints"),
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
    return f"""/* dlcc_controller.h: the verified controller, generated by `dlcc export --c` (docs/firmware.md).
 * Controller: {table.controller or "?"}, {n} joints, payload rating {table.payload_kg!r} kg.{forced} *
 * One controller tick k (t_k = k / DLCC_RATE_HZ s) uses the table's row k; past the last row the
 * last row holds. The law (README, "The gain table"):
 *
 *   tau = u_ff[k] + DLCC_SIGN * 1/2 * R^-1 * D(q)^-1 * [sum_j c_j[k] dphi_j/dz]_velocity
 *
 * with z = (q, qdot) - x_ref[k] (DLCC_ERROR_COORDINATES 1) or z = (q, qdot) (0), phi_j(z) =
 * prod_i z_i^basis[j][i], and D(q) (kg m^2) the robot's mass matrix at the payload rating.
 * Units: q rad, qdot rad/s, tau N m, at the joints base to tool in the robot document's joint
 * order; a positive torque drives its joint towards positive angles.
 *
 * Cost per tick (counted from the generated code): {ops}.
 */
#ifndef DLCC_CONTROLLER_H
#define DLCC_CONTROLLER_H

#include <stdint.h>

#ifndef DLCC_FLOAT
#define DLCC_FLOAT 0 /* 1: float32 arithmetic (-DDLCC_FLOAT=1, for an FPU like the Cortex-M4F's) */
#endif
#ifndef DLCC_CLAMP
#define DLCC_CLAMP 0 /* 1: dlcc_step clamps the torque into the envelope; 0: it only flags */
#endif

#if DLCC_FLOAT
typedef float dlcc_real;
#else
typedef double dlcc_real;
#endif
/* the table's storage type: float when every row value is float32-exact (as the solver exports) */
typedef {"float" if v["exact"] else "double"} dlcc_table_real;

{defines}

/* dlcc_step / dlcc_law return value: a bit set */
#define DLCC_FLAG_ENVELOPE 1 /* the torque left the actuator envelope by more than the allowance */
#define DLCC_FLAG_PAST_END 2 /* tick beyond the last row: the last row was used */
#define DLCC_FLAG_SINGULAR 4 /* D(q) not positive definite: tau = u_ff (no feedback) */

typedef struct {{
  dlcc_real pending[DLCC_N]; /* torque computed at the previous tick (DLCC_DELAY_TICKS 1) */
  int primed;                /* 0 until the first dlcc_step */
}} dlcc_state;

/* Reset the controller state before tick 0. */
void dlcc_init(dlcc_state *s);

/* One controller tick: read q (rad) and qdot (rad/s) at t_k, write the torque to apply (N m) until
 * the next tick (with DLCC_DELAY_TICKS 1: the torque computed at the previous tick; at tick 0 the
 * tick-0 torque). Checks the speed-dependent actuator envelope at qdot (clamps with DLCC_CLAMP 1).
 * Returns DLCC_FLAG_* bits (0: nothing to report). */
int dlcc_step(dlcc_state *s, uint32_t tick, const dlcc_real q[DLCC_N], const dlcc_real qdot[DLCC_N],
              dlcc_real tau[DLCC_N]);

/* The law alone at row `tick` (no delay, no envelope): what the verification evaluates. */
int dlcc_law(uint32_t tick, const dlcc_real q[DLCC_N], const dlcc_real qdot[DLCC_N], dlcc_real tau[DLCC_N]);

/* The table's reference state x_ref at row `tick` (rad, rad/s; the last row past the end). */
void dlcc_reference(uint32_t tick, dlcc_real q_ref[DLCC_N], dlcc_real qdot_ref[DLCC_N]);

/* D(q) (kg m^2, row-major DLCC_N x DLCC_N) at the payload rating, as the law uses it. */
void dlcc_mass_matrix(const dlcc_real q[DLCC_N], dlcc_real D[DLCC_N * DLCC_N]);

/* The table (dlcc_table.c): per row the coefficients c_j, u_ff (N m) and x_ref (rad, rad/s). */
extern const dlcc_table_real dlcc_coefficients[DLCC_ROWS][DLCC_BASIS];
extern const dlcc_table_real dlcc_u_ff[DLCC_ROWS][DLCC_N];
extern const dlcc_table_real dlcc_x_ref[DLCC_ROWS][2 * DLCC_N];

#endif
"""


def _source(table: GainTable, terms: list[tuple[int, int, int, tuple[int, ...]]], mass_body: str, work: int) -> str:
    n = table.dof
    a = np.array([[float(x.get("stall_torque", 0.0)), float(x.get("no_load_speed", 0.0)),
                   float(x.get("gear_ratio", 1.0) or 1.0)] for x in table.actuators]).reshape(-1, 3)  # fmt: skip
    if len(a) != n:
        a = np.zeros((n, 3))
    known = (a[:, 0] > 0) & (a[:, 1] > 0) & (a[:, 2] > 0)
    slope = np.where(known, a[:, 0] / np.where(known, a[:, 1], 1.0), 0.0)
    allowance = ENVELOPE_ALLOWANCE * float(np.max(np.where(known, a[:, 0] * a[:, 2], 0.0), initial=0.0))
    nt = max(1, len(terms))
    tj = ", ".join(str(t[0]) for t in terms) or "0"
    tk = ", ".join(str(t[1]) for t in terms) or "0"
    tm = ", ".join(str(t[2]) for t in terms) or "0"
    te = ",\n".join("  {" + ", ".join(str(p) for p in t[3]) + "}" for t in terms)
    te = te or "  {" + ", ".join(["0"] * 2 * n) + "}"
    rinv = _rows(table.R_inverse, "DLCC_R")

    def vec(x: np.ndarray) -> str:
        return ", ".join(f"DLCC_R({_lit(v)})" for v in x)

    return f"""/* dlcc_controller.c: the law of the exported gain table (see dlcc_controller.h). Generated. */
#include "dlcc_controller.h"

#include <math.h>

#if DLCC_FLOAT
#define DLCC_SIN sinf
#define DLCC_COS cosf
#define DLCC_SQRT sqrtf
#else
#define DLCC_SIN sin
#define DLCC_COS cos
#define DLCC_SQRT sqrt
#endif
#define DLCC_R(x) ((dlcc_real)(x))

#define DLCC_TERMS {len(terms)}

/* nonzero dphi_j/dz_(N+k) = mult * prod_i z_i^exp[i]: basis index j, joint k, mult, exp */
static const uint16_t grad_basis[{nt}] = {{{tj}}};
static const uint8_t grad_joint[{nt}] = {{{tk}}};
static const uint8_t grad_mult[{nt}] = {{{tm}}};
static const uint8_t grad_exp[{nt}][2 * DLCC_N] = {{
{te}
}};

static const dlcc_real R_inverse[DLCC_N][DLCC_N] = {{
{rinv}
}};

/* actuator envelope per joint (app/gateway/envelope.py): stall torque tau_s (N m, motor side),
 * tau_s / no-load speed (N m s/rad), gear ratio r; known 0: the joint is not checked */
static const dlcc_real act_stall[DLCC_N] = {{{vec(a[:, 0])}}};
static const dlcc_real act_slope[DLCC_N] = {{{vec(slope)}}};
static const dlcc_real act_ratio[DLCC_N] = {{{vec(a[:, 2])}}};
static const uint8_t act_known[DLCC_N] = {{{", ".join(str(int(k)) for k in known)}}};
#define DLCC_ENVELOPE_ALLOWANCE_NM DLCC_R({_lit(allowance)})

void dlcc_mass_matrix(const dlcc_real q[DLCC_N], dlcc_real D[DLCC_N * DLCC_N]) {{
  dlcc_real w[{work}];
{mass_body}
}}

/* Solve D x = b in place (b := x) by Cholesky (D := its factor); 0 if D is not positive definite. */
static int cholesky_solve(dlcc_real D[DLCC_N * DLCC_N], dlcc_real b[DLCC_N]) {{
  int i, j, k;
  for (j = 0; j < DLCC_N; ++j) {{
    dlcc_real d = D[j * DLCC_N + j];
    for (k = 0; k < j; ++k) d -= D[j * DLCC_N + k] * D[j * DLCC_N + k];
    if (!(d > 0)) return 0;
    d = DLCC_SQRT(d);
    D[j * DLCC_N + j] = d;
    for (i = j + 1; i < DLCC_N; ++i) {{
      dlcc_real s = D[i * DLCC_N + j];
      for (k = 0; k < j; ++k) s -= D[i * DLCC_N + k] * D[j * DLCC_N + k];
      D[i * DLCC_N + j] = s / d;
    }}
  }}
  for (i = 0; i < DLCC_N; ++i) {{
    dlcc_real s = b[i];
    for (k = 0; k < i; ++k) s -= D[i * DLCC_N + k] * b[k];
    b[i] = s / D[i * DLCC_N + i];
  }}
  for (i = DLCC_N - 1; i >= 0; --i) {{
    dlcc_real s = b[i];
    for (k = i + 1; k < DLCC_N; ++k) s -= D[k * DLCC_N + i] * b[k];
    b[i] = s / D[i * DLCC_N + i];
  }}
  return 1;
}}

static uint32_t row_of(uint32_t tick) {{ return tick < DLCC_ROWS ? tick : DLCC_ROWS - 1u; }}

int dlcc_law(uint32_t tick, const dlcc_real q[DLCC_N], const dlcc_real qdot[DLCC_N], dlcc_real tau[DLCC_N]) {{
  const uint32_t r = row_of(tick);
  dlcc_real z[2 * DLCC_N], v[DLCC_N], D[DLCC_N * DLCC_N];
  int i, k, t, flags = tick >= DLCC_ROWS ? DLCC_FLAG_PAST_END : 0;
  for (i = 0; i < DLCC_N; ++i) {{
    z[i] = q[i];
    z[DLCC_N + i] = qdot[i];
    v[i] = 0;
  }}
#if DLCC_ERROR_COORDINATES
  for (i = 0; i < 2 * DLCC_N; ++i) z[i] -= (dlcc_real)dlcc_x_ref[r][i];
#endif
  for (t = 0; t < DLCC_TERMS; ++t) {{
    dlcc_real p = (dlcc_real)grad_mult[t] * (dlcc_real)dlcc_coefficients[r][grad_basis[t]];
    for (i = 0; i < 2 * DLCC_N; ++i) {{
      int e;
      for (e = 0; e < grad_exp[t][i]; ++e) p *= z[i];
    }}
    v[grad_joint[t]] += p;
  }}
  dlcc_mass_matrix(q, D);
  if (!cholesky_solve(D, v)) {{
    flags |= DLCC_FLAG_SINGULAR;
    for (i = 0; i < DLCC_N; ++i) v[i] = 0;
  }}
  for (k = 0; k < DLCC_N; ++k) {{
    dlcc_real s = 0;
    for (i = 0; i < DLCC_N; ++i) s += R_inverse[k][i] * v[i];
    tau[k] = (dlcc_real)dlcc_u_ff[r][k] + DLCC_R(0.5 * DLCC_SIGN) * s;
  }}
  return flags;
}}

void dlcc_init(dlcc_state *s) {{
  int i;
  for (i = 0; i < DLCC_N; ++i) s->pending[i] = 0;
  s->primed = 0;
}}

int dlcc_step(dlcc_state *s, uint32_t tick, const dlcc_real q[DLCC_N], const dlcc_real qdot[DLCC_N],
              dlcc_real tau[DLCC_N]) {{
  dlcc_real u[DLCC_N];
  int i, flags = dlcc_law(tick, q, qdot, u);
  if (!s->primed) {{
    for (i = 0; i < DLCC_N; ++i) s->pending[i] = u[i];
    s->primed = 1;
  }}
  for (i = 0; i < DLCC_N; ++i) {{
#if DLCC_DELAY_TICKS
    tau[i] = s->pending[i];
    s->pending[i] = u[i];
#else
    tau[i] = u[i];
#endif
  }}
  for (i = 0; i < DLCC_N; ++i) {{
    dlcc_real motor, hi, lo;
    if (!act_known[i]) continue;
    motor = act_ratio[i] * qdot[i];
    hi = act_ratio[i] * (act_stall[i] - act_slope[i] * motor);
    lo = act_ratio[i] * (-act_stall[i] - act_slope[i] * motor);
    if (tau[i] > hi + DLCC_ENVELOPE_ALLOWANCE_NM || tau[i] < lo - DLCC_ENVELOPE_ALLOWANCE_NM)
      flags |= DLCC_FLAG_ENVELOPE;
#if DLCC_CLAMP
    if (tau[i] > hi) tau[i] = hi;
    if (tau[i] < lo) tau[i] = lo;
#endif
  }}
  return flags;
}}

void dlcc_reference(uint32_t tick, dlcc_real q_ref[DLCC_N], dlcc_real qdot_ref[DLCC_N]) {{
  const uint32_t r = row_of(tick);
  int i;
  for (i = 0; i < DLCC_N; ++i) {{
    q_ref[i] = (dlcc_real)dlcc_x_ref[r][i];
    qdot_ref[i] = (dlcc_real)dlcc_x_ref[r][DLCC_N + i];
  }}
}}
"""


def _table(table: GainTable, exact: bool) -> str:
    wrap = "DLCC_T"
    cast = "float" if exact else "double"
    return f"""/* dlcc_table.c: the gain table's rows as const arrays (flash on a microcontroller). Generated.
 * {len(table.time)} rows at {table.rate_hz:g} Hz; values are {"float32-exact" if exact else "double"}. */
#include "dlcc_controller.h"

#define {wrap}(x) (({cast})(x))

const dlcc_table_real dlcc_coefficients[DLCC_ROWS][DLCC_BASIS] = {{
{_rows(table.coefficients, wrap)}
}};

const dlcc_table_real dlcc_u_ff[DLCC_ROWS][DLCC_N] = {{
{_rows(table.u_ff, wrap)}
}};

const dlcc_table_real dlcc_x_ref[DLCC_ROWS][2 * DLCC_N] = {{
{_rows(table.x_ref, wrap)}
}};
"""


EXAMPLE_MAIN = r"""/* example_main.c: replay states through the controller and print its torques.
 *
 *   ./example            the reference x_ref with 0.01 rad added to every angle, every row
 *   ./example - < FILE   recorded states, one line per tick: tick q_1..q_N qdot_1..qdot_N
 *
 * Output: one line per tick: tick tau_1..tau_N (N m) flags. */
#include <stdio.h>

#include "dlcc_controller.h"

static void print_tick(uint32_t tick, const dlcc_real tau[DLCC_N], int flags) {
  int i;
  printf("%lu", (unsigned long)tick);
  for (i = 0; i < DLCC_N; ++i) printf(" %.17g", (double)tau[i]);
  printf(" %d\n", flags);
}

int main(int argc, char **argv) {
  dlcc_state s;
  dlcc_real q[DLCC_N], qdot[DLCC_N], tau[DLCC_N];
  uint32_t tick;
  int i;
  dlcc_init(&s);
  if (argc > 1 && argv[1][0] == '-') {
    unsigned long k;
    while (scanf("%lu", &k) == 1) {
      double x;
      for (i = 0; i < 2 * DLCC_N; ++i) {
        if (scanf("%lf", &x) != 1) return 1;
        if (i < DLCC_N) q[i] = (dlcc_real)x; else qdot[i - DLCC_N] = (dlcc_real)x;
      }
      print_tick((uint32_t)k, tau, dlcc_step(&s, (uint32_t)k, q, qdot, tau));
    }
    return 0;
  }
  for (tick = 0; tick < DLCC_ROWS; ++tick) {
    dlcc_reference(tick, q, qdot);
    for (i = 0; i < DLCC_N; ++i) q[i] += (dlcc_real)0.01;
    print_tick(tick, tau, dlcc_step(&s, tick, q, qdot, tau));
  }
  return 0;
}
"""

MAKEFILE = """# Desktop build of the exported controller (docs/firmware.md). `make` builds both examples;
# `make cortex-m4` the float32 objects for a Cortex-M4F (no library calls beyond sinf, cosf, sqrtf:
# -fno-tree-loop-distribute-patterns keeps GCC from turning zeroing loops into memset).
CC ?= cc
CFLAGS ?= -std=c99 -Wall -Wextra -Werror -O2
SRC = dlcc_controller.c dlcc_table.c
ARM_CC ?= arm-none-eabi-gcc
ARM_FLAGS = -std=c99 -Wall -Wextra -Werror -mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard -Os \\
\t-ffunction-sections -fdata-sections -fno-tree-loop-distribute-patterns -DDLCC_FLOAT=1

all: example example_f32

example: $(SRC) example_main.c dlcc_controller.h
\t$(CC) $(CFLAGS) -o $@ $(SRC) example_main.c -lm

example_f32: $(SRC) example_main.c dlcc_controller.h
\t$(CC) $(CFLAGS) -DDLCC_FLOAT=1 -o $@ $(SRC) example_main.c -lm

libdlcc.so: $(SRC) dlcc_controller.h
\t$(CC) $(CFLAGS) -fPIC -shared -o $@ $(SRC) -lm

cortex-m4: $(SRC) dlcc_controller.h
\t$(ARM_CC) $(ARM_FLAGS) -c dlcc_controller.c -o dlcc_controller.m4.o
\t$(ARM_CC) $(ARM_FLAGS) -c dlcc_table.c -o dlcc_table.m4.o
\tarm-none-eabi-size dlcc_controller.m4.o dlcc_table.m4.o

clean:
\trm -f example example_f32 libdlcc.so *.o

.PHONY: all clean cortex-m4
"""
