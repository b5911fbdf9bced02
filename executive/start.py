"""``bcov-mission start``: the supervisor, K agents and the recorder as real child processes on one machine.

With ``--standby`` the bus outlives every process: two ``bcov-mission router`` processes in a mesh
(``listen`` and a second port), the active supervisor attached to the first and a hot standby to
the second (each knowing both), agents alternating their first router, the recorder and ``start``'s
own session clients of both.  Killing the active supervisor (or one router) does not stop the mission."""

from __future__ import annotations

import contextlib
import os
import queue
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from executive import bus as busmod
from executive import run_state, security
from executive.live import LiveState, event_line, summary_lines
from executive.messages import decode
from executive.progress import PhaseTail, Progress
from executive.signals import STALL_SECONDS, restore_signals, set_on_signals

__all__ = ["StartConfig", "run_start", "child_command"]


@dataclass
class StartConfig:
    mission: str
    robots: int | None = None
    time_scale: float = 1.0
    listen: str = busmod.DEFAULT_ENDPOINT
    log: str | None = None
    heartbeat_timeout: float = 1.0
    proximity: float | None = None
    live: bool | None = None
    """None: the rich live view when stdout is a TTY, plain event lines otherwise."""
    extra_supervisor_args: list[str] = field(default_factory=list)
    startup_timeout: float = 30.0
    """Seconds a child may take to come up; for the supervisor, seconds without a finished set-up
    phase (its graph and shortest paths take minutes on a large site)."""
    method: str = "improved"
    """Planner of the supervisor: improved or paper."""
    cover: str = "best"
    """The supervisor's cover (``executive.supervisor.SupervisorConfig.cover``)."""
    keep_or_revise: bool | None = None
    """Keep-or-revise in revisions; None: the method's default."""
    secure: bool = False
    """Fresh credentials for this run (a private temp dir, deleted at the end):
    auth and per-robot access control on the supervisor's router."""
    foxglove: str | None = None
    """``[HOST:]PORT``: also run ``bcov-mission view`` (live Foxglove WebSocket server) there."""
    ros2: object = None
    """executive.ros2.Ros2Options: children run with ``--ros2`` (and the recorder records it)."""
    world: str | None = None
    """World file: the agents' ground truth, objects the mission does not know (``agents.sensor``)."""
    standby: bool = False
    """Two routers in a mesh and a hot-standby supervisor (see the module docstring)."""
    standby_listen: str | None = None
    """The second router's endpoint (default: ``listen``'s host, a free port)."""
    takeover_timeout: float = 1.5
    fleet: bool | None = None
    """Run the agents as one ``bcov-mission fleet`` process; None: when there are more than
    :data:`FLEET_THRESHOLD` of them (and neither ``secure`` nor ``ros2``, which need a session per robot)."""


FLEET_THRESHOLD = 20
"""``start`` runs more agents than this as one fleet process (``agents.fleet``)."""


def uses_fleet(cfg: StartConfig, k: int) -> bool:
    """Whether ``start`` runs its ``k`` agents as one fleet process."""
    if cfg.fleet is not None:
        return cfg.fleet
    return k > FLEET_THRESHOLD and not cfg.secure and cfg.ros2 is None


def mesh_endpoints(cfg: StartConfig) -> list[str]:
    """The routers' endpoints of ``start --standby``: ``listen`` and the second one."""
    if cfg.standby_listen:
        return [cfg.listen, cfg.standby_listen]
    proto, _, hostport = cfg.listen.partition("/")
    host = hostport.rsplit(":", 1)[0]
    return [cfg.listen, f"{proto}/{host}:{busmod.free_port()}"]


def _connect_args(eps: list[str], first: int) -> list[str]:
    """``--connect`` options naming every endpoint, ``eps[first]`` first (the one a client tries first)."""
    order = eps[first:] + eps[:first]
    return [a for ep in order for a in ("--connect", ep)]


def child_command(*args: str) -> list[str]:
    """argv running ``bcov-mission ARGS`` with this interpreter."""
    return [sys.executable, "-m", "executive", *args]


