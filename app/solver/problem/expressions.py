"""A safe parser for trajectory formulas: one expression in ``t`` per joint.

Accepted: numbers, ``t``, named parameters (and ``pi``), ``+ - * / **``, unary minus, parentheses
and the functions ``sin cos tan exp log sqrt`` of one argument. The text is parsed with
:func:`ast.parse` into a syntax tree that is walked node by node into a CasADi expression; no
user text ever reaches ``eval``/``exec``/``compile`` of code. Anything else is a
:class:`~app.solver.errors.SpecError` naming the field.
"""

from __future__ import annotations

import ast
import math
from collections.abc import Mapping

import casadi as ca

from app.solver.errors import SpecError

FUNCTIONS = {"sin": ca.sin, "cos": ca.cos, "tan": ca.tan, "exp": ca.exp, "log": ca.log, "sqrt": ca.sqrt}
CONSTANTS = {"pi": math.pi}
MAX_LENGTH = 2000
MAX_NODES = 500

_BINOPS = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.Pow: "**"}


def parse_expression(text: str, t: ca.SX, parameters: Mapping[str, float], field: str) -> ca.SX:
    """Parse ``text`` into a CasADi expression of the scalar symbol ``t``."""
    if not isinstance(text, str) or not text.strip():
        raise SpecError(field, "empty expression")
    if len(text) > MAX_LENGTH:
        raise SpecError(field, f"expression longer than {MAX_LENGTH} characters")
    if "^" in text:
        raise SpecError(field, "'^' is not a power operator here; write '**'")
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        raise SpecError(field, f"not a valid formula ({exc.msg} at column {exc.offset})") from None
    except (RecursionError, MemoryError, ValueError):  # nesting too deep, or a huge integer literal
        raise SpecError(field, "formula too deeply nested or with a number too long to read") from None
    if sum(1 for _ in ast.walk(tree)) > MAX_NODES:
        raise SpecError(field, f"formula has more than {MAX_NODES} parts")
    for name in parameters:
        if name == "t" or name in FUNCTIONS:
            raise SpecError(f"{field}", f"parameter name '{name}' is reserved")
    try:
        return _build(tree.body, t, parameters, field)
    except RecursionError:
        raise SpecError(field, "formula too deeply nested") from None


def _finite(value: float, field: str) -> float:
    """A constant sub-result, refused unless finite (``1e308 * 10`` is inf, not an error, in Python)."""
    if not math.isfinite(value):
        raise SpecError(field, "a constant part of the formula is not a finite number")
    return value


def _build(node: ast.AST, t: ca.SX, params: Mapping[str, float], field: str):
    if isinstance(node, ast.Constant):
        if isinstance(node.value, bool) or not isinstance(node.value, int | float):
            raise SpecError(field, f"only numbers are allowed as constants, not {node.value!r}")
        try:
            value = float(node.value)
        except OverflowError:  # an integer literal beyond the float range (about 1.8e308)
            digits = len(str(node.value))
            raise SpecError(field, f"the number {str(node.value)[:12]}... ({digits} digits) is too large") from None
        if not math.isfinite(value):
            raise SpecError(field, "non-finite number")
        return value
    if isinstance(node, ast.Name):
        if node.id == "t":
            return t
        if node.id in params:
            return float(params[node.id])
        if node.id in CONSTANTS:
            return CONSTANTS[node.id]
        if node.id in FUNCTIONS:
            raise SpecError(field, f"'{node.id}' is a function; call it as {node.id}(...)")
        raise SpecError(field, f"unknown name '{node.id}' (use t, a parameter, or pi)")
    if isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
        a = _build(node.left, t, params, field)
        b = _build(node.right, t, params, field)
        op = type(node.op)
        constants = isinstance(a, float) and isinstance(b, float)
        if op is ast.Add:
            return _finite(a + b, field) if constants else a + b
        if op is ast.Sub:
            return _finite(a - b, field) if constants else a - b
        if op is ast.Mult:
            return _finite(a * b, field) if constants else a * b
        if op is ast.Div:
            if isinstance(b, float) and b == 0.0:
                raise SpecError(field, "division by zero")
            return _finite(a / b, field) if constants else a / b
        if isinstance(b, float) and abs(b) > 64:
            raise SpecError(field, "exponent larger than 64 in magnitude")
        if isinstance(a, float) and isinstance(b, float):
            return _constant_power(a, b, field)
        return a**b
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub | ast.UAdd):
        v = _build(node.operand, t, params, field)
        return -v if isinstance(node.op, ast.USub) else v
    if isinstance(node, ast.Call):
        if not isinstance(node.func, ast.Name):
            raise SpecError(field, "calls of anything but sin cos tan exp log sqrt are not allowed")
        if node.func.id not in FUNCTIONS:
            raise SpecError(field, f"function '{node.func.id}' is not allowed (sin cos tan exp log sqrt)")
        if node.keywords or len(node.args) != 1:
            raise SpecError(field, f"{node.func.id}() takes exactly one argument")
        arg = _build(node.args[0], t, params, field)
        return FUNCTIONS[node.func.id](arg)
    kind = type(node).__name__
    raise SpecError(field, f"'{kind}' is not allowed in a formula (numbers, t, parameters, + - * / **, functions)")


def _constant_power(a: float, b: float, field: str) -> float:
    try:
        v = a**b
    except (OverflowError, ZeroDivisionError):
        raise SpecError(field, f"{a:g}**{b:g} is not a finite number") from None
    if isinstance(v, complex) or not math.isfinite(v):
        raise SpecError(field, f"{a:g}**{b:g} is not a finite real number")
    return float(v)
