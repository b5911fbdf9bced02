"""Real-process harness for the executive tests: a supervisor and agents on a free
loopback port, an observer session recording the bus, waits on conditions with
timeouts, and cleanup by PID."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any, Callable

from executive import bus
from executive.messages import decode
from tests.common import open_session

ROOT = Path(__file__).resolve().parents[2]
MISSIONS = ROOT / "missions"


def cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "executive", *args]


def popen(argv: list[str], log: Path) -> subprocess.Popen:
    out = open(log, "wb")
    try:
        return subprocess.Popen(argv, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, cwd=ROOT, start_new_session=True)
    finally:
        out.close()


def kill_all(procs: list[subprocess.Popen], interrupt: float = 0.0) -> None:
    """Stop and reap every process still running, then close the pipes the test held to them.

    ``interrupt``: first SIGINT and wait up to this long (a ``start`` stops every child it spawned on
    SIGINT; a SIGKILL would leave them running).  Then SIGCONT (in case stopped) and SIGKILL.  The
    pipes are closed here so that a failed test does not leave them to the garbage collector, whose
    ResourceWarning would fail whichever test runs then (``filterwarnings = error``)."""
    if interrupt > 0:
        live = [p for p in procs if p.poll() is None]
        for p in live:
            try:
                p.send_signal(signal.SIGINT)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + interrupt
        for p in live:
            try:
                p.wait(max(0.01, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
    for p in procs:
        if p.poll() is None:
            for sig in (signal.SIGCONT, signal.SIGKILL):
                try:
                    os.kill(p.pid, sig)
                except ProcessLookupError:
                    pass
    for p in procs:
        try:
            p.wait(10)
        except subprocess.TimeoutExpired:
            pass
        for pipe in (p.stdin, p.stdout, p.stderr):
            if pipe is not None:
                pipe.close()


class Observer:
    """A client session recording status, events, progress, tours and poses."""

    def __init__(self, endpoint: str, mission: str, connect_timeout: float = 20.0) -> None:
        """``connect_timeout``: how long to retry while the router is not up yet (a supervisor
        loading a large mission starts its router late)."""
        self.ks = bus.KeySpace(mission)
        self.cond = threading.Condition()
        self.events: list[Any] = []
        self.status = None
        self._graph: tuple[str, object] | None = None
        self.progress: list[Any] = []
        self.tours: list[Any] = []
        self.assignments: list[Any] = []
        self.core: list[Any] = []
        """The supervisor's CoreRecords (the events its mission core applied), in arrival order."""
        self.poses: dict[str, Any] = {}
        self.session = open_session(bus.client_config([endpoint]), connect_timeout)
        s = self.session
        self._subs = [
            s.declare_subscriber(self.ks.events, self._cb("events")),
            s.declare_subscriber(self.ks.status, self._cb("status")),
            s.declare_subscriber(self.ks.robots("progress"), self._cb("progress")),
            s.declare_subscriber(self.ks.robots("tour"), self._cb("tour")),
            s.declare_subscriber(self.ks.robots("pose"), self._cb("pose")),
            s.declare_subscriber(f"{self.ks.root}/assign/*", self._cb("assign")),
            s.declare_subscriber(self.ks.supervisor("core"), self._cb("core")),
        ]

    def _cb(self, channel: str):
        def cb(sample) -> None:
            msg, _ = decode(channel, sample.payload.to_bytes())
            if msg is None:
                return
            with self.cond:
                if channel == "events":
                    self.events.append(msg)
                elif channel == "status":
                    self.status = msg
                elif channel == "progress":
                    self.progress.append(msg)
                elif channel == "tour":
                    self.tours.append(msg)
                elif channel == "assign":
                    self.assignments.append(msg)
                elif channel == "core":
                    self.core.append(msg)
                else:
                    self.poses[msg.robot] = msg
                self.cond.notify_all()

        return cb

    def wait_for(self, pred: Callable[[], Any], timeout: float, what: str = "condition") -> Any:
        deadline = time.monotonic() + timeout
        with self.cond:
            while True:
                value = pred()
                if value:
                    return value
                left = deadline - time.monotonic()
                if left <= 0:
                    raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}; last status: {self.status}")
                self.cond.wait(min(left, 0.2))

    def event(self, kind: str, robot: str | None = None) -> Any:
        for ev in self.events:
            if ev.kind == kind and (robot is None or ev.robot == robot):
                return ev
        return None

    def phase(self, *phases: str) -> bool:
        return self.status is not None and self.status.phase in phases

    def graph(self, mission, method: str = "improved"):
        """The graph of ``mission`` whose digest the last status reports (built once per digest)."""
        from planner.mission_core import graph_of_digest

        digest = self.status.graph_digest if self.status is not None else ""
        if self._graph is None or self._graph[0] != digest:
            found = graph_of_digest(mission, digest, graph_kind="paper" if method == "paper" else "cover")
            assert found is not None, f"no cover of {mission.name} has the digest {digest!r} of the last status"
            self._graph = (digest, found[1])
        return self._graph[1]

    def driven_paths(self, graph) -> list[list[tuple[float, float]]]:
        """Each driven edge's polyline, from the progress reports: the edges of the tour finished, and
        the required edges each robot reports done (cumulative, so it also covers time the
        observer could not hear, e.g. while the router was down).  Not the legs before a tour
        (``tour_index`` -1): a turn-back finishes an edge it drove only part of."""
        edges: set[int] = set()
        with self.cond:
            for p in self.progress:
                if p.event == "finish" and p.tour_index >= 0:
                    edges.add(p.edge)
                edges.update(p.edges_done)
        return [[tuple(w) for w in graph.edges[e].waypoints] for e in sorted(edges) if 0 <= e < len(graph.edges)]

    def close(self) -> None:
        if self.session is not None:
            self.session.close()
            self.session = None