class _Children:
    def __init__(self, logdir: str) -> None:
        self.logdir = logdir
        self.procs: dict[str, subprocess.Popen] = {}

    def spawn(self, name: str, argv: list[str]) -> subprocess.Popen:
        out = open(os.path.join(self.logdir, f"{name}.log"), "wb")
        p = subprocess.Popen(argv, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True)
        out.close()
        self.procs[name] = p
        return p

    def stop(self, names: list[str], sig: int = signal.SIGTERM, timeout: float = 5.0) -> None:
        live = [(n, self.procs[n]) for n in names if n in self.procs and self.procs[n].poll() is None]
        for _, p in live:
            try:
                p.send_signal(sig)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + timeout
        for _, p in live:
            try:
                p.wait(max(0.05, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(5)

    def wait_exit(self, names: list[str], timeout: float) -> None:
        deadline = time.monotonic() + timeout
        for n in names:
            p = self.procs.get(n)
            if p is None:
                continue
            try:
                p.wait(max(0.01, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass


def run_start(cfg: StartConfig, stop: threading.Event | None = None) -> int:
    """Run the mission; 0 when finished, 1 when it cannot finish (summary printed), 130 on interrupt."""
    import zenoh
    from rich.console import Console
    from rich.live import Live

    from planner.mission import load

    mission = load(cfg.mission)
    if cfg.world:
        from planner.mission import load_objects

        load_objects(cfg.world, mission)  # convex, spaced from the mission's objects and each other, clear of the depot
    ks = busmod.KeySpace(mission.name)
    k = cfg.robots or mission.team.robots
    stop = stop or threading.Event()
    live = sys.stdout.isatty() if cfg.live is None else cfg.live
    logdir = tempfile.mkdtemp(prefix="bcov-start-")
    kids = _Children(logdir)
    interrupted = threading.Event()

    old_handlers = set_on_signals(interrupted, stop)
    console = Console()
    inbox: queue.SimpleQueue = queue.SimpleQueue()
    scope = contextlib.ExitStack()  # the operator session and its declarations, closed in reverse order
    session = None
    final = None
    agents: list[str] = []
    log_parts: list[str] = []
    """The files the recorder wrote, in order (a new part each time it had to be restarted)."""
    t0 = time.time()
    events: list[str] = []
    if uses_fleet(cfg, k) and (cfg.secure or cfg.ros2 is not None):
        print("error: start --fleet with --secure or --ros2 is not supported (a fleet shares one session; "
              "those need one per robot)", file=sys.stderr)
        return 2
    if cfg.standby and cfg.secure:
        print("error: start --standby with --secure is not supported yet (the routers would need the ACL)", file=sys.stderr)
        return 2
    creds = security.start_credentials(mission.name, k, cfg.listen) if cfg.secure else None
    cred_args = ["--credentials", str(creds)] if creds is not None else []
    from executive.ros2.cli import child_args

    ros_args = child_args(cfg.ros2)  # supervisor, agents and recorder take the same ROS 2 flags
    eps = mesh_endpoints(cfg) if cfg.standby else [cfg.listen]
    sups = ["supervisor", "standby"] if cfg.standby else ["supervisor"]

    def spawn_agent(name: str) -> None:
        argv = ["agent", name, *_connect_args(eps, len(agents) % len(eps)), "--mission", mission.name, "--time-scale", str(cfg.time_scale), *cred_args, *ros_args]
        if cfg.proximity is not None:
            argv += ["--proximity", str(cfg.proximity)]
        if cfg.world:
            argv += ["--world", os.path.abspath(cfg.world)]
        kids.spawn(name, child_command(*argv))
        agents.append(name)

    def spawn_fleet() -> None:
        argv = ["fleet", "--robots", str(k), *_connect_args(eps, 0), "--mission", mission.name, "--time-scale", str(cfg.time_scale)]
        if cfg.proximity is not None:
            argv += ["--proximity", str(cfg.proximity)]
        if cfg.world:
            argv += ["--world", os.path.abspath(cfg.world)]
        kids.spawn("fleet", child_command(*argv))
        agents.append("fleet")

    def emit(line: str) -> None:
        events.append(line)
        if not live:
            print(line, flush=True)

    view_state = LiveState(speed=mission.team.speed * cfg.time_scale, events=events)
    state_path = None
    shown = threading.Event()  # the live view is up

    def step(line: str, plain: bool = False) -> None:
        """A set-up step: printed above the live view before it is up (no blank screen), or in plain mode if ``plain``."""
        if live and not shown.is_set():
            console.print(line, highlight=False, soft_wrap=True)
        elif plain and not live:
            print(line, flush=True)

    try:
        if cfg.standby:
            for i, ep in enumerate(eps):
                kids.spawn(f"router{i}", child_command("router", "--listen", ep, *_connect_args([e for e in eps if e != ep], 0)))
        where = _connect_args(eps, 0) + ["--takeover-timeout", str(cfg.takeover_timeout)] if cfg.standby else ["--listen", cfg.listen]
        sup_args = ["supervisor", cfg.mission, *where, "--robots", str(k), "--heartbeat-timeout", str(cfg.heartbeat_timeout), *cred_args, *ros_args]
        if cfg.proximity is not None:
            sup_args += ["--proximity", str(cfg.proximity)]
        sup_args += ["--method", cfg.method, "--cover", cfg.cover]
        if cfg.log:
            sup_args.append("--plan-on-join")  # planned once the recorder is up: the log holds the event stream from Started
        if cfg.keep_or_revise is not None:
            sup_args.append("--keep-or-revise" if cfg.keep_or_revise else "--no-keep-or-revise")
        sup = kids.spawn("supervisor", child_command(*sup_args, *cfg.extra_supervisor_args))
        spawned = time.monotonic()
        step(f"setting up {mission.name}: supervisor (pid {sup.pid}) loading the mission and starting its router on {cfg.listen}"
             f"{' with per-run credentials' if creds else ''}; then {'the recorder and ' if cfg.log else ''}{k} agents")
        # the supervisor's set-up phases (graph steps, shortest paths, plan) from its log, on a
        # terminal's stderr: on a large site they take a while (closed before the live view)
        setup = contextlib.ExitStack()
        scope.callback(setup.close)
        phases = PhaseTail(os.path.join(logdir, "supervisor.log"), setup.enter_context(Progress()))
        phases.progress.phase("supervisor: graph")
        # On a large site the supervisor's set-up (graph, shortest paths) takes longer than
        # startup_timeout (1,000 objects: about 26 s of graph steps, then its shortest paths, before its
        # router is up), so it has failed to start only when no set-up phase has ended for that long.
        setup_stalled = QuietDeadline(cfg.startup_timeout, phases.poll, start=spawned).expired
        while session is None:
            if sup.poll() is not None or setup_stalled() or stop.is_set():
                raise RuntimeError("the supervisor did not start")
            try:
                session = scope.enter_context(
                    zenoh.open(security.config_for(security.ROLE_OPERATOR, creds) if creds else busmod.client_config(eps)))
            except Exception:
                stop.wait(0.2)
        scope.enter_context(session.declare_subscriber(ks.status, lambda s: inbox.put(("status", s.payload.to_bytes()))))
        scope.enter_context(session.declare_subscriber(ks.events, lambda s: inbox.put(("events", s.payload.to_bytes()))))

        def wait_token(key: str, proc: subprocess.Popen, expired: Callable[[], bool], what: str) -> None:
            """Until ``proc`` declares its liveliness token ``key`` (it is up), or fail naming ``what``
            once ``expired()`` (which also shows the supervisor's finished set-up phases)."""
            up = threading.Event()
            with session.liveliness().declare_subscriber(key, lambda s: up.set(), history=True):
                while not up.wait(0.1):
                    if proc.poll() is not None or expired() or stop.is_set():
                        raise RuntimeError(f"the {what} did not come up")

        wait_token(ks.supervisor_alive, sup, setup_stalled, "supervisor")
        sup_setup = time.monotonic() - spawned  # the standby's set-up is the same work
        phases.poll()
        rec_note = ""
        if cfg.log:
            def spawn_recorder(path: str) -> subprocess.Popen:
                log_parts.append(path)
                p = kids.spawn("recorder", child_command("record", *_connect_args(eps, 0), "-o", path, "--mission", cfg.mission, *cred_args, *ros_args))
                _wait_recorder_ready(p, os.path.join(logdir, "recorder.log"), time.monotonic() + cfg.startup_timeout, stop)
                return p

            rec = spawn_recorder(cfg.log)
            rec_note = f"; recorder (pid {rec.pid}) ready, writing {cfg.log}"
            # the supervisor plans on the first command (--plan-on-join); the agents start on a made plan
            from executive.messages import Status, encode

            if not busmod.query(session, ks.command, payload=encode(Status()), timeout=max(cfg.startup_timeout, 300.0)):
                raise RuntimeError("the supervisor did not plan the mission in time")
        if cfg.foxglove:
            from executive.foxglove_live import VIEW_READY, served_url

            fox = kids.spawn("view", child_command("view", "--connect", cfg.listen, "--foxglove", cfg.foxglove, "--mission", cfg.mission, *cred_args))
            _wait_recorder_ready(fox, os.path.join(logdir, "view.log"), time.monotonic() + cfg.startup_timeout, stop, VIEW_READY.encode(), "view")
            rec_note += f"; Foxglove view (pid {fox.pid}) on {served_url(os.path.join(logdir, 'view.log'))}"
        if cfg.standby:  # after the plan: it catches up from Started
            argv = [x for x in sup_args if x != "--plan-on-join"]
            argv[2:2 + 2 * len(eps)] = _connect_args(eps, 1)  # attached to the second router first
            kids.spawn("standby", child_command(*argv, "--standby", *cfg.extra_supervisor_args))
            # the agents start once it follows (its token): a crash of the active from the first
            # order on is taken over, not lost while the standby still starts
            standby_until = time.monotonic() + cfg.startup_timeout + sup_setup

            def standby_late() -> bool:
                phases.poll()
                return time.monotonic() > standby_until

            wait_token(ks.supervisor_standby, kids.procs["standby"], standby_late, "standby supervisor")
            rec_note += (f"; standby supervisor (pid {kids.procs['standby'].pid}); routers {', '.join(eps)} "
                         f"(pids {', '.join(str(kids.procs[f'router{i}'].pid) for i in range(len(eps)))})")
        phases.poll()
        setup.close()  # the spinner stops before the live view starts
        if uses_fleet(cfg, k):
            spawn_fleet()
        else:
            for i in range(k):
                spawn_agent(f"r{i + 1}")
        emit(f"[   0.00s] started supervisor and {k} agents{' in one fleet process' if agents == ['fleet'] else ''} (pids {', '.join(str(kids.procs[n].pid) for n in ['supervisor', *agents])}; logs in {logdir}){rec_note}")
        state_path = run_state.write(run_state.new_state(cfg.listen, mission.name, str(creds) if creds else None))
        step(f"router up on {cfg.listen}, operator session open{rec_note}; {k} agents spawned; waiting for them to join"
             f"{' (operator commands follow this run by default)' if state_path else ''}")
        if creds is not None:
            step(f"operator credentials: {creds} (kept while this run lasts: bcov-mission status --credentials {creds})", plain=True)
        shown.set()
        with Live(view_state.renderable(), console=console, refresh_per_second=4, transient=False) if live else _NoLive() as view:
            while not stop.is_set():
                try:
                    kind, payload = inbox.get(timeout=0.1)
                except queue.Empty:
                    kind = None
                if kind == "status":
                    st, _ = decode("status", payload)
                    if st is not None and (final is None or st.epoch >= final.epoch):  # never a deposed supervisor's
                        final = st
                        view_state.update(st)
                elif kind == "events":
                    ev, _ = decode("events", payload)
                    if ev is not None:
                        emit(event_line(ev, t0))
                        if ev.kind == "spawn":
                            for name in ev.robots:
                                if name not in kids.procs:
                                    spawn_agent(name)
                                    emit(f"[{time.time() - t0:7.2f}s] spawned {name} (pid {kids.procs[name].pid})")
                view.update(view_state.renderable())
                if final is not None and final.phase in busmod.TERMINAL_PHASES:
                    break
                if cfg.log and rec.poll() is not None and not stop.is_set():
                    # the recorder died: the log now has a hole; say so and record on in a new part
                    died = rec.returncode
                    part = _log_part(cfg.log, len(log_parts))
                    emit(f"[{time.time() - t0:7.2f}s] recorder (pid {rec.pid}) died (code {died}); restarting on {part}")
                    rec = spawn_recorder(part)
                    emit(f"[{time.time() - t0:7.2f}s] recorder restarted (pid {rec.pid}), writing {part}")
                if all(kids.procs[n].poll() is not None for n in sups if n in kids.procs):
                    # supervisor gone without a final status: give the last status a moment
                    stop.wait(0.3)
                    while True:
                        try:
                            kind, payload = inbox.get_nowait()
                        except queue.Empty:
                            break
                        if kind == "status":
                            st, _ = decode("status", payload)
                            final = st if st is not None and (final is None or st.epoch >= final.epoch) else final
                    break
        if live and not console.is_terminal:
            console.line()  # rich ends a live view with a newline only on a terminal
        # Let agents drive home and exit on the final status, then the supervisor.
        if final is not None and final.phase in busmod.TERMINAL_PHASES and not interrupted.is_set():
            kids.wait_exit(agents, 10.0)
            kids.wait_exit(sups, 5.0)
            for ev in _late_events(inbox):  # the agents' "left" events, after the view closed
                emit(event_line(ev, t0))
                if live:
                    console.print(events[-1], highlight=False, soft_wrap=True)
    except RuntimeError as exc:
        print(f"error: {exc} (logs in {logdir})", file=sys.stderr)
        return 2
    finally:
        scope.close()
        kids.stop(agents)
        kids.stop(sups)
        # the recorder finishes the log (what it holds, then the summary): it gets longer than its own
        # stall watchdog, so a slow finish on a loaded machine completes and a stuck one leaves its
        # threads' stacks in recorder.log before it is killed (a full suite once lost a footer at 10 s)
        kids.stop(["recorder"], signal.SIGINT, timeout=STALL_SECONDS + 10.0)
        kids.stop(["view"])
        kids.stop([n for n in kids.procs if n.startswith("router")])  # last: the others' bus
        if creds is not None:
            security.remove_credentials(creds)
        run_state.remove(state_path)
        restore_signals(old_handlers)
    for line in summary_lines(final):
        print(line, flush=True)
    if interrupted.is_set():
        print("interrupted: every child process stopped", flush=True)
        return 130
    if len(log_parts) > 1:
        merged = _log_part(cfg.log, 0).replace(".mcap", "") + ".recovered.mcap"
        print(f"log incomplete: the recorder died {len(log_parts) - 1} time(s); the log is in {len(log_parts)} parts "
              f"with holes between them: {', '.join(log_parts)}; join them with "
              f"`bcov-mission log recover {' '.join(log_parts)} -o {merged}` (child logs in {logdir})", flush=True)
        return 3
    if final is not None and final.phase == "finished":
        import shutil

        shutil.rmtree(logdir, ignore_errors=True)  # child logs are kept only when something went wrong
        return 0
    print(f"the mission did not finish (child logs in {logdir})", flush=True)
    return 1


def _late_events(inbox: queue.SimpleQueue) -> list:
    out = []
    while True:
        try:
            kind, payload = inbox.get_nowait()
        except queue.Empty:
            return out
        ev = decode("events", payload)[0] if kind == "events" else None
        if ev is not None:
            out.append(ev)


RECORDER_READY = b"recorder: ready"
"""The line ``bcov-mission record`` prints once its subscribers are declared (executive/recorder.py main)."""


def _log_part(log: str, n: int) -> str:
    """The file of part ``n`` of the log ``log`` (part 0 is ``log`` itself)."""
    if n == 0:
        return log
    stem, ext = os.path.splitext(log)
    return f"{stem}.part{n + 1}{ext or '.mcap'}"


class QuietDeadline:
    """A deadline that progress pushes back: :meth:`expired` once ``timeout`` seconds of ``clock``
    pass with ``progress()`` returning 0 (``progress`` is called at each check; any count > 0
    restarts the wait).  For a child whose set-up may take minutes but reports each step."""

    def __init__(self, timeout: float, progress: Callable[[], int], *, start: float | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.timeout, self.progress, self.clock = timeout, progress, clock
        self.until = (clock() if start is None else start) + timeout

    def expired(self) -> bool:
        now = self.clock()
        if self.progress():
            self.until = now + self.timeout
        return now > self.until


def _wait_recorder_ready(proc: subprocess.Popen, log_path: str, deadline: float, stop: threading.Event,
                         ready: bytes = RECORDER_READY, name: str = "recorder") -> None:
    """Block until the recorder (or ``name``) has said it is ready, so that it sees every agent's first message."""
    while True:
        try:
            with open(log_path, "rb") as f:
                text = f.read()
        except OSError:
            text = b""
        if ready in text:
            return
        if proc.poll() is not None:
            last = text.decode("utf-8", "replace").strip().splitlines()[-1:] or ["no output"]
            raise RuntimeError(f"the {name} exited (code {proc.returncode}) before it was ready: {last[0]}")
        if time.monotonic() > deadline:
            raise RuntimeError(f"the {name} did not become ready in time (no '{ready.decode()}' line)")
        if stop.is_set():
            raise RuntimeError(f"interrupted while waiting for the {name}")
        stop.wait(0.05)


class _NoLive:
    def __enter__(self):
        return self

    def __exit__(self, *a):
        return False

    def update(self, *_a) -> None:
        pass
