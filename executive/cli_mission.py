"""`bcov-mission validate` and `bcov-mission schema`: check a mission file, print its JSON Schema."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from executive.cli_common import handles_errors
from planner.mission import Mission, load, mission_schema

__all__ = ["register", "summary"]


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" if n == 1 else f"{n} {word}s"


def summary(mission: Mission) -> str:
    """One line: name, objects by shape, team, sensor band."""
    kinds = [(k, sum(1 for o in mission.objects if getattr(o, k) is not None)) for k in ("circle", "polygon", "ellipse")]
    shapes = ", ".join(_plural(n, k) for k, n in kinds if n)
    team, sensor = mission.team, mission.sensor
    return (
        f"{mission.name}: {_plural(len(mission.objects), 'object')} ({shapes}), "
        f"{_plural(team.robots, 'robot')} at speed {team.speed:g}, "
        f"r_min {sensor.r_min:g}, r_max {sensor.r_max:g}, depot ({mission.depot.position[0]:g}, "
        f"{mission.depot.position[1]:g})"
    )


@handles_errors
def validate_cmd(
    mission: Path = typer.Argument(..., help="Mission file (TOML).", metavar="MISSION", show_default=False),
) -> None:
    """Check a mission file and print a one-line summary (exit 2 on the first error)."""
    typer.echo(f"ok {summary(load(mission))}")


@handles_errors
def schema_cmd() -> None:
    """Print the JSON Schema of the mission file format."""
    typer.echo(json.dumps(mission_schema(), indent=2))


def register(app: typer.Typer) -> None:
    app.command("validate")(validate_cmd)
    app.command("schema")(schema_cmd)
