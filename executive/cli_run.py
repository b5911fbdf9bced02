"""CLI: ``supervisor``, ``agent``, ``start`` and the operator commands (status, robot, ignore, ...)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import msgspec
import typer

from executive import bus as busmod
from executive.cli_common import fail, handles_errors
from executive.ros2.cli import ROS2 as _ROS2
from executive.ros2.cli import ROS2_CONNECT as _ROS2_CONNECT
from executive.ros2.cli import ROS_DOMAIN as _ROS_DOMAIN
from executive.ros2.cli import options as ros2_options
from executive.signals import stop_on_signals

__all__ = ["register"]

_CONNECT = typer.Option(
    None, "--connect", show_default=False,
    help=f"Zenoh endpoint of the supervisor's router [default: that of the running `start`, else {busmod.DEFAULT_ENDPOINT}].")
_MISSION = typer.Option(None, "--mission", help="Mission name or file (default: the one supervisor found on the bus).")
_ZCONF = typer.Option(None, "--zenoh-config", help="Zenoh JSON5 config file (replaces the built-in loopback config).")
_CREDS = typer.Option(None, "--credentials", help="Credentials directory (`bcov-mission credentials`): use this role's config.")
_METHOD = typer.Option("improved", "--method", help="Planner: improved (default) or paper (Sections IV-A and V exactly).")
_COVER = typer.Option("best", "--cover", metavar="NAME",
                      help="The cover's candidates: best (default: plan on each cover of a small site, keep the shortest) "
                           "or one of standard, no-bridges, fine, coarse.")
_KEEP = typer.Option(None, "--keep-or-revise/--no-keep-or-revise",
                     help="Keep a robot's original remainder when it still serves its revised group (beyond the paper); "
                          "default: on for improved, off for paper.")


_WORLD = typer.Option(None, "--world", help="World file ([[objects]], as for add-object): the simulated robots' ground truth; "
                      "objects the mission does not know are detected within r_max and added.")


def _world_objects(path: Optional[Path]) -> list:
    """The objects of a world file (each checked as in a mission), or none."""
    from planner.mission import load_objects

    return load_objects(path) if path is not None else []


def _method(method: str) -> str:
    if method not in ("improved", "paper"):
        fail(f"--method must be improved or paper (got {method!r})")
    return method


def _cover(cover: str) -> str:
    from planner.cover_variants import COVER_VARIANTS

    if cover != "best" and cover not in COVER_VARIANTS:
        fail(f"--cover {cover!r}: use best or one of {', '.join(COVER_VARIANTS)}")
    return cover


def _print_reply(reply, as_json: bool = False) -> None:
    from rich.console import Console

    from executive.live import status_table

    if as_json:
        typer.echo(msgspec.json.encode(reply.status if reply.status is not None else reply).decode())
        return
    typer.echo(("ok: " if reply.ok else "refused: ") + reply.message)
    if reply.status is not None and reply.command == "Status":
        Console().print(status_table(reply.status))


def _send(cmd, connect: Optional[str], mission: Optional[str], zenoh_config: Optional[Path], as_json: bool = False,
          credentials: Optional[Path] = None) -> None:
    from executive.operator import OperatorError, send_command, supervisor_info
    from executive.security import ROLE_OPERATOR, resolve_zenoh_config

    connect, credentials = _follow_start(connect, mission, zenoh_config, credentials)
    zconf = resolve_zenoh_config(ROLE_OPERATOR, credentials, zenoh_config, connect=[connect])
    try:
        reply = send_command(cmd, connect=[connect], mission=mission, zenoh_config=zconf)
        info = supervisor_info(connect=[connect], mission=mission, zenoh_config=zconf) if as_json and reply.status is not None else None
    except OperatorError as exc:
        fail(str(exc), 1)
    if info is not None:  # status --json: the MissionStatus plus who is active (failover)
        typer.echo(msgspec.json.encode({**msgspec.to_builtins(reply.status), "supervisor": info}).decode())
        if not reply.ok:
            raise typer.Exit(1)
        return
    _print_reply(reply, as_json)
    if not reply.ok:
        raise typer.Exit(1)


def _follow_start(connect: Optional[str], mission: Optional[str], zenoh_config: Optional[Path],
                  credentials: Optional[Path]) -> tuple[str, Optional[Path]]:
    """The operator's defaults from the running ``start`` (executive.run_state): with no
    ``--connect`` and no config of its own, its endpoint and its credentials; with ``--connect``
    its endpoint, its credentials.  A given ``--credentials``/``--zenoh-config`` keeps its endpoints."""
    from executive import run_state

    own_config = credentials is not None or zenoh_config is not None
    state = None if own_config else run_state.running(None if mission is None or mission.endswith(".toml") else mission)
    if state is not None and connect in (None, state.endpoint):
        return state.endpoint, Path(state.credentials) if state.credentials else None
    return connect or busmod.DEFAULT_ENDPOINT, credentials


def register(app: typer.Typer) -> None:
    @app.command("supervisor")
    @handles_errors
    def supervisor_cmd(
        mission: Path = typer.Argument(..., help="Mission file (TOML)."),
        listen: list[str] = typer.Option([busmod.DEFAULT_ENDPOINT], "--listen", help="Endpoint(s) the embedded router listens on."),
        zenoh_config: Optional[Path] = _ZCONF,
        credentials: Optional[Path] = _CREDS,
        heartbeat_timeout: float = typer.Option(1.0, "--heartbeat-timeout", help="Seconds without a heartbeat before a robot is lost."),
        robots: Optional[int] = typer.Option(None, "--robots", help="Team size (default: the mission's team.robots)."),
        resume: bool = typer.Option(False, "--resume", help="Rebuild the state from the running agents and finish the mission."),
        method: str = _METHOD,
        cover: str = _COVER,
        keep_or_revise: Optional[bool] = _KEEP,
        proximity: Optional[float] = typer.Option(None, "--proximity", help="Proximity radius suggested to agents (default 0.5 r_min)."),
        plan_on_join: bool = typer.Option(False, "--plan-on-join", help="Plan when the first agent shows up (a recorder started before it logs the whole event stream)."),
        ros2: bool = _ROS2, ros_domain: Optional[int] = _ROS_DOMAIN, ros2_connect: Optional[str] = _ROS2_CONNECT,
        connect: list[str] = typer.Option([], "--connect", help="Attach as a client to these router endpoints (`bcov-mission router`) instead of running an embedded router."),
        standby: bool = typer.Option(False, "--standby", help="Hot standby: follow the active supervisor and take over when it is lost."),
        takeover_timeout: float = typer.Option(1.5, "--takeover-timeout", help="Seconds without a status or record from the active supervisor before a standby takes over."),
    ) -> None:
        """Run the mission supervisor (embedded Zenoh router, or a client of `router`s with --connect)."""
        from executive.security import ROLE_SUPERVISOR, resolve_zenoh_config
        from executive.supervisor import SupervisorConfig, main

        zconf = resolve_zenoh_config(ROLE_SUPERVISOR, credentials, zenoh_config, listen=listen)
        stop = stop_on_signals()
        cfg = SupervisorConfig(
            mission=str(mission), listen=list(listen), zenoh_config=zconf,
            heartbeat_timeout=heartbeat_timeout, robots=robots, resume=resume, method=_method(method), keep_or_revise=keep_or_revise,
            cover=_cover(cover), proximity=proximity, plan_on_join=plan_on_join,
            ros2=ros2_options(ros2, ros_domain, ros2_connect),
            connect=list(connect), standby=standby, takeover_timeout=takeover_timeout,
        )
        if standby and resume:
            fail("--standby and --resume exclude each other")
        if takeover_timeout <= 0:
            fail("--takeover-timeout must be positive")
        raise typer.Exit(main(cfg, stop))

    @app.command("router")
    @handles_errors
    def router_cmd(
        listen: list[str] = typer.Option(..., "--listen", help="Endpoint(s) this router listens on, e.g. tcp/127.0.0.1:7447."),
        connect: list[str] = typer.Option([], "--connect", help="Other routers of the mesh (retried until they answer)."),
        zenoh_config: Optional[Path] = _ZCONF,
    ) -> None:
        """Run a standalone Zenoh router (multicast scouting off); routers connect into a mesh."""
        import zenoh

        conf = busmod.make_config(mode="router", endpoints=list(listen), connect=list(connect),
                                  config_file=str(zenoh_config) if zenoh_config else None)
        stop = stop_on_signals()
        try:
            session = zenoh.open(conf)
        except Exception as exc:  # zenoh raises ZError (port in use, bad endpoint)
            fail(f"router: cannot listen on {', '.join(listen)}: {exc}")
        with session:
            typer.echo(f"router: ready on {', '.join(listen)}" + (f", meshing with {', '.join(connect)}" if connect else ""))
            while not stop.wait(0.5):
                pass

    @app.command("agent")
    @handles_errors
    def agent_cmd(
        robot: str = typer.Argument(..., help="Robot id, e.g. r1."),
        connect: list[str] = typer.Option([busmod.DEFAULT_ENDPOINT], "--connect", help="Router endpoint(s)."),
        zenoh_config: Optional[Path] = _ZCONF,
        credentials: Optional[Path] = _CREDS,
        mission: Optional[str] = typer.Option(None, "--mission", help="Mission name (default: discovered from the supervisor)."),
        time_scale: float = typer.Option(1.0, "--time-scale", help="Simulated speed multiplier."),
        proximity: Optional[float] = typer.Option(None, "--proximity", help="Proximity radius (0 disables; default from the supervisor)."),
        ros2: bool = _ROS2, ros_domain: Optional[int] = _ROS_DOMAIN, ros2_connect: Optional[str] = _ROS2_CONNECT,
        world: Optional[Path] = _WORLD,
    ) -> None:
        """Run one robot agent (simulated robot)."""
        from agents.agent import AgentConfig, main
        from executive.security import resolve_zenoh_config

        if time_scale <= 0:
            fail("--time-scale must be positive")
        zconf = resolve_zenoh_config(robot, credentials, zenoh_config, connect=connect)
        stop = stop_on_signals()
        cfg = AgentConfig(
            robot=robot, connect=list(connect), zenoh_config=zconf,
            mission=busmod.mission_slug(mission) if mission else None, time_scale=time_scale, proximity=proximity,
            ros2=ros2_options(ros2, ros_domain, ros2_connect), world=_world_objects(world),
        )
        raise typer.Exit(main(cfg, stop))

    @app.command("fleet")
    @handles_errors
    def fleet_cmd(
        robots: int = typer.Option(..., "--robots", help="Number of simulated agents in this process."),
        connect: list[str] = typer.Option([busmod.DEFAULT_ENDPOINT], "--connect", help="Router endpoint(s)."),
        zenoh_config: Optional[Path] = _ZCONF,
        mission: Optional[str] = typer.Option(None, "--mission", help="Mission name (default: discovered from the supervisor)."),
        id_prefix: str = typer.Option("r", "--id-prefix", help="Robot ids are PREFIX<first>..PREFIX<first+N-1>."),
        first: int = typer.Option(1, "--first", help="Index of the first robot id."),
        time_scale: float = typer.Option(1.0, "--time-scale", help="Simulated speed multiplier."),
        proximity: Optional[float] = typer.Option(None, "--proximity", help="Proximity radius (0 disables; default from the supervisor)."),
        rate: float = typer.Option(20.0, "--rate", help="Control ticks per second of the shared tick loop."),
        workers: int = typer.Option(4, "--workers", help="Threads stepping members that route or query."),
        crash: list[str] = typer.Option([], "--fail", help="ROBOT@SECONDS: simulated crash of a member (its token and "
                                       "declarations dropped) that many seconds after its first assignment; repeatable."),
        world: Optional[Path] = _WORLD,
    ) -> None:
        """Run N simulated agents in one process (one Zenoh session, one tick loop, a routing pool)."""
        from agents.agent import AgentConfig
        from agents.fleet import FleetConfig, FleetError, main, member_ids, parse_fail

        if robots < 1:
            fail(f"--robots must be at least 1 (got {robots})")
        if time_scale <= 0 or rate <= 0 or workers < 1:
            fail("--time-scale and --rate must be positive, --workers at least 1")
        try:
            fails = parse_fail(list(crash), member_ids(id_prefix, first, robots))
        except FleetError as exc:
            fail(str(exc))
        stop = stop_on_signals()
        acfg = AgentConfig(
            robot="", connect=list(connect), zenoh_config=str(zenoh_config) if zenoh_config else None,
            mission=busmod.mission_slug(mission) if mission else None, time_scale=time_scale, proximity=proximity,
            rate=rate, world=_world_objects(world),
        )
        raise typer.Exit(main(FleetConfig(robots=robots, agent=acfg, id_prefix=id_prefix, first=first, workers=workers, fail=fails), stop))

    @app.command("start")
    @handles_errors
    def start_cmd(
        mission: Path = typer.Argument(..., help="Mission file (TOML)."),
        robots: Optional[int] = typer.Option(None, "--robots", help="Number of agents (default: team.robots)."),
        time_scale: float = typer.Option(1.0, "--time-scale", help="Simulated speed multiplier."),
        listen: str = typer.Option(busmod.DEFAULT_ENDPOINT, "--listen", help="Endpoint of the embedded router."),
        log: Optional[Path] = typer.Option(None, "--log", help="Record every message to this MCAP file."),
        heartbeat_timeout: float = typer.Option(1.0, "--heartbeat-timeout"),
        proximity: Optional[float] = typer.Option(None, "--proximity", help="Proximity radius (0 disables)."),
        plain: bool = typer.Option(False, "--plain", help="Plain event lines instead of the live view."),
        secure: bool = typer.Option(False, "--secure", help="Fresh per-run credentials: user/password auth and per-robot access control on the router."),
        method: str = _METHOD,
        cover: str = _COVER,
        keep_or_revise: Optional[bool] = _KEEP,
        foxglove: Optional[str] = typer.Option(None, "--foxglove", help="[HOST:]PORT: serve the mission live to Foxglove (ws://, loopback unless HOST given; see `view`)."),
        ros2: bool = _ROS2, ros_domain: Optional[int] = _ROS_DOMAIN, ros2_connect: Optional[str] = _ROS2_CONNECT,
        world: Optional[Path] = _WORLD,
        standby: bool = typer.Option(False, "--standby", help="Failover topology: two routers in a mesh (--listen and --standby-listen), an active and a hot-standby supervisor."),
        standby_listen: Optional[str] = typer.Option(None, "--standby-listen", help="Endpoint of the second router with --standby (default: a free port on --listen's host)."),
        takeover_timeout: float = typer.Option(1.5, "--takeover-timeout", help="With --standby: seconds of silence from the active supervisor before the standby takes over."),
        fleet: Optional[bool] = typer.Option(None, "--fleet/--no-fleet", help="Run the agents as one `fleet` process "
                                             "(default: when more than 20, unless --secure or --ros2)."),
    ) -> None:
        """Run a whole mission on this machine: supervisor, agents (and recorder) as child processes."""
        from executive.start import StartConfig, run_start

        if time_scale <= 0:
            fail("--time-scale must be positive")
        if foxglove is not None:
            from executive.foxglove_live import parse_listen

            try:
                parse_listen(foxglove)
            except ValueError as exc:
                fail(str(exc))
        cfg = StartConfig(
            mission=str(mission), robots=robots, time_scale=time_scale, listen=listen, log=str(log) if log else None,
            heartbeat_timeout=heartbeat_timeout, proximity=proximity, live=False if plain else None, secure=secure,
            method=_method(method), cover=_cover(cover), keep_or_revise=keep_or_revise,
            foxglove=foxglove, standby=standby, standby_listen=standby_listen, takeover_timeout=takeover_timeout,
            ros2=ros2_options(ros2, ros_domain, ros2_connect), world=str(world) if world else None, fleet=fleet,
        )
        if standby_listen and not standby:
            fail("--standby-listen needs --standby")
        raise typer.Exit(run_start(cfg))

    # ---- operator commands -------------------------------------------------
    @app.command("status")
    @handles_errors
    def status_cmd(
        json_out: bool = typer.Option(False, "--json", help="Print the MissionStatus as JSON."),
        connect: Optional[str] = _CONNECT, mission: Optional[str] = _MISSION, zenoh_config: Optional[Path] = _ZCONF,
        credentials: Optional[Path] = _CREDS,
    ) -> None:
        """Show the mission state table."""
        from executive.messages import Status

        _send(Status(), connect, mission, zenoh_config, json_out, credentials)

    robot_app = typer.Typer(help="Add or remove robots of a running mission.", no_args_is_help=True)
    app.add_typer(robot_app, name="robot")

    @robot_app.command("remove")
    @handles_errors
    def robot_remove(robot: str, connect: Optional[str] = _CONNECT, mission: Optional[str] = _MISSION, zenoh_config: Optional[Path] = _ZCONF,
                     credentials: Optional[Path] = _CREDS) -> None:
        """Retask robot R home and replan the others."""
        from executive.messages import RobotRemove

        _send(RobotRemove(robot=robot), connect, mission, zenoh_config, credentials=credentials)

    @robot_app.command("add")
    @handles_errors
    def robot_add(count: int = typer.Argument(1), connect: Optional[str] = _CONNECT, mission: Optional[str] = _MISSION, zenoh_config: Optional[Path] = _ZCONF,
                  credentials: Optional[Path] = _CREDS) -> None:
        """Add N robots (spawned by `start`; otherwise start their agents yourself)."""
        from executive.messages import RobotAdd

        _send(RobotAdd(count=count), connect, mission, zenoh_config, credentials=credentials)

    @app.command("ignore")
    @handles_errors
    def ignore_cmd(ids: list[str], connect: Optional[str] = _CONNECT, mission: Optional[str] = _MISSION, zenoh_config: Optional[Path] = _ZCONF,
                   credentials: Optional[Path] = _CREDS) -> None:
        """Stop requiring the inspection of these objects."""
        from executive.messages import Ignore

        _send(Ignore(ids=list(ids)), connect, mission, zenoh_config, credentials=credentials)

    @app.command("add-object")
    @handles_errors
    def add_object_cmd(file: Path, connect: Optional[str] = _CONNECT, mission: Optional[str] = _MISSION, zenoh_config: Optional[Path] = _ZCONF,
                       credentials: Optional[Path] = _CREDS) -> None:
        """Add the objects of an object file (TOML [[objects]]) to the running mission."""
        from executive.messages import AddObject
        from planner.mission import load_objects

        _send(AddObject(objects=load_objects(file)), connect, mission, zenoh_config, credentials=credentials)

    for name, doc in (("pause", "Every robot holds position."), ("resume", "Robots continue."), ("abort", "Every robot returns to the depot; the mission ends with a report."), ("replan", "Revise the plan now.")):
        _register_simple(app, name, doc)


def _register_simple(app: typer.Typer, name: str, doc: str) -> None:
    @handles_errors
    def cmd(connect: Optional[str] = _CONNECT, mission: Optional[str] = _MISSION, zenoh_config: Optional[Path] = _ZCONF,
            credentials: Optional[Path] = _CREDS) -> None:
        from executive import messages  # heavy (planner.graph, numpy): only when the command runs

        cls = {"pause": messages.Pause, "resume": messages.Resume, "abort": messages.Abort, "replan": messages.Replan}[name]
        _send(cls(), connect, mission, zenoh_config, credentials=credentials)

    cmd.__doc__ = doc
    app.command(name)(cmd)
