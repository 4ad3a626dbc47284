"""The code's shape (issue 29): no function of ``app`` over ``MAX_FUNCTION_LINES`` lines and no
module over ``MAX_MODULE_LINES`` lines, except the modules in ``OVERSIZED_MODULES``."""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
APP = REPO / "app"
MAX_FUNCTION_LINES = 80  # ``def`` line to last line, decorators excluded
MAX_MODULE_LINES = 500

# Modules allowed over MAX_MODULE_LINES: none. A module that outgrows the limit is split, not listed
# (the test fails while a listed module is back under the limit).
OVERSIZED_MODULES: frozenset[str] = frozenset()


def _long_functions(source: str) -> list[tuple[str, int, int]]:
    """``(name, first line, lines)`` of every function (methods and nested ones too) over the limit."""
    return [
        (node.name, node.lineno, node.end_lineno - node.lineno + 1)
        for node in ast.walk(ast.parse(source))
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
        and node.end_lineno is not None
        and node.end_lineno - node.lineno + 1 > MAX_FUNCTION_LINES
    ]


def _modules() -> dict[str, str]:
    return {p.relative_to(REPO).as_posix(): p.read_text() for p in sorted(APP.rglob("*.py"))}


def test_the_measure_counts_a_functions_lines() -> None:
    body = "        x = 1\n" * (MAX_FUNCTION_LINES - 1)  # with its def line: exactly the limit
    source = f"class A:\n    @staticmethod\n    def fits():\n{body}\n    async def over():\n{body}        x = 2\n"
    assert _long_functions(source) == [("over", 4 + MAX_FUNCTION_LINES, MAX_FUNCTION_LINES + 1)]


def test_no_function_is_over_the_limit() -> None:
    modules = _modules()
    assert "app/export/c_library.py" in modules and len(modules) > 100  # the tree was read
    long = {name: found for name, text in modules.items() if (found := _long_functions(text))}
    assert not long, long


def test_no_module_is_over_the_limit_but_the_listed_ones() -> None:
    sizes = {name: len(text.splitlines()) for name, text in _modules().items()}
    over = {name for name, lines in sizes.items() if lines > MAX_MODULE_LINES}
    assert over <= OVERSIZED_MODULES, {name: sizes[name] for name in over - OVERSIZED_MODULES}
    split = sorted(OVERSIZED_MODULES - over)
    assert not split, f"under the limit now, so off OVERSIZED_MODULES: {split}"
