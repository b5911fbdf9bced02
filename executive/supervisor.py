"""The mission supervisor: the IO shell around the mission core (Williams & Burdick ICRA 2006,
Sections IV-A.1 and V; the core is ``planner.mission_core``).

It runs the embedded Zenoh router and serves the inspection graph.  Its loop
is raft's application loop: turn each Zenoh sample into a core event, ``step``
it, record the event on ``bcov/M/supervisor/core`` (event sourcing: ``log
check`` and a standby replay that stream), and turn the actions into messages:
assignments, the fleet-wide hold, mission events, command replies.  A timer
tick carries the time (losses by heartbeat timeout, queued joins, the end).
Status is read from the core's state, with poses overlaid for display.
With ``plan_on_join`` the mission is planned when the first agent's token (or a command) arrives.

Failover (hot standby): a ``standby`` supervisor follows the active one's core-event stream (history
from the active's ``core`` queryable, then live), replaying it through the same ``step``.  When the
active's liveliness token drops (crash) or its status and records stop beyond ``takeover_timeout``
(hang), it takes the next epoch (term), republishes the current orders under it (agents keep their
tours: same plan), feeds the core what it heard from the robots meanwhile (tokens dropped, heartbeats,
progress) and runs the loop.  Every assignment, hold, status, reply and record carries the epoch; a
supervisor that sees a higher epoch than its own (a record, a status, or the ``role`` query it makes
after a stall of its own loop) steps down and never publishes again: a client of routers follows the
new active one as a standby from then on (``rejoin``), an embedded-router supervisor exits.
A standby cut from the active one (a partition, not a crash) does not take over unless it reaches
its own router and a strict majority of the robots in the plan (``_takeover_blocked``).  The other
side of that rule: each standby holds a liveliness token, and an active supervisor that loses it while
it reaches fewer than half of those robots steps down (``_check_quorum``), keeping its state to take
over again if nobody else can; so a partition leaves at most one active supervisor.
A loop that did not run for a while (frozen, starved) judges no silence that began before it woke:
the active forgives the robots' heartbeat gaps (``Tick.stall``), a standby the active's.

State is owned by the main loop thread; Zenoh callbacks only enqueue.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import os
import queue
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import msgspec

from executive import bus as busmod
from executive.messages import (
    Abort,
    AddObject,
    CommandRecord,
    Control,
    CoreRecord,
    DropCounter,
    GraphMessage,
    Ignore,
    MissionEvent,
    MissionStatus,
    Pause,
    Replan,
    Reply,
    Resume,
    RobotAdd,
    RobotRemove,
    RobotStatus,
    Status,
    SupervisorRole,
    assignment_message,
    decode,
    encode,
)
from planner import mission_core as core

__all__ = ["SupervisorConfig", "Supervisor", "main"]


@dataclass
class SupervisorConfig:
    mission: str
    """Path of the mission file."""
    listen: list[str] = field(default_factory=lambda: [busmod.DEFAULT_ENDPOINT])
    zenoh_config: str | None = None
    heartbeat_timeout: float = 1.0
    robots: int | None = None
    """Team size (default: the mission's team.robots)."""
    resume: bool = False
    method: str = "improved"
    cover: str = "best"
    """The cover graph's candidates: "best" (``planner.cover_choice``: plan on each, keep the shortest) or a name."""
    keep_or_revise: bool | None = None
    """Keep-or-revise in revisions; None: on for "improved", off for "paper"."""
    join_timeout: float = 30.0
    """An initial robot that never shows up within this time is lost."""
    resume_wait: float = 20.0
    """``--resume`` waits this long for the first agent's state (then until no new one answers for 1 s)."""
    linger: float = 1.0
    """Seconds the final status keeps being published before exit."""
    proximity: float | None = None
    """Proximity radius suggested to agents (default 0.5 * r_min)."""
    status_hz: float = 2.0
    rate: float = 100.0
    plan_on_join: bool = False
    """Plan when the first agent (or command) shows up, not at once: ``start`` launches its recorder
    before the agents, so the log then holds the whole event stream from ``Started``."""
    ros2: Any = None
    """executive.ros2.Ros2Options: also events/status as ROS 2 topics, commands as services."""
    connect: list[str] = field(default_factory=list)
    """Router endpoints to attach to as a client (``bcov-mission router``); empty: run an embedded router on ``listen``."""
    standby: bool = False
    """Follow the active supervisor's core stream and take over when it is lost."""
    takeover_timeout: float = 1.5
    """A standby takes over when it has heard nothing from the active supervisor for this long (hang)."""
    stall: float = 0.3
    """A loop gap longer than this (s) means this process was frozen: ask who is active before acting."""
    rejoin: bool = True
    """A client supervisor (``connect``) deposed by a higher epoch becomes a standby again (False: it exits 3)."""


_COMMAND_EVENTS = {
    RobotRemove: lambda c, t: core.RemoveRobot(t=t, robot=c.robot),
    RobotAdd: lambda c, t: core.AddRobots(t=t, count=c.count),
    Ignore: lambda c, t: core.IgnoreObjects(t=t, ids=tuple(c.ids)),
    AddObject: lambda c, t: core.AddObjects(t=t, objects=tuple(c.objects)),
    Pause: lambda c, t: core.Pause(t=t),
    Resume: lambda c, t: core.Resume(t=t),
    Abort: lambda c, t: core.Abort(t=t),
    Replan: lambda c, t: core.Replan(t=t),
}


class Supervisor:
    def __init__(self, config: SupervisorConfig) -> None:
        self.config = config
        self.drops = DropCounter()
        self.inbox: queue.SimpleQueue = queue.SimpleQueue()
        self.core: core.CoreState | None = None
        self.assignments: dict[str, bytes] = {}
        self.session = None
        self.t0 = time.monotonic()
        self._stack = contextlib.ExitStack()
        self._pubs: dict[str, Any] = {}
        self._ended_at: float | None = None
        self._next_status = 0.0
        self._record_seq = 0
        self.records: list[core.CoreEvent] = []
        """Every event applied, in order (what is published on the core channel)."""
        self.poses: dict[str, tuple[float, float, float, str]] = {}
        self.revision_ms: list[float] = []
        self.last_reply: Reply | None = None
        self.epoch = 0
        self.role = "standby" if config.standby else "active"
        self.max_epoch = 0
        """The highest epoch seen on the bus (own included)."""
        self.record_bytes: list[bytes] = []
        """The encoded CoreRecords so far (served to a standby catching up)."""
        self.stale_epoch = 0
        """Records, statuses and role answers of an older epoch seen (and ignored)."""
        self._token = None
        self._token_scope = contextlib.ExitStack()
        """Holds the active role's liveliness token (released on step-down, before the session)."""
        self._standby_scope = contextlib.ExitStack()
        """Holds a standby's liveliness token (the active's quorum watch; released on takeover)."""
        self._standby_token = None
        self._quorum_watch: tuple[float, tuple[str, ...]] | None = None
        """(time a standby's token dropped, the plan's members then): see :meth:`_check_quorum`."""
        self._own_history = False
        """Stepped down for want of a quorum: this core may hold records the next active never saw."""
        self._follow: dict[int, CoreRecord] = {}
        self._heard = time.monotonic()
        self._active_gone = False
        self._last_record_at = 0.0
        self._t0_est = float("inf")
        self._tokens: dict[str, bool] = {}
        self._heard_robots: list[tuple] = []
        self._held_gone: list[tuple[str, float]] = []
        self._down: list[tuple[float, float]] = []
        self._zids: tuple[str, ...] | None = None
        """Monotonic intervals when this client supervisor had no router."""
        self._job: tuple[core.CoreState, core.Tick, concurrent.futures.Future, float] | None = None
        """A tick being stepped off the loop (it may revise): (base state, event, result, start)."""
        self._pool: concurrent.futures.ThreadPoolExecutor | None = None
        self.stalls: list[float] = []
        """Seconds of each stall of the loop this supervisor noticed (told to the core as ``Tick.stall``)."""

    # ------------------------------------------------------------------ setup
    def load(self) -> None:
        from executive.cli_plan import cover_line
        from executive.progress import phase_line
        from planner.cover_choice import choose_cover, covers_to_try
        from planner.graph import MissionGraphs
        from planner.krpp import solve
        from planner.mission import load
        from planner.network import network_from_graph, shortest_paths

        self.mission = load(self.config.mission)
        self.ks = busmod.KeySpace(self.mission.name)
        self.k = self.config.robots or self.mission.team.robots
        method = self.config.method
        # the covers the routing chooses among (planner.cover_choice).  A standby takes the active's
        # choice from its Started record, and a resumed supervisor the agents' (their graph digest,
        # planner.mission_core's resume); either rebuilds the graph there if it differs, so it plans
        # nothing here and builds the standard cover
        follows = (self.config.standby or self.config.resume) and self.config.cover == "best"
        covers = ("standard",) if follows else covers_to_try(self.mission, method, self.config.cover)
        now = {"cover": covers[0], "built": 0.0}

        graphs = MissionGraphs(self.mission, covers, "paper" if method == "paper" else "cover")  # sharing their common steps

        def build(mission, cover):
            now["cover"] = cover
            label = "graph" if len(covers) == 1 else f"graph ({cover} cover)"
            # each set-up phase is told on stderr as it ends: `start` shows them on a large site
            graph, _ = graphs.build(cover, time.perf_counter,
                                    lambda name, s: print(phase_line(f"{label}: {name}", s), file=sys.stderr, flush=True))
            now["built"] = time.perf_counter()
            return graph

        def plan(net, sp):
            print(phase_line(f"shortest paths ({net.n_vertices} vertices, {len(net.edges)} edges)",
                             time.perf_counter() - now["built"]), file=sys.stderr, flush=True)
            t0 = time.perf_counter()
            p = solve(net, sp, self.k, method=method)  # type: ignore[arg-type]  # the core's initial plan, on this cover
            print(phase_line(f"plan on the {now['cover']} cover: max tour {p.max_length:.1f}", time.perf_counter() - t0),
                  file=sys.stderr, flush=True)
            return p

        self._solved = None
        if len(covers) == 1:  # planned by the core on Started
            self._graph = build(self.mission, covers[0])
            self._net = network_from_graph(self._graph)
            self._sp = shortest_paths(self._net)
            print(phase_line(f"shortest paths ({self._net.n_vertices} vertices, {len(self._net.edges)} edges)",
                             time.perf_counter() - now["built"]), file=sys.stderr, flush=True)
            self.cover = covers[0]
        else:  # the core's initial plan is the chosen one: solve() on the chosen graph, not solved again
            choice = choose_cover(self.mission, covers, plan, build=build)
            self._graph, self._net, self._sp, self.cover = choice.graph, choice.net, choice.sp, choice.cover
            self._solved = choice.plan
            print(f"[supervisor] {cover_line(choice)}", file=sys.stderr, flush=True)
        self._serve_graph(self.mission, self._graph, core.graph_digest(self._graph))

    def _serve_graph(self, mission, graph, digest: str) -> None:
        prox = self.config.proximity if self.config.proximity is not None else 0.5 * mission.sensor.r_min
        self.graph_bytes = encode(GraphMessage(mission=mission.name, digest=digest, speed=mission.team.speed, graph=graph,
                                               proximity=prox, objects=list(mission.objects), r_max=mission.sensor.r_max))

    def open(self) -> None:
        import zenoh

        # Mission time (and the join window, ``join_timeout``) starts here, once ``load`` has built
        # the graph and its shortest paths: no agent can join before the graph is served, and on a
        # large or loaded site that build took most of the 30 s window (field-120 under two test
        # suites at once: planned at 58 s, every robot lost as "never joined" at 61 s).
        self.t0 = time.monotonic()
        cfg = self.config
        if cfg.connect:
            zconf = busmod.make_config(mode="client", endpoints=cfg.connect, config_file=cfg.zenoh_config)
        else:
            zconf = busmod.make_config(mode="router", endpoints=cfg.listen, config_file=cfg.zenoh_config)
        st = self._stack
        self.session = s = st.enter_context(zenoh.open(zconf))
        ks = self.ks
        for name in ("events", "commands", "control", "core"):
            self._pubs[name] = st.enter_context(busmod.reliable_publisher(s, ks.supervisor(name)))
        self._pubs["status"] = st.enter_context(busmod.lossy_publisher(s, ks.status))
        st.enter_context(s.declare_queryable(ks.graph, self._on_graph_query))
        st.enter_context(s.declare_queryable(f"{ks.root}/assign/*", self._on_assign_query))
        st.enter_context(s.declare_queryable(ks.command, self._on_command_query))
        st.enter_context(s.declare_queryable(ks.status, self._on_status_query))
        for ch in ("heartbeat", "pose", "progress", "tour", "detection", "cut"):
            st.enter_context(s.declare_subscriber(ks.robots(ch), self._sample_cb(ch)))
        st.enter_context(s.liveliness().declare_subscriber(ks.robots("alive"), self._on_liveliness, history=True))
        if self.config.ros2 is not None:
            from executive.ros2.bridge import SupervisorBridge

            st.enter_context(SupervisorBridge(s, ks, self.config.ros2))
        st.enter_context(s.declare_queryable(ks.supervisor("role"), self._on_role_query))
        st.enter_context(s.declare_queryable(ks.supervisor("core"), self._on_core_query))
        remote = zenoh.Locality.REMOTE  # the other supervisors' records and statuses, not its own
        st.enter_context(s.declare_subscriber(ks.supervisor("core"), self._sample_cb("sup_core"), allowed_origin=remote))
        st.enter_context(s.declare_subscriber(ks.status, self._sample_cb("sup_status"), allowed_origin=remote))
        st.enter_context(s.liveliness().declare_subscriber(ks.supervisor_alive, self._on_sup_liveliness, history=True))
        st.enter_context(s.liveliness().declare_subscriber(ks.supervisor_standby, self._on_sup_liveliness, history=True))
        if self.role == "active":
            self.max_epoch = self.epoch = self._epoch_on_bus() + 1  # a new term if another supervisor is up (0 if none)
            self._declare_token()

    def _declare_token(self) -> None:
        self._token = self._token_scope.enter_context(self.session.liveliness().declare_token(self.ks.supervisor_alive))

    def _epoch_on_bus(self) -> int:
        """The highest epoch another supervisor of this mission answers the role query with (-1: none)."""
        best = -1
        for payload in busmod.query(self.session, self.ks.supervisor("role"), timeout=0.5, every=True):
            msg, _ = decode("role", payload)
            if msg is not None and msg.pid != os.getpid():
                best = max(best, msg.epoch)
        return best

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True)
        self._standby_scope.close()
        self._token_scope.close()
        self._stack.close()
        self.session = None

    # convenience views of the core state
    @property
    def phase(self) -> str:
        return self.core.phase if self.core is not None else "running"

    @property
    def plan_seq(self) -> int:
        return self.core.plan_seq if self.core is not None else 0

    def now(self) -> float:
        return time.monotonic() - self.t0

    # ------------------------------------------------------------- callbacks
    def _sample_cb(self, channel: str):
        def cb(sample) -> None:
            self.inbox.put((channel, str(sample.key_expr), sample.payload.to_bytes(), time.monotonic()))

        return cb

    def _on_liveliness(self, sample) -> None:
        import zenoh

        kind = "alive" if sample.kind == zenoh.SampleKind.PUT else "gone"
        self.inbox.put((kind, str(sample.key_expr), b"", time.monotonic()))

    def _on_sup_liveliness(self, sample) -> None:
        import zenoh

        put = sample.kind == zenoh.SampleKind.PUT
        if str(sample.key_expr) == self.ks.supervisor_standby:
            kind = "sb_alive" if put else "sb_gone"
        else:
            kind = "sup_alive" if put else "sup_gone"
        self.inbox.put((kind, str(sample.key_expr), b"", time.monotonic()))

    def _on_role_query(self, query) -> None:
        with query:
            query.reply(self.ks.supervisor("role"), encode(SupervisorRole(pid=os.getpid(), role=self.role, epoch=self.epoch)))  # type: ignore[arg-type]

    def _on_core_query(self, query) -> None:
        with query:
            if self.role == "active":
                for data in list(self.record_bytes):
                    query.reply(self.ks.supervisor("core"), data)

    def _on_graph_query(self, query) -> None:
        with query:
            if self.role == "active":
                query.reply(self.ks.graph, self.graph_bytes)

    def _on_assign_query(self, query) -> None:
        with query:
            parsed = self.ks.parse(str(query.key_expr))
            if parsed is None or parsed[0] != "assign":
                return
            payload = self.assignments.get(parsed[1])
            if payload is not None and self.role == "active":
                query.reply(self.ks.assign(parsed[1]), payload)

    def _on_status_query(self, query) -> None:
        """The current status, for an agent confirming a final status it heard (agents/agent.py)."""
        c = self.core  # read once: the loop may replace it meanwhile (an immutable value)
        with query:
            if self.role == "active" and c is not None:
                query.reply(self.ks.status, encode(self.status(c)))

    def _on_command_query(self, query) -> None:
        if self.role != "active":
            with query:
                return  # only the active supervisor answers operators
        payload = query.payload.to_bytes() if query.payload is not None else b""
        cmd, reason = decode("command", payload)
        if cmd is None:
            self.inbox.put(("badcmd", reason, b"", time.monotonic()))
            with query:
                query.reply(self.ks.command, encode(Reply(ok=False, command="?", message=f"bad command ({reason})")))
            return
        if isinstance(cmd, Status):
            # answered here, from the state the loop holds now (an immutable value): a
            # revision running on the loop's worker never delays it
            with query:
                query.reply(self.ks.command, encode(self.status_reply()))
            return
        self.inbox.put(("command", query, cmd, time.monotonic()))

    # ----------------------------------------------------------- the core loop
    def start(self, resume: bool = False) -> None:
        """Record ``Started`` and plan (or wait for the agents' states on resume)."""
        cfg = core.CoreConfig(robots=self.k, method=self.config.method, keep_or_revise=self.config.keep_or_revise,  # type: ignore[arg-type]
                              heartbeat_timeout=self.config.heartbeat_timeout, join_timeout=self.config.join_timeout,
                              cover=self.cover)  # type: ignore[arg-type]
        ev = core.Started(t=self.now(), config=cfg, mission=self.mission, resume=resume)
        t0 = time.perf_counter()
        state, actions = core.start(ev, graph=self._graph, net=self._net, sp=self._sp, solved=None if resume else self._solved)
        if not resume:
            self.revision_ms.append((time.perf_counter() - t0) * 1000.0)
            from executive.progress import phase_line

            print(phase_line(f"plan: {self.k} robots, method {self.config.method}", time.perf_counter() - t0),
                  file=sys.stderr, flush=True)
        self._record(ev)
        self.core = state
        self._perform(actions)

    def initial_plan(self) -> None:
        self.start(resume=False)

    def apply(self, event) -> list:
        """Step the core with ``event``, record it, perform the actions; returns them."""
        before = self.core
        t0 = time.perf_counter()
        try:
            state, actions = core.step(before, event)
        except Exception as exc:  # noqa: BLE001 - a core bug on one input: not applied, not recorded, told once
            detail = f"{type(event).__name__} not applied: {type(exc).__name__}: {exc}"
            self._put("events", MissionEvent(kind="core_error", robot=getattr(event, "robot", ""), detail=detail, plan_seq=before.plan_seq))
            print(f"[supervisor] core_error {detail}", file=sys.stderr, flush=True)
            return []
        dt = (time.perf_counter() - t0) * 1000.0
        self._commit(before, event, state, actions, dt)
        return actions

    def _commit(self, before, event, state, actions: list, dt_ms: float) -> None:
        if (isinstance(event, core.Tick) and not actions and not before.pending_lost and not before.pending_join
                and not event.stall):
            self.core = state  # a tick that changed nothing is not recorded
            return
        self._record(event)
        self.core = state
        if any(isinstance(a, core.Publish) and a.order.active for a in actions):
            self.revision_ms.append(dt_ms)
        self._perform(actions)

    def _tick(self, t: float, stall: float) -> None:
        """Step a tick: at once when it only checks, on the worker when it may revise (the loop keeps
        answering; samples wait in the inbox with their arrival times, so nothing is judged stale)."""
        ev = core.Tick(t=t, stall=stall)
        if not core.tick_may_revise(self.core, t):
            self.apply(ev)
            return
        if self._pool is None:
            self._pool = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="revise")
        self._job = (self.core, ev, self._pool.submit(core.step, self.core, ev), time.perf_counter())
        self._finish_job(timeout=0.05)  # a small revision completes in the same iteration

    def _finish_job(self, timeout: float = 0.0) -> bool:
        """Apply the off-loop tick if it is done; True when no job is left."""
        if self._job is None:
            return True
        base, ev, fut, t0 = self._job
        try:
            state, actions = fut.result(timeout=timeout)
        except concurrent.futures.TimeoutError:
            return False
        except Exception:  # noqa: BLE001 - the same report as a core error on the loop
            self._job = None
            self.apply(ev)
            return True
        self._job = None
        if self.core is not base:  # fenced: the state it started from changed meanwhile; step it again
            self.apply(ev)
            return True
        self._commit(base, ev, state, actions, (time.perf_counter() - t0) * 1000.0)
        return True

    def _record(self, event) -> None:
        self._record_seq += 1
        self.records.append(event)
        data = encode(CoreRecord(seq=self._record_seq, event=event, epoch=self.epoch))
        self.record_bytes.append(data)
        pub = self._pubs.get("core")
        if pub is not None and self.role == "active":
            pub.put(data)

    def _perform(self, actions: list) -> None:
        for a in actions:
            match a:
                case core.Publish(order=o):
                    self._publish_assignment(o)
                case core.Republish(robot=name):
                    payload = self.assignments.get(name)
                    if payload is not None and self.session is not None and self.role == "active":
                        self._assign_pub(name).put(payload)
                case core.SetControl(seq=seq, paused=paused):
                    self._put("control", Control(seq=seq, paused=paused, epoch=self.epoch))
                case core.Emit(kind=kind, robot=robot, detail=detail, plan_seq=seq, robots=robots):
                    if kind == "duplicate":
                        self.drops.drop("duplicate_robot")
                    self._put("events", MissionEvent(kind=kind, robot=robot, detail=detail, plan_seq=seq, robots=list(robots)))
                    print(f"[supervisor] {kind} {robot} {detail}".rstrip(), file=sys.stderr, flush=True)
                case core.GraphChanged():
                    self._serve_graph(self.core.mission, self.core.graph, self.core.digest)
                case core.CommandReply() | core.End():
                    pass  # replies are answered by _command; the end is the core's phase

    def _put(self, channel: str, msg) -> None:
        pub = self._pubs.get(channel)
        if pub is not None and self.role == "active":
            busmod.put(pub, msg)

    def _assign_pub(self, robot: str):
        pub = self._pubs.get("assign/" + robot)
        if pub is None:
            pub = self._pubs["assign/" + robot] = self._stack.enter_context(busmod.reliable_publisher(self.session, self.ks.assign(robot)))
        return pub

    def _publish_assignment(self, o: core.Order) -> None:
        data = encode(assignment_message(o, self.epoch))
        self.assignments[o.robot] = data
        if self.session is not None and self.role == "active":
            self._assign_pub(o.robot).put(data)

    # ------------------------------------------------------------------ resume
    def resume_state(self) -> None:
        """``--resume``: gather the agents' states and hand them to the core."""
        # Wait for the first agent as long as resume_wait, then until no new one answers for
        # `settle` s: agents reconnect at their own pace (their back-off, bus.RETRY).
        settle = 1.0
        deadline = time.monotonic() + self.config.resume_wait
        states: dict[str, Any] = {}
        last_new = time.monotonic()
        while time.monotonic() < deadline:
            for payload in busmod.query(self.session, self.ks.robots("state"), timeout=1.0):
                msg, reason = decode("state", payload)
                if msg is None:
                    self.drops.drop(reason)
                    continue
                if msg.robot not in states:
                    last_new = time.monotonic()
                states[msg.robot] = msg
            if states and time.monotonic() - last_new > settle:
                break
            time.sleep(0.1)
        # a resumed supervisor is a new term: above every epoch the agents obey
        self.max_epoch = self.epoch = max([self.epoch] + [st.epoch + 1 for st in states.values()])
        if self.core is None:
            self.start(resume=True)
        fields = set(core.AgentReport.__struct_fields__)
        reports = tuple(
            msgspec.convert({k: v for k, v in msgspec.structs.asdict(st).items() if k in fields}, core.AgentReport)
            for st in states.values()
        )
        self.apply(core.Resumed(t=self.now(), agents=reports))

    # ------------------------------------------------------------------ loop
    def run(self, stop: threading.Event) -> int:
        period = 1.0 / self.config.rate
        # a loop iteration this much longer than its period is a stall of ours (starved, frozen,
        # or a long step), not the robots' silence: the next tick tells the core
        stall_limit = max(0.2, 0.25 * self.config.heartbeat_timeout)
        last = time.monotonic()
        stall = 0.0
        while not stop.is_set():
            now = time.monotonic()
            self._watch_link(now)
            if not self._link_up():
                # our own router is gone (a client of `router`s): what we do not hear now is not the
                # robots' doing; wait for Zenoh to reattach us, then ask who is active, as after a freeze
                down = now
                self._down.append((down, float("inf")))
                while not self._link_up() and not stop.wait(0.02):
                    pass
                self._down[-1] = (down, time.monotonic())
                self._after_stall(self.config.takeover_timeout + time.monotonic() - down, stop)
                stall = max(stall, time.monotonic() - down)
            else:
                gap = now - last - period
                if now - last > self.config.stall:
                    self._after_stall(now - last, stop)  # a freeze: ask who is active before acting
                if gap > stall_limit:
                    self.stalls.append(gap)
                    print(f"[supervisor] stalled {gap:.2f} s; heartbeat gaps before now are not judged", file=sys.stderr, flush=True)
                    stall = max(stall, gap)
            last = time.monotonic()
            if not self._finish_job():
                stop.wait(period)
                continue
            self._drain()
            self._check_quorum(time.monotonic())  # before a robot that went with the standby is lost
            self._release_gone(time.monotonic())
            if self.role != "active":
                return 3
            if self.core is None:
                if now - self.t0 <= self.config.join_timeout:
                    stop.wait(period)
                    continue
                self.initial_plan()  # nobody came: plan anyway (the team is lost by join timeout)
            # a freeze that began after the check above (in the drain, say) shows only here: the
            # tick would judge heartbeats that are still queued in Zenoh's (also frozen) threads
            body = time.monotonic() - last
            if body > self.config.stall:
                self._after_stall(body, stop)
                if self.role != "active":
                    return 3
            if body > stall_limit:
                self.stalls.append(body)
                stall = max(stall, body)
                last = time.monotonic()  # counted once: the next iteration measures from here
            self._tick(time.monotonic() - self.t0, stall)
            stall = 0.0
            if self._job is not None:
                stop.wait(period)
                continue
            if now >= self._next_status:
                self._next_status = now + 1.0 / self.config.status_hz
                self._put("status", self.status())
            if self.phase in core.TERMINAL_PHASES:
                if self._ended_at is None:
                    self._ended_at = now
                    self._next_status = now
                elif now - self._ended_at > self.config.linger:
                    self._put("status", self.status())
                    break
            stop.wait(period)
        return 0 if self.phase == "finished" else 1

    def _drain(self) -> None:
        batch = []
        while True:
            try:
                batch.append(self.inbox.get_nowait())
            except queue.Empty:
                break
        # another supervisor's records and statuses first: a higher epoch deposes us before we act
        # on what the robots said meanwhile (after a partition both arrive together)
        batch.sort(key=lambda item: not item[0].startswith("sup_"))
        for kind, key, payload, t in batch:
            if kind in ("sb_alive", "sb_gone"):
                self._on_standby_token(kind == "sb_alive", t)
                continue
            if kind in ("alive", "gone"):
                self._note_token(kind, key)  # the robots as witnesses (_check_quorum)
            if self.core is None and kind in ("command", "alive"):  # plan_on_join: the first agent (or command) is here
                self.initial_plan()
            if kind == "gone" and self.config.connect:
                self._held_gone.append((key, t))  # judged once we know whether our own router went (_release_gone)
                continue
            self._dispatch(kind, key, payload, t - self.t0)

    _GONE_HOLD = 0.15
    """A client supervisor holds a dropped robot token this long (s): when its own router goes, every
    token vanishes at once, a moment before ``routers_zid()`` says so (reconnection takes >= 100 ms)."""

    def _release_gone(self, now: float) -> None:
        keep = []
        for key, t in self._held_gone:
            if now - t < self._GONE_HOLD:
                keep.append((key, t))
            elif not self._link_up() or any(a - 0.5 <= t <= b + 0.5 for a, b in self._down):
                self.drops.drop("link_down")  # it vanished with our router: heartbeats judge that robot
            else:
                self._dispatch("gone", key, b"", t - self.t0)
        self._held_gone = keep
        self._down = [(a, b) for a, b in self._down if b > now - 5.0]

    _QUORUM_SETTLE = 0.1
    """Seconds after a standby's token drops before the robots are counted: the tokens that went with
    the same link arrive meanwhile, and it is less than ``_GONE_HOLD``, so a robot that went with the
    standby is counted before its loss is acted on."""

    def _on_standby_token(self, alive: bool, t: float) -> None:
        """A standby's token came or went.  Gone (a crash, or a partition between us): watch the
        quorum for a while (:meth:`_check_quorum`).  Back: the watch ends."""
        if alive:
            self._quorum_watch = None
        elif (self.role == "active" and self.core is not None and self._quorum_watch is None
              and self.core.phase not in core.TERMINAL_PHASES):  # at the end, standby and robots leave
            self._quorum_watch = (t, tuple(r.name for r in self.core.members()))

    def _check_quorum(self, now: float) -> None:
        """Step down when a standby went out of reach and this side holds fewer than half of the
        robots that were in the plan then (their liveliness tokens): the standby's side then holds a
        strict majority and takes over (``_takeover_blocked``), so exactly one side stays active.
        With half or more it stays (a crashed standby, or an even split where neither takes over).
        Checked for ``takeover_timeout`` + 1 s after the drop, and never across a cut of our own link
        (every token vanishes with it; the ``role`` query after it decides)."""
        if self._quorum_watch is None or self.role != "active":
            return
        since, members = self._quorum_watch
        if now - since > self.config.takeover_timeout + 1.0 or not members or self.phase in core.TERMINAL_PHASES:
            self._quorum_watch = None
            return
        if not self._link_up() or any(a - 0.5 <= since <= b + 0.5 for a, b in self._down):
            self._quorum_watch = None
            return
        if now - since < self._QUORUM_SETTLE:
            return
        seen = sum(1 for n in members if self._tokens.get(n, False))
        if 2 * seen < len(members):
            self._own_history = True
            self._step_down(f"the standby is out of reach and this side reaches {seen} of the {len(members)} robots in the plan")

    def _dispatch(self, kind: str, key, payload, t: float) -> None:
        if kind.startswith("sup_"):
            self._supervisor_sample(kind, payload)
            return
        if self.role != "active":
            return
        if kind == "command":
            self._command(key, payload, t)
            return
        if kind == "badcmd":
            self.drops.drop(key)
            return
        ev = self.sample_event(kind, key, payload, t)
        if ev is not None:
            self.apply(ev)

    def sample_event(self, kind: str, key: str, payload: bytes, t: float):
        """The core event of one bus sample, or None (the sample is dropped and counted)."""
        parsed = self.ks.parse(key)
        if parsed is None or parsed[0] != "robot":
            self.drops.drop("wrong_key")
            return None
        name = parsed[1]
        if kind == "alive":
            return core.Joined(t=t, robot=name)
        if self.core is None:  # plan_on_join, not planned yet: no member; a token (or a command) plans, the next beat counts
            self.drops.drop("unknown_robot")
            return None
        if kind == "gone":
            return core.Gone(t=t, robot=name)
        msg, reason = decode(kind, payload)
        if msg is None:
            self.drops.drop(reason)
            return None
        if msg.robot != name:
            self.drops.drop("wrong_key")
            return None
        r = self.core.robots.get(name)
        if r is None or r.status is core.Member.REQUESTED:
            self.drops.drop("unknown_robot")
            return None
        match kind:
            case "heartbeat":
                return core.Beat(t=t, robot=name, state=msg.state, plan_seq=msg.plan_seq, dropped=msg.dropped, session=msg.session)
            case "pose":
                self.poses[name] = (msg.x, msg.y, msg.remaining, msg.state)
                return None
            case "detection":
                from planner.discovery import detected_object

                return core.AddObjects(t=t, objects=(detected_object(msg.object_id, msg.outline),), detected_by=name)
            case "tour":
                if msg.plan_seq != r.assigned_seq:
                    self.drops.drop("stale_plan_seq")
                    return None
                return core.Routed(t=t, robot=name, plan_seq=msg.plan_seq, start=msg.start, end=msg.end, edges=tuple(msg.edges),
                                   vertices=tuple(msg.vertices), length=msg.length)
            case "cut":
                if msg.epoch > self.epoch:
                    self.drops.drop("stale_epoch")  # a plan of an epoch nobody issued yet: forged
                    return None
                return core.CutReported(t=t, robot=name, plan_seq=msg.plan_seq, steps=tuple(tuple(x) for x in msg.steps),
                                        trail=tuple(tuple(p) for p in msg.trail), vertex=msg.vertex, on=tuple(msg.on),
                                        session=msg.session)
            case "progress":
                if msg.plan_seq < self.core.graph_seq:
                    self.drops.drop("stale_plan_seq")  # edge ids of the graph before add-object
                    return None
                if msg.plan_seq < r.assigned_seq:
                    self.drops.drop("stale_plan_seq")  # its edges are still credited; its position is not
                return core.Moved(t=t, robot=name, plan_seq=msg.plan_seq, tour_index=msg.tour_index, edge=msg.edge, event=msg.event,
                                  edges_done=tuple(msg.edges_done), from_vertex=msg.from_vertex, to_vertex=msg.to_vertex, x=msg.x, y=msg.y)
        return None

    # -------------------------------------------------------------- failover
    def _supervisor_sample(self, kind: str, payload: bytes) -> None:
        """Another supervisor's record, status or token (an active one learns it is deposed)."""
        if kind in ("sup_alive", "sup_gone"):
            self._active_gone = kind == "sup_gone"
            return
        msg, reason = decode("core" if kind == "sup_core" else "status", payload)
        if msg is None:
            self.drops.drop(reason)
            return
        self.max_epoch = max(self.max_epoch, msg.epoch)
        if self.role == "active":
            if msg.epoch > self.epoch:
                self._step_down(f"epoch {msg.epoch} is active")
            elif msg.epoch < self.epoch:
                self.stale_epoch += 1
        elif self.role == "standby":
            if self._own_history and msg.epoch > self.epoch:
                self._forget_own_history(msg.epoch)
            self._follow_sample(kind, msg)

    def _watch_link(self, now: float) -> None:
        """Note when a client supervisor's router changes (Zenoh reattached it to another one, maybe
        within milliseconds): robot tokens that vanished then went with our link, not with the robots."""
        if not self.config.connect or self.session is None:
            return
        zids = tuple(sorted(str(z) for z in self.session.info.routers_zid()))
        if zids != self._zids:
            if self._zids is not None:
                self._down.append((now, now))
            self._zids = zids

    def _link_up(self) -> bool:
        """False while a client supervisor has no router (an embedded router is always up)."""
        return not self.config.connect or self.session is None or bool(self.session.info.routers_zid())

    def _after_stall(self, gap: float, stop: threading.Event) -> None:
        """This process was frozen (or cut from its router) for ``gap`` s: ask who is active before
        acting.  Frozen longer than a standby waits and with no other supervisor answering, it keeps
        asking (publishing nothing) for takeover_timeout + 1 s more: its own link may still be reconnecting."""
        deadline = time.monotonic() + (self.config.takeover_timeout + 1.0 if gap > self.config.takeover_timeout else 0.0)
        while True:
            other = self._epoch_on_bus()
            if other > self.epoch:
                self._step_down(f"a higher epoch answered after a stall of {gap:.1f} s")
                return
            if other >= 0 or time.monotonic() >= deadline or stop.wait(0.2):
                if other < 0 and gap > self.config.takeover_timeout:
                    print(f"[supervisor] no other supervisor answers after a gap of {gap:.1f} s: carrying on under epoch {self.epoch}",
                          file=sys.stderr, flush=True)
                return  # a standby still answers under our epoch (or nobody came): carry on

    def _step_down(self, why: str) -> None:
        """Deposed: never publish, answer or hold the token again (the loop ends)."""
        if self.role != "active":
            return
        self.role = "stepped_down"
        self._token_scope.close()  # the active's token: a standby (or agents) learn it is gone
        self._token = None
        print(f"[supervisor] stepped down from epoch {self.epoch}: {why}", file=sys.stderr, flush=True)

    def _follow_sample(self, kind: str, msg) -> None:
        now = time.monotonic()
        if msg.epoch < self.max_epoch:
            self.stale_epoch += 1
            return
        self._heard = now
        if kind != "sup_core":
            return
        self._last_record_at = now
        self._t0_est = min(self._t0_est, now - msg.event.t)
        self._heard_robots = []  # the active heard them before it recorded this
        if msg.seq > self._record_seq:
            self._follow[msg.seq] = msg
        self._apply_followed()

    def _apply_followed(self) -> None:
        """Apply the followed records in order, from the first missing sequence number on."""
        while self._record_seq + 1 in self._follow:
            rec = self._follow.pop(self._record_seq + 1)
            ev = rec.event
            if isinstance(ev, core.Started):
                # our graph if it is the one recorded (a standby builds the standard cover; the active may have chosen another)
                graph = self._graph if ev.mission == self.mission and ev.config.cover == self.cover else None
                self.core, _ = core.start(ev, graph=graph, net=self._net if graph else None, sp=self._sp if graph else None)
            elif self.core is None:
                return
            else:
                try:
                    self.core, _ = core.step(self.core, ev)
                except Exception:  # noqa: BLE001 - the active skipped it too (not recorded)
                    pass
            self._record_seq = rec.seq
            self.records.append(ev)
            self.record_bytes.append(encode(rec))

    def _catch_up(self) -> None:
        for payload in busmod.query(self.session, self.ks.supervisor("core"), timeout=5.0, every=True):
            msg, reason = decode("core", payload)
            if msg is None:
                self.drops.drop(reason)
                continue
            if self._own_history and msg.epoch > self.epoch:
                self._forget_own_history(msg.epoch)  # the next active's history replaces ours from its first record
            self.max_epoch = max(self.max_epoch, msg.epoch)
            if msg.seq > self._record_seq:
                self._follow.setdefault(msg.seq, msg)
        self._apply_followed()

    def standby_elsewhere(self, window: float = 1.5, timeout: float = 1.0) -> str:
        """Who another standby is ("pid N", or its token when no role reply names it) if its token is
        alive, else "" (asked before this one declares its own token).  Two standbys would share
        ``supervisor/standby``, and the active could not tell one's drop (a partition,
        :meth:`_check_quorum`) while the other's token stays.  Just after the session opened, an
        answer can miss a token held behind another router of the mesh (measured: the active's
        token came and the standby's did not), so the tokens are asked for over ``window``
        seconds and any answer naming a standby counts."""
        deadline = time.monotonic() + window
        while True:
            keys = {str(r.ok.key_expr) for r in self.session.liveliness().get(self.ks.supervisor_standby, timeout=timeout)
                    if r.ok is not None}
            if keys or time.monotonic() > deadline:
                break
            time.sleep(0.2)
        if not keys:
            return ""
        pids = []
        for payload in busmod.query(self.session, self.ks.supervisor("role"), timeout=timeout, every=True):
            msg, _ = decode("role", payload)
            if msg is not None and msg.role == "standby" and msg.pid != os.getpid():
                pids.append(msg.pid)
        return f"pid {', '.join(map(str, sorted(pids)))}" if pids else f"token {self.ks.supervisor_standby}"

    def follow(self, stop: threading.Event) -> bool:
        """The standby's loop: follow the active supervisor; True once this one has taken over."""
        period = 1.0 / self.config.rate
        said: str | None = None
        hold_until = 0.0
        self._catch_up()
        if self.session is not None and self._standby_token is None:
            # declared once this one holds the history, so it says "a standby that can take over":
            # the active watches it (its drop, a partition, makes it count its robots), and
            # ``start --standby`` waits for it before the agents start
            self._standby_token = self._standby_scope.enter_context(self.session.liveliness().declare_token(self.ks.supervisor_standby))
        self._heard = time.monotonic()
        next_catch_up = time.monotonic() + 1.0
        print(f"[supervisor] standby (pid {os.getpid()}): following epoch {self.max_epoch}, {self._record_seq} records",
              file=sys.stderr, flush=True)
        judged = time.monotonic()
        while not stop.is_set():
            while True:
                try:
                    kind, key, payload, t = self.inbox.get_nowait()
                except queue.Empty:
                    break
                if kind.startswith("sup_"):
                    self._supervisor_sample(kind, payload)
                elif kind == "command":
                    pass
                else:
                    self._heard_robot(kind, key, payload, t)
            now = time.monotonic()
            if now - judged - period > self.config.stall:
                # this standby did not run (frozen, starved): the active's statuses are still queued
                # in Zenoh's threads, so its silence is counted from now, not from before the stall
                self.stalls.append(now - judged - period)
                self._heard = max(self._heard, now)
            judged = now
            if self._follow and now >= next_catch_up:  # a gap in the sequence: ask for the history again
                next_catch_up = now + 1.0
                self._catch_up()
            if self._own_history:
                # stepped down for want of a quorum: the token that went is our own, and the standby
                # on the other side takes over first (twice the patience), so one epoch has one active
                lost = now - self._heard > 2.0 * self.config.takeover_timeout
            else:
                lost = self._active_gone or now - self._heard > self.config.takeover_timeout
            if lost and self.core is not None and self.core.phase in core.TERMINAL_PHASES:
                return False  # the mission ended: nothing to take over
            blocked = self._takeover_blocked() if lost and self.core is not None else None
            if blocked is not None:
                # a partition: once it heals, the robots' tokens may come back before the active is
                # heard again (its status comes at 2 Hz): give it takeover_timeout to be heard
                hold_until = now + self.config.takeover_timeout
            if lost and self.core is not None and blocked is None and now >= hold_until:
                self.take_over("liveliness token dropped" if self._active_gone and not self._own_history else
                               f"nothing heard for {now - self._heard:.2f} s")
                return True
            if blocked != said:
                if blocked is not None:
                    print(f"[supervisor] standby: the active is out of reach, not taking over: {blocked}", file=sys.stderr, flush=True)
                said = blocked
            stop.wait(period)
        return False

    def _takeover_blocked(self) -> str | None:
        """Why this standby must not take over although the active is out of reach, or None.

        A partition, not a crash: with its own router link down it reaches nobody; and the active
        may well be alive on the other side unless this side holds a strict majority of the robots
        in the plan (their liveliness tokens).  The robots are the witnesses; so at most one side of
        a partition has an active supervisor (the active's own side keeps it)."""
        if not self._link_up():
            return "its own router link is down"
        members = [r.name for r in self.core.members()]
        seen = [n for n in members if self._tokens.get(n, False)]
        if members and 2 * len(seen) <= len(members):
            return f"it reaches {len(seen)} of the {len(members)} robots in the plan"
        return None

    def rejoin_as_standby(self) -> None:
        """Deposed by a higher epoch: follow the new active one from its history (never publish).
        Stepped down for want of a quorum: keep this state, to take over again if no other
        supervisor does (it has no majority either, or its router went), until a higher epoch is heard."""
        self.role = "standby"
        self._job = None
        self._heard_robots, self._active_gone = [], False
        if not self._own_history:
            self._forget_own_history()

    def _forget_own_history(self, epoch: int | None = None) -> None:
        """Follow the active supervisor's history from its first record (drop this replica);
        ``epoch``: the higher epoch heard that replaces a history of our own."""
        if epoch is not None:
            print(f"[supervisor] standby: epoch {epoch} is active; following its history from the first record",
                  file=sys.stderr, flush=True)
        self._own_history = False
        self.core = None
        self._record_seq = 0
        self.records, self.record_bytes, self._follow = [], [], {}
        self._heard_robots, self._active_gone, self._ended_at = [], False, None
        self._t0_est = float("inf")
        self._tokens = {}
        for reply in self.session.liveliness().get(self.ks.robots("alive"), timeout=1.0):
            if reply.ok is not None:
                parsed = self.ks.parse(str(reply.ok.key_expr))
                if parsed is not None:
                    self._tokens[parsed[1]] = True

    def _note_token(self, kind: str, key: str) -> None:
        """Which robots' liveliness tokens this supervisor sees (the witnesses of a partition, both roles)."""
        parsed = self.ks.parse(key)
        if parsed is not None and parsed[0] == "robot":
            self._tokens[parsed[1]] = kind == "alive"

    def _heard_robot(self, kind: str, key: str, payload: bytes, t: float) -> None:
        """Robot samples heard while standing by: tokens always, the rest since the last record."""
        parsed = self.ks.parse(key)
        if parsed is None or parsed[0] != "robot":
            return
        if kind in ("alive", "gone"):
            self._note_token(kind, key)
        elif kind == "pose":
            msg, _ = decode("pose", payload)
            if msg is not None:
                self.poses[msg.robot] = (msg.x, msg.y, msg.remaining, msg.state)
            return
        self._heard_robots.append((kind, key, payload, t))  # kept until the active's next record

    def take_over(self, why: str) -> None:
        """Become the active supervisor under the next epoch (see the module docstring)."""
        old = self.max_epoch
        self.epoch = self.max_epoch = old + 1
        self.role = "active"
        if self._t0_est != float("inf"):
            self.t0 = self._t0_est
        c = self.core
        self._serve_graph(c.mission, c.graph, c.digest)
        self._standby_scope.close()
        self._standby_token, self._own_history = None, False  # the active's history is the mission's now
        self._declare_token()
        for o in c.orders.values():
            self._publish_assignment(o)
        self._put("control", Control(seq=c.control_seq, paused=c.paused, epoch=self.epoch))
        self._put("events", MissionEvent(kind="takeover", detail=f"epoch {self.epoch} (pid {os.getpid()}) after epoch {old}: {why}",
                                         plan_seq=c.plan_seq))
        print(f"[supervisor] takeover: epoch {self.epoch} after epoch {old} ({why})", file=sys.stderr, flush=True)
        # what the robots did while no supervisor was active
        for name, r in list(c.robots.items()):
            alive = self._tokens.get(name, False)
            if r.token and not alive:
                self.apply(core.Gone(t=self.now(), robot=name))
            elif alive and not r.token:
                self.apply(core.Joined(t=self.now(), robot=name))
        for kind, key, payload, t in self._heard_robots:
            if kind in ("heartbeat", "progress", "tour", "cut"):
                ev = self.sample_event(kind, key, payload, t - self.t0)
                if ev is not None:
                    self.apply(ev)
        self._heard_robots = []
        self._next_status = 0.0

    # -------------------------------------------------------------- commands
    def _command(self, query, cmd, t: float) -> None:
        reply = self.handle_command(cmd, t)
        with query:
            query.reply(self.ks.command, encode(reply))
        self._put("commands", CommandRecord(command=cmd, reply=msgspec.structs.replace(reply, status=None)))

    def handle_command(self, cmd, t: float | None = None) -> Reply:
        """Answer one operator command (Status from the state, the others through the core)."""
        t = self.now() if t is None else t
        name = type(cmd).__name__
        if isinstance(cmd, Status):
            return self.status_reply()
        make = _COMMAND_EVENTS.get(type(cmd))
        if make is None:
            return Reply(ok=False, command=name, message="unknown command", status=self.status(), epoch=self.epoch)
        actions = self.apply(make(cmd, t))
        rep = next((a for a in actions if isinstance(a, core.CommandReply)), None)
        ok, message = (rep.ok, rep.message) if rep is not None else (False, "no reply from the mission core")
        self.last_reply = Reply(ok=ok, command=name, message=message, status=self.status(), epoch=self.epoch)
        return self.last_reply

    # ---------------------------------------------------------------- status
    def status_reply(self) -> Reply:
        c = self.core
        if c is None:
            return Reply(ok=False, command="Status", message="planning: no mission state yet", epoch=self.epoch)
        return Reply(ok=True, command="Status", status=self.status(c), epoch=self.epoch,
                     message=f"{c.phase}: {len(c.inspected & c.required)}/{len(c.required)} required edges inspected")

    def status(self, c: core.CoreState | None = None) -> MissionStatus:
        c = self.core if c is None else c
        req = c.required
        done = c.inspected & req
        now = self.now()
        robots = []
        poses = dict(self.poses)  # status may be read from a Zenoh thread while the loop writes poses
        for r in sorted(c.robots.values(), key=lambda x: busmod.robot_order(x.name)):
            x, y, remaining, pstate = poses.get(r.name, (r.x, r.y, 0.0, r.state))
            state = pstate if r.status is core.Member.ACTIVE else r.status.value
            edge = r.on_leg[0] if r.on_leg else -1
            robots.append(
                RobotStatus(robot=r.name, state=state, alive=r.fresh(now, core.heartbeat_timeout(c, r), c.grace_from), plan_seq=r.hb_plan_seq,
                            edge=edge, remaining=remaining, assigned=len(set(r.group) - c.inspected) if r.status is core.Member.ACTIVE else 0,
                            done=len(r.edges_done), x=x, y=y, dropped=r.dropped)
            )
        return MissionStatus(
            mission=c.mission.name, phase=c.phase, plan_seq=c.plan_seq, required=len(req), inspected=len(done),  # type: ignore[arg-type]
            coverage=(len(done) / len(req)) if req else 1.0, robots=robots, dropped=self.drops.as_dict() | _detection_counts(c),
            uninspected_objects=c.uninspected_objects(), ignored=list(c.ignored), elapsed=time.monotonic() - self.t0,
            graph_digest=c.digest, message=c.message, epoch=self.epoch,
        )


