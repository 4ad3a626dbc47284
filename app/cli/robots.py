"""``dlcc robots``: the library arms a job can name (``{"robot": {"type": "library", "name": ...}}``),
the same listing as ``GET /api/v1/robots``."""

from __future__ import annotations

import json

import typer
from rich.console import Console
from rich.table import Table

ROBOTS_EPILOG = 'Example: dlcc robots, then a job with "robot": {"type": "library", "name": "ur5"}.'


def robots(json_out: bool = typer.Option(False, "--json", help="Print the listing as JSON.")) -> None:
    """List the library robots: name, joints, source file and default tool link."""
    from app.services.robots import robot_list

    listing = robot_list()
    if json_out:
        typer.echo(json.dumps(listing.model_dump(mode="json")))
        return
    if not listing.installed:
        typer.echo(f"error: {listing.message}", err=True)
        raise typer.Exit(1)
    table = Table(title="Library robots")
    for column in ("name", "title", "DOF", "default tool", "source"):
        table.add_column(column)
    for r in listing.robots:
        table.add_row(r.name, r.title, str(r.dof), r.tool_link, r.source)
    Console().print(table)


def register(app: typer.Typer) -> None:
    """Add ``robots`` to the ``dlcc`` command."""
    app.command("robots", short_help="List the library robots.", epilog=ROBOTS_EPILOG)(robots)