class CleanSetUp:
    """A context manager of processes whose set-up (``_start``) cleans up after itself when it fails:
    ``with`` calls ``__exit__`` only once ``__enter__`` has returned, so a set-up that timed out
    (a supervisor that never planned) left its routers and supervisors running."""

    def _start(self) -> None:
        raise NotImplementedError

    def __exit__(self, *exc) -> None:
        raise NotImplementedError

    def __enter__(self):
        try:
            self._start()
        except BaseException:
            self.__exit__(*sys.exc_info())
            raise
        return self


class MissionRun(CleanSetUp):
    """A supervisor and agents as real processes (context manager; everything killed by PID on exit)."""

    def __init__(self, tmp: Path, mission: str = "sparse", robots: int = 3, time_scale: float = 50.0,
                 heartbeat_timeout: float = 1.0, supervisor_args: tuple[str, ...] = (), proximity: float | None = None,
                 unique_name: bool = False) -> None:
        """``unique_name``: run the mission under a name of its own (a copy of the file in ``tmp``), so
        that agents of other runs on a shared machine, reconnecting to a port this run reuses, are
        not of this mission (their robot ids would otherwise be live here)."""
        self.tmp = Path(tmp)
        self.mission_path = MISSIONS / f"{mission}.toml"
        if unique_name:
            import re

            text = self.mission_path.read_text()
            self.mission_path = self.tmp / f"{mission}.toml"
            self.mission_path.write_text(re.sub(r'(?m)^name\s*=\s*"([^"]*)"', rf'name = "\1-{os.getpid()}"', text, count=1))
        from planner.mission import load

        self.mission = load(self.mission_path)
        self.port = bus.free_port()
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        self.robots = robots
        self.time_scale = time_scale
        self.heartbeat_timeout = heartbeat_timeout
        self.supervisor_args = supervisor_args
        self.proximity = proximity
        self.procs: list[subprocess.Popen] = []
        self.agents: dict[str, subprocess.Popen] = {}
        self.supervisor: subprocess.Popen | None = None
        self.obs: Observer | None = None

    def start_supervisor(self, *extra: str) -> subprocess.Popen:
        argv = cli("supervisor", str(self.mission_path), "--listen", self.endpoint, "--robots", str(self.robots),
                   "--heartbeat-timeout", str(self.heartbeat_timeout), *self.supervisor_args, *extra)
        n = sum(1 for p in self.procs if "supervisor" in p.args)
        self.supervisor = popen(argv, self.tmp / f"supervisor{n}.log")
        self.procs.append(self.supervisor)
        return self.supervisor

    def start_agent(self, name: str, discover: bool = False) -> subprocess.Popen:
        """Start agent ``name``; ``discover``: no --mission, it finds the supervisor's mission on the bus."""
        argv = cli("agent", name, "--connect", self.endpoint, "--time-scale", str(self.time_scale))
        if not discover:
            argv += ["--mission", self.mission.name]
        if self.proximity is not None:
            argv += ["--proximity", str(self.proximity)]
        p = popen(argv, self.tmp / f"{name}.log")
        self.procs.append(p)
        self.agents[name] = p
        return p

    def _start(self) -> None:
        self.start_supervisor()
        self.obs = Observer(self.endpoint, self.mission.name)
        self.obs.wait_for(lambda: self.obs.event("planned"), 60, "the initial plan")
        for i in range(self.robots):
            self.start_agent(f"r{i + 1}")

    def __exit__(self, *exc) -> None:
        if self.obs is not None:
            self.obs.close()
        kill_all(self.procs)

    def wait_end(self, timeout: float = 60.0) -> Any:
        self.obs.wait_for(lambda: self.obs.phase("finished", "aborted", "failed"), timeout, "the end of the mission")
        return self.obs.status

    def graph(self):
        """The graph the mission runs on (the digest its statuses report): the supervisor may have
        chosen another cover than the standard one (``planner.cover_choice``)."""
        return self.obs.graph(self.mission)

    def coverage_pct(self) -> float:
        from planner.coverage import coverage

        paths = self.obs.driven_paths(self.graph())
        return coverage(self.mission.objects, self.mission.sensor, paths).overall_pct

    def logs(self) -> str:
        return "\n".join(f"--- {p.name}\n{p.read_text()[-3000:]}" for p in sorted(self.tmp.glob("*.log")))