def _detection_counts(c: core.CoreState) -> dict[str, int]:
    """Robot detections not added (``planner.mission_core``), shown with the dropped messages."""
    _added, dup, refused = c.detections
    return {k: v for k, v in (("detection_duplicate", dup), ("detection_refused", refused)) if v}


def main(config: SupervisorConfig, stop: threading.Event | None = None) -> int:
    """Run a mission to its end: 0 when finished, 1 when aborted or failed."""
    sup = Supervisor(config)
    sup.load()
    stop = stop or threading.Event()
    with contextlib.closing(sup):
        sup.open()
        if config.standby:
            other = sup.standby_elsewhere()
            if other:
                print(f"error: supervisor --standby: mission {sup.mission.name} already has a standby ({other}); a mission "
                      "runs one standby (the active's quorum watch knows it by its one token)", file=sys.stderr, flush=True)
                return 2
            if not sup.follow(stop):
                return 0
        elif config.resume:
            sup.resume_state()
        elif not config.plan_on_join:
            sup.initial_plan()
        while True:
            rc = sup.run(stop)
            if rc != 3 or not (config.rejoin and config.connect) or stop.is_set():
                return rc
            # stepped down (a higher epoch is active): a standby again, not an exit
            sup.rejoin_as_standby()
            print(f"[supervisor] standby again (pid {os.getpid()}) after epoch {sup.epoch}", file=sys.stderr, flush=True)
            if not sup.follow(stop):
                return 0
