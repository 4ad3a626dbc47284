"""The ``dlcc`` command: ``solve``, ``robots``, ``study``, the service commands (``serve``, ``worker``, ``db``) and
the gateway simulator (``gateway-sim``), each registered by its own module; ``dlcc --version``.

Help is plain text (``rich_markup_mode=None``): typer's rich panels print a ``<bool>`` type on
every flag, which reads as if the flag took a value."""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError
from importlib.metadata import version as package_version

import typer

from app.cli.export import register as register_export
from app.cli.gateway import register as register_gateway
from app.cli.robots import register as register_robots
from app.cli.service import register as register_service
from app.cli.solve import register as register_solve
from app.cli.study import register as register_study

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    rich_markup_mode=None,
    help="Dynamic load carrying capacity of manipulators.",
)


def dlcc_version() -> str:
    """The installed package's version (``pyproject.toml``), or ``unknown`` from a bare checkout."""
    try:
        return package_version("dlcc")
    except PackageNotFoundError:
        return "unknown"


def _print_version(value: bool) -> None:
    if value:
        typer.echo(f"dlcc {dlcc_version()}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(
        False, "--version", callback=_print_version, is_eager=True, help="Print the version and exit."
    ),
) -> None:
    """Dynamic load carrying capacity of manipulators."""


register_solve(app)
register_robots(app)
register_study(app)
register_service(app)
register_gateway(app)
register_export(app)


def main() -> None:
    app()

