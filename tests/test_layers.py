"""The import layers (issue 29, items 1 and 2): ``lint-imports`` keeps the contracts in
``pyproject.toml`` (schemas < solver < services < api, web, worker < cli; inside the solver
robots, gains < problem < nlp, verify < run < design < robust, report < pipeline; the app never
imports the worker; the ``dlcc`` commands are siblings), every package of ``app`` and of
``app.solver`` has a layer, and, independently of the contracts, the graph of packages (``app.*``
and ``worker``) and the graph of the modules (file by file, lazy and ``TYPE_CHECKING`` imports included) has no
cycle."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import grimp
import pytest

REPO = Path(__file__).resolve().parents[1]
CONFIG = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["importlinter"]
LINT_IMPORTS = Path(sys.executable).with_name("lint-imports")


def _lint_imports(root: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(root)}
    return subprocess.run(
        [str(LINT_IMPORTS), "--no-cache", "--no-logo"], cwd=root, env=env, capture_output=True, text=True, timeout=120
    )


def _layer_modules(contract: str = "layers") -> set[str]:
    (layers,) = [c["layers"] for c in CONFIG["contracts"] if c["id"] == contract]
    return {name.strip() for layer in layers for name in layer.replace(":", "|").split("|")}


def test_the_import_contracts_are_kept() -> None:
    r = _lint_imports(REPO)
    assert r.returncode == 0, r.stdout + r.stderr
    assert f"Contracts: {len(CONFIG['contracts'])} kept, 0 broken." in r.stdout, r.stdout


def test_an_upward_import_breaks_the_layers(tmp_path: Path) -> None:
    """The contracts are not vacuous: the services floor importing a page module is reported."""
    for package in ("app", "worker"):
        shutil.copytree(REPO / package, tmp_path / package, ignore=shutil.ignore_patterns("__pycache__", "static"))
    shutil.copy(REPO / "pyproject.toml", tmp_path)
    with (tmp_path / "app" / "services" / "jobs.py").open("a") as fh:
        fh.write("\nfrom app.web import forms  # noqa: E402\n")
    with (tmp_path / "app" / "solver" / "verify" / "plants.py").open("a") as fh:  # verify shares no NLP code
        fh.write("\nfrom app.solver.nlp import structured  # noqa: E402\n")
    r = _lint_imports(tmp_path)
    assert r.returncode == 1
    assert "BROKEN" in r.stdout and "app.services.jobs -> app.web.forms" in r.stdout, r.stdout
    assert "app.solver.verify.plants -> app.solver.nlp.structured" in r.stdout, r.stdout


def test_every_package_of_the_app_has_a_layer() -> None:
    children = {
        f"app.{p.stem}"
        for p in (REPO / "app").iterdir()
        if (p.suffix == ".py" and p.stem != "__init__") or (p / "__init__.py").is_file()
    }
    assert children <= _layer_modules(), children - _layer_modules()
    assert "worker" in _layer_modules()


def test_the_solver_top_holds_the_roles_and_every_step_has_a_layer() -> None:
    solver = REPO / "app" / "solver"
    top = sorted(p.stem for p in solver.glob("*.py") if p.stem != "__init__")
    assert len(top) <= 6, top
    children = {f"app.solver.{name}" for name in top} | {
        f"app.solver.{p.name}" for p in solver.iterdir() if (p / "__init__.py").is_file()
    }
    assert children == _layer_modules("solver-steps"), children ^ _layer_modules("solver-steps")


def _package(module: str) -> str:
    """``app.services.jobs`` -> ``app.services``; every module of the worker -> ``worker``."""
    return "worker" if module.split(".")[0] == "worker" else ".".join(module.split(".")[:2])


def test_the_packages_import_each_other_without_a_cycle() -> None:
    graph = grimp.build_graph("app", "worker")
    edges = {
        (_package(m), _package(i))
        for m in graph.modules
        for i in graph.find_modules_directly_imported_by(m)
        if _package(m) != _package(i)
    }
    assert ("worker", "app.services") in edges  # the graph was read
    # Kahn's algorithm: peel off packages that no remaining package imports; a cycle is what is left
    left = {p for edge in edges for p in edge}
    while True:
        imported = {i for m, i in edges if m in left and i in left}
        free = left - imported
        if not free:
            break
        left -= free
    assert not left, sorted((m, i) for m, i in edges if m in left and i in left)


def _cycles(graph: grimp.ImportGraph, prefixes: tuple[str, ...]) -> list[tuple[str, str]]:
    """The import edges between the graph's modules under ``prefixes`` that lie on a cycle (or
    between two cycles); empty if the modules import each other without one."""
    modules = {m for m in graph.modules if m.startswith(prefixes)}
    edges = {(m, i) for m in modules for i in graph.find_modules_directly_imported_by(m) if i in modules and i != m}
    # peel off modules that no remaining module imports, or that import none: a cycle is what is left
    left = set(modules)
    while True:
        inner = [(m, i) for m, i in edges if m in left and i in left]
        free = left - {i for _, i in inner} or left - {m for m, _ in inner}
        if not free:
            break
        left -= free
    return sorted((m, i) for m, i in edges if m in left and i in left)


def test_the_modules_import_each_other_without_a_cycle() -> None:
    """File by file, over every module of ``app`` and ``worker``: an import inside a function
    (a "lazy" import) and a ``TYPE_CHECKING`` import count like any other, since grimp reads
    every import statement of a file. What two modules both need goes down into a third (the
    gateway's client and upload share ``app.gateway.link``; a helper of the transcription reads
    its layout, it does not import the transcription back)."""
    graph = grimp.build_graph("app", "worker")
    assert "app.solver.nlp.stage_bounds" in graph.find_modules_directly_imported_by("app.solver.nlp.transcription")
    assert "app.gateway.upload" in graph.find_modules_directly_imported_by("app.gateway.client")  # the graph was read
    assert _cycles(graph, ("app.", "worker")) == []


def test_a_lazy_or_type_checking_import_closes_a_cycle(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The cycle check is not vacuous: a function-level import one way and a ``TYPE_CHECKING``
    import the other way are a cycle."""
    package = tmp_path / "cyclepkg"
    package.mkdir()
    (package / "__init__.py").write_text("")
    (package / "base.py").write_text("")
    (package / "client.py").write_text("from cyclepkg import base\n\ndef upload():\n    from cyclepkg import upload\n")
    (package / "upload.py").write_text(
        "from typing import TYPE_CHECKING\nfrom cyclepkg import base\n"
        "if TYPE_CHECKING:\n    from cyclepkg import client\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    graph = grimp.build_graph("cyclepkg", cache_dir=None)
    cycle = [("cyclepkg.client", "cyclepkg.upload"), ("cyclepkg.upload", "cyclepkg.client")]
    assert _cycles(graph, ("cyclepkg.",)) == cycle
    (package / "upload.py").write_text("from cyclepkg import base\n")
    assert _cycles(grimp.build_graph("cyclepkg", cache_dir=None), ("cyclepkg.",)) == []
