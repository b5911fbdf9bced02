"""CLI: ``credentials`` (per-mission users, ACL and TLS files) and ``connect-check``."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from executive import bus as busmod
from executive.cli_common import fail, handles_errors

__all__ = ["register"]


def _mission_name_and_team(mission: str) -> tuple[str, int | None]:
    """A mission file gives its name and team size; anything else is the name itself."""
    path = Path(mission)
    if path.suffix == ".toml" or path.is_file():
        from planner.mission import load

        loaded = load(path)
        return loaded.name, loaded.team.robots
    return mission, None


def register(app: typer.Typer) -> None:
    @app.command("credentials")
    @handles_errors
    def credentials(
        mission: str = typer.Argument(..., help="Mission file (.toml) or mission name."),
        out: Path = typer.Option(..., "--out", "-o", help="Directory to write (created 0700)."),
        robots: Optional[int] = typer.Option(
            None, "--robots", "-k", min=1,
            help="Robot users r1..rK (default: the mission's team size). Include spares for `robot add`.",
        ),
        tls: bool = typer.Option(False, "--tls", help="Also write a private CA and certificates; use tls/ endpoints with mutual TLS."),
        listen: list[str] = typer.Option([], "--listen", help=f"Router endpoint(s) [default: {busmod.DEFAULT_HOST_PORT}]."),
        connect: list[str] = typer.Option([], "--connect", help=f"Client endpoint(s) [default: {busmod.DEFAULT_HOST_PORT}]."),
        host: list[str] = typer.Option([], "--host", help="Extra DNS name or IP for the router certificate (--tls)."),
        days: int = typer.Option(365, "--days", min=1, help="Certificate validity (--tls)."),
        force: bool = typer.Option(False, "--force", help="Overwrite existing credentials in --out."),
    ) -> None:
        """Generate per-mission credentials: a user per robot, supervisor, recorder and operator."""
        from executive import security
        name, team = _mission_name_and_team(mission)
        count = robots if robots is not None else team
        if count is None:
            fail("--robots K is required when MISSION is a name, not a mission file")
        creds = security.generate(
            name, count, out, tls=tls, listen=listen or None, connect=connect or None,
            hosts=host, days=days, force=force,
        )
        typer.echo(f"credentials for mission '{creds.mission}' (keys {creds.prefix}/**) in {creds.directory}")
        typer.echo("copy to each machine exactly these files (mode 0600; paths inside are relative to their folder):")
        for role in (security.ROLE_SUPERVISOR, *creds.robots):
            where = "supervisor host" if role == security.ROLE_SUPERVISOR else f"robot {role}"
            typer.echo(f"  {where}: {' '.join(security.machine_files(role, tls=creds.tls))}")
        keeps = f"; {security.CA_KEY} stays here with the operator, needed by no running process" if creds.tls else ""
        typer.echo(f"  operator: keeps this whole folder (status/record use --credentials {creds.directory}){keeps}")

    @app.command("connect-check")
    @handles_errors
    def connect_check(
        role: str = typer.Argument(..., help="Role to authenticate as: r1.., recorder, operator."),
        credentials_dir: Path = typer.Option(..., "--credentials", help="Credentials directory."),
        connect: list[str] = typer.Option([], "--connect", help="Router endpoint(s), overriding the file's."),
    ) -> None:
        """Open a session as ROLE against the router and report whether it is accepted."""
        from executive import security
        if role == security.ROLE_SUPERVISOR:
            fail("the supervisor is the router; check a client role (r1, recorder, operator)")
        config = security.config_for(role, credentials_dir, connect=connect or None)
        try:
            session = security.open_session(config)
        except security.SessionOpenError as exc:
            fail(str(exc), 1)
        with session:
            routers = [str(z) for z in session.info.routers_zid()]
        if not routers:
            fail(f"{role} opened a session but sees no router", 1)
        typer.echo(f"ok: {role} authenticated to router {routers[0]}")
