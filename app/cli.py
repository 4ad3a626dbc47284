"""The ``dlcc`` command: ``solve``, ``study``, the service commands (``serve``, ``worker``, ``db``) and the
gateway simulator (``gateway-sim``), each registered by its own module."""

from __future__ import annotations

import typer

from app.gateway.cli import register as register_gateway
from app.service_cli import register as register_service
from app.solve_cli import register as register_solve
from app.study_cli import register as register_study

app = typer.Typer(add_completion=False, no_args_is_help=True, help="Dynamic load carrying capacity of manipulators.")

register_solve(app)
register_study(app)
register_service(app)
register_gateway(app)


def main() -> None:
    app()
