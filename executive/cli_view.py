"""``bcov-mission view``: the live Foxglove view of a running mission."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from executive import bus as busmod
from executive.cli_common import fail, handles_errors

__all__ = ["register"]


@handles_errors
def view(
    connect: list[str] = typer.Option([busmod.DEFAULT_ENDPOINT], "--connect", help="Zenoh router endpoint(s) of the mission."),
    foxglove: str = typer.Option("127.0.0.1:8765", "--foxglove", help="[HOST:]PORT the Foxglove WebSocket server listens on (host: loopback unless given)."),
    mission: Optional[Path] = typer.Option(None, "--mission", help="Mission file: the site's objects and sensor band, and the mission name."),
    zenoh_config: Optional[Path] = typer.Option(None, "--zenoh-config", help="Zenoh JSON5 config (replaces the built-in)."),
    credentials: Optional[Path] = typer.Option(None, "--credentials", help="Credentials directory: the operator role's config (view and service calls)."),
    backlog: int = typer.Option(256, "--backlog", min=1, help="Most messages buffered per Foxglove client (a slow client loses the oldest)."),
) -> None:
    """Serve the mission live to Foxglove (ws://HOST:PORT): the recorder's channels, and the operator commands as services."""
    from executive.foxglove_live import ViewConfig, main, parse_listen
    from executive.security import ROLE_OPERATOR, resolve_zenoh_config

    try:
        host, port = parse_listen(foxglove)
    except ValueError as exc:
        fail(str(exc))
    zconf = resolve_zenoh_config(ROLE_OPERATOR, credentials, zenoh_config, connect=connect)
    cfg = ViewConfig(connect=list(connect), host=host, port=port, zenoh_config=zconf,
                     mission=str(mission) if mission else None, backlog=backlog)
    try:
        code = main(cfg)
    except Exception as exc:  # noqa: BLE001 - the SDK's bind error and zenoh.ZError have no stable base class
        if type(exc).__module__.startswith("zenoh") or type(exc).__name__ == "ZError":
            fail(f"zenoh: {exc}")
        if isinstance(exc, (RuntimeError, OSError)):
            fail(f"cannot serve Foxglove on {host}:{port}: {exc}")
        raise
    raise typer.Exit(code)


def register(app: typer.Typer) -> None:
    """Add ``view`` to the ``bcov-mission`` app."""
    app.command("view")(view)
