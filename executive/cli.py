"""The ``bcov-mission`` command line (typer).  Each command group lives in its
own ``cli_*`` module and registers itself here."""

from __future__ import annotations

import typer

from executive import cli_convert, cli_graph, cli_log, cli_mission, cli_plan, cli_run, cli_security, cli_simulate, cli_view

__all__ = ["app", "main"]

app = typer.Typer(
    name="bcov-mission",
    help="Multi-robot boundary-coverage missions: plan, simulate, run over Zenoh, record.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

for _module in (cli_mission, cli_graph, cli_plan, cli_simulate, cli_run, cli_log, cli_security, cli_convert, cli_view):
    _module.register(app)


def main() -> None:
    app()
