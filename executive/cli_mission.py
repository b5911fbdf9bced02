"""`bcov-mission validate` and `bcov-mission schema`: check a mission file, print its JSON Schema."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from executive.cli_common import fail, handles_errors
from planner.mission import Mission, load, mission_schema

__all__ = ["register", "summary", "output_schema"]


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


def output_schema(tp: type) -> dict:
    """The JSON Schema of a JSON output (``status --json``: MissionStatus; ``log info --json``:
    LogInfo).  Every field's description ends in its unit in brackets; the message tag too."""
    import msgspec

    schema = msgspec.json.schema(tp)
    for struct in schema["$defs"].values():
        for name, prop in struct.get("properties", {}).items():
            if name == "type" and "description" not in prop:  # the msgspec tag of a bus message
                prop["description"] = "Message type tag [enum]"
    return schema


@handles_errors
def schema_cmd(
    status: bool = typer.Option(False, "--status", help="The JSON Schema of `status --json` instead (each field's unit in brackets)."),
    log_info: bool = typer.Option(False, "--log-info", help="The JSON Schema of `log info --json` instead (each field's unit in brackets)."),
) -> None:
    """Print the JSON Schema of the mission file format (or of a JSON output)."""
    if status and log_info:
        fail("--status and --log-info exclude each other")
    if status:
        from executive.messages import MissionStatus

        schema = output_schema(MissionStatus)
    elif log_info:
        from executive.log_tools import LogInfo

        schema = output_schema(LogInfo)
    else:
        schema = mission_schema()
    typer.echo(json.dumps(schema, indent=2))


def register(app: typer.Typer) -> None:
    app.command("validate")(validate_cmd)
    app.command("schema")(schema_cmd)
