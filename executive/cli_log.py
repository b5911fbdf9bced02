"""``bcov-mission record`` and ``bcov-mission log info|paths|plot|replay|recover``."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Optional

import typer

from executive import bus as busmod
from executive.cli_common import fail, handles_errors
from executive.ros2.cli import ROS2, ROS2_CONNECT, ROS_DOMAIN
from executive.ros2.cli import options as ros2_options

__all__ = ["register", "log_app"]

log_app = typer.Typer(help="Inspect, plot, replay and recover recorder logs (MCAP).", no_args_is_help=True)


@handles_errors
def record(
    output: Path = typer.Option(..., "-o", "--output", help="MCAP file to write."),
    connect: list[str] = typer.Option([busmod.DEFAULT_ENDPOINT], "--connect", help="Zenoh router endpoint(s)."),
    mission: Optional[Path] = typer.Option(None, "--mission", help="Mission file: recorded, and used for the site."),
    zenoh_config: Optional[Path] = typer.Option(None, "--zenoh-config", help="Zenoh JSON5 config (replaces the built-in)."),
    credentials: Optional[Path] = typer.Option(None, "--credentials", help="Credentials directory: use the recorder role's config."),
    flush_interval: float = typer.Option(0.5, "--flush-interval", help="Seconds between chunk flushes (crash safety)."),
    ros2: bool = ROS2, ros_domain: Optional[int] = ROS_DOMAIN, ros2_connect: Optional[str] = ROS2_CONNECT,
) -> None:
    """Record all mission traffic (bcov/**) to FILE.mcap until Ctrl-C / SIGTERM."""
    from executive.recorder import RecorderConfig, main
    from executive.security import ROLE_RECORDER, resolve_zenoh_config

    if not flush_interval > 0:
        fail("--flush-interval must be positive")
    zconf = resolve_zenoh_config(ROLE_RECORDER, credentials, zenoh_config, connect=connect)
    cfg = RecorderConfig(output=str(output), connect=list(connect), zenoh_config=zconf,
                         mission=str(mission) if mission else None, command_line=list(sys.argv),
                         flush_interval=flush_interval, ros2=ros2_options(ros2, ros_domain, ros2_connect))
    try:
        code = main(cfg)
    except OSError as exc:
        fail(f"{output}: {exc.strerror or exc}")
    except Exception as exc:  # noqa: BLE001 - zenoh.ZError (bad config, no router) has no stable base class
        if type(exc).__module__.startswith("zenoh") or type(exc).__name__ == "ZError":
            fail(f"zenoh: {exc}")
        raise
    raise typer.Exit(code)


@log_app.command("check")
@handles_errors
def check(file: Path = typer.Argument(..., help="Recorder log (.mcap).")) -> None:
    """Replay the recorded event log through the mission core and confirm every recorded assignment (exit 1 at the first difference)."""
    from executive.log_tools import check_log, read_log

    res = check_log(read_log(str(file)))
    if not res.ok:
        typer.echo(f"difference: {res.difference}")
        raise typer.Exit(1)
    typer.echo(f"ok: {res.events} events replayed through the mission core, {res.assignments} assignments confirmed, "
               f"{res.revisions} revisions")


@log_app.command("info")
@handles_errors
def info(file: Path = typer.Argument(..., help="Recorder log (.mcap)."),
         as_json: bool = typer.Option(False, "--json", help="Machine-readable output.")) -> None:
    """Duration, robots, revisions, commands, messages per channel, drops, final coverage."""
    from dataclasses import asdict

    from executive.log_tools import format_info, log_info, read_log

    inf = log_info(read_log(str(file)))
    typer.echo(json.dumps(asdict(inf), indent=2) if as_json else format_info(inf))


@log_app.command("paths")
@handles_errors
def paths(file: Path = typer.Argument(..., help="Recorder log (.mcap)."),
          as_json: bool = typer.Option(False, "--json", help="The simulator's JSON shape {\"tours\": [...]}."),
          raw: bool = typer.Option(False, "--raw", help="Poses only (do not use the progress edges)."),
          geojson: Optional[Path] = typer.Option(None, "--geojson", help="Write the paths as WGS84 LineStrings (GeoJSON site logs).", metavar="OUT")) -> None:
    """Each robot's driven path reconstructed from the recorded poses."""
    from executive.log_tools import driven_paths, paths_json, read_log

    log = read_log(str(file))
    ps = driven_paths(log, use_progress=not raw)
    if geojson is not None:
        _paths_geojson(file, log, ps, geojson)
    if as_json:
        typer.echo(json.dumps(paths_json(ps)))
        return
    for p in ps:
        length = sum(((b[0] - a[0]) ** 2 + (b[1] - a[1]) ** 2) ** 0.5 for a, b in zip(p.waypoints, p.waypoints[1:]))
        typer.echo(f"{p.robot}: {len(p.waypoints)} waypoints, length {length:.1f}{' (partial: lost)' if p.partial else ''}")


def _paths_geojson(file: Path, log, ps, out: Path) -> None:
    """The driven paths in WGS84, through the frame of the GeoJSON site recorded in the log."""
    from executive.cli_convert import write_geojson
    from planner.geojson_site import is_geojson, lines_geojson, loads_site

    meta = log.metadata.get("mission", {})
    text = meta.get("text") or ""
    if not is_geojson(text):
        fail(f"{file}: --geojson needs a log of a GeoJSON site (recorded with --mission SITE.geojson): "
             + ("its mission is TOML, with no map frame" if text else "no mission recorded"))
    site = loads_site(text, meta.get("path") or f"{file} (recorded mission)")
    from planner.geometry import polyline_length

    lines = [(p.waypoints, {"robot": p.robot, "length_m": polyline_length(p.waypoints),
                            "partial": p.partial}) for p in ps]
    write_geojson(out, lines_geojson(site.frame, lines, {"mission": site.mission.name, "log": str(file)}))


@log_app.command("plot")
@handles_errors
def plot(file: Path = typer.Argument(..., help="Recorder log (.mcap)."),
         out: Path = typer.Option(..., "-o", "--output", help="Image file to write (.png, .svg, .pdf).")) -> None:
    """A figure of the site, the executed paths and the revision points."""
    from executive.log_plot import log_figure
    from executive.log_tools import read_log

    fig = log_figure(read_log(str(file)))
    try:
        fig.savefig(str(out))
    except (OSError, ValueError) as exc:
        fail(f"{out}: cannot write the figure ({exc})")
    typer.echo(f"wrote {out}")


@log_app.command("replay")
@handles_errors
def replay_cmd(
    file: Path = typer.Argument(..., help="Recorder log (.mcap)."),
    speed: float = typer.Option(1.0, "--speed", help="Replay speed (2 = twice real time)."),
    connect: list[str] = typer.Option([busmod.DEFAULT_ENDPOINT], "--connect", help="Zenoh router endpoint(s)."),
    zenoh_config: Optional[Path] = typer.Option(None, "--zenoh-config", help="Zenoh JSON5 config (replaces the built-in)."),
    wait: float = typer.Option(2.0, "--wait", help="Seconds to wait for a subscriber before starting."),
    into_live: bool = typer.Option(False, "--into-live",
                                   help="Publish to the original keys, into a live mission (default: under replay/)."),
) -> None:
    """Re-publish the recorded traffic on Zenoh under replay/bcov/... (--into-live: the original keys)."""
    import zenoh

    from executive.log_tools import REPLAY_PREFIX, read_log, replay

    if not speed > 0:
        fail(f"--speed must be positive, got {speed}")
    log = read_log(str(file))
    conf = busmod.make_config(mode="client", endpoints=list(connect), config_file=zenoh_config)
    with zenoh.open(conf) as session:
        try:
            n = replay(log, session, speed=speed, wait=wait, prefix="" if into_live else REPLAY_PREFIX)
        except KeyboardInterrupt:
            fail("replay interrupted", 130)
    where = "into the live keys" if into_live else f"under {REPLAY_PREFIX}/"
    typer.echo(f"replayed {n} samples from {file} at {speed:g}x {where}")


@log_app.command("recover")
@handles_errors
def recover_cmd(file: Path = typer.Argument(..., help="A crashed or unfinished recording."),
                parts: Optional[list[Path]] = typer.Argument(None, help="Further parts of the same run (a recorder `start` restarted)."),
                out: Optional[Path] = typer.Option(None, "-o", "--output",
                                                   help="Recovered file (default FILE.recovered.mcap).")) -> None:
    """Save every complete chunk of a crashed recording (and of its further parts) into one finished, indexed MCAP file."""
    from executive.log_tools import recover

    target = out or file.with_name(file.stem + ".recovered.mcap")
    res = recover(str(file), str(target), [str(p) for p in parts or []])
    state = "the file was complete" if res.complete else f"{res.problem}; kept {res.bytes_kept} of {res.bytes_total} bytes"
    typer.echo(f"recovered {res.messages} messages in {res.channels} channels to {res.output} ({state})")


def register(app: typer.Typer) -> None:
    """Add ``record`` and the ``log`` group to the ``bcov-mission`` app."""
    app.command("record")(record)
    app.add_typer(log_app, name="log")
