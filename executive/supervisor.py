"""The mission supervisor (Williams & Burdick ICRA 2006, Sections IV-A.1 and V).

It runs the embedded Zenoh router, builds the inspection graph, partitions the
required edges (IV-A.1, centralized) and publishes one Assignment per robot;
each agent routes its own group.  It keeps the inspection state from progress
reports, detects lost robots (liveliness token dropped, or no heartbeat within
the timeout), revises the plan (Section V, ``planner.revision.revise``) and
publishes assignments with a higher ``plan_seq``; it answers operator commands
and ends the mission when every required edge is inspected and every robot
still alive is home.

State is owned by the main loop thread; Zenoh callbacks only enqueue.
"""

from __future__ import annotations

import math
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
    AgentState,
    Assignment,
    CommandRecord,
    Control,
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
    decode,
    encode,
    graph_digest,
)

__all__ = ["SupervisorConfig", "Supervisor", "main"]

_TERMINAL = ("finished", "aborted", "failed")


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
    join_timeout: float = 30.0
    """An initial robot that never shows up within this time is lost."""
    resume_wait: float = 3.0
    linger: float = 1.0
    """Seconds the final status keeps being published before exit."""
    proximity: float | None = None
    """Proximity radius suggested to agents (default 0.5 * r_min)."""
    status_hz: float = 2.0
    rate: float = 100.0


class _Robot:
    """What the supervisor knows about one robot."""

    def __init__(self, name: str, now: float) -> None:
        self.name = name
        self.status = "pending"  # pending | active | lost | removed | stood_down
        self.token = False
        self.last_hb = now
        self.seen = False
        self.created = now
        self.state = "starting"
        self.hb_plan_seq = -1
        self.assigned_seq = -1
        self.tour = None  # planner.tour.Tour of the current plan
        self.group: tuple[int, ...] = ()
        self.next_step = 0
        self.on_leg: tuple[int, int, int, int, int] | None = None  # (edge, from, to, plan_seq, tour_index)
        self.vertex = -1
        self.x = 0.0
        self.y = 0.0
        self.remaining = 0.0
        self.edges_done: set[int] = set()
        self.last_republish = 0.0
        self.dropped = 0


class Supervisor:
    def __init__(self, config: SupervisorConfig) -> None:
        self.config = config
        self.drops = DropCounter()
        self.inbox: queue.SimpleQueue = queue.SimpleQueue()
        self.robots: dict[str, _Robot] = {}
        self.plan_seq = 0
        self.plan = None  # planner.revision.CurrentPlan
        self.assignments: dict[str, bytes] = {}
        self.inspected: set[int] = set()
        self.ignored: list[str] = []
        self.phase = "running"
        self.message = ""
        self.control_seq = 0
        self.paused = False
        self.session = None
        self.t0 = time.monotonic()
        self._pubs: dict[str, Any] = {}
        self._decls: list[Any] = []
        self._pending_lost: set[str] = set()
        self._pending_join: list[str] = []
        self._ended_at: float | None = None
        self._next_status = 0.0
        self._spawned = 0
        self.revision_ms: list[float] = []
        self.graph_seq = 0
        """plan_seq from which the current graph holds (add-object): older edge ids mean another graph."""

    # ------------------------------------------------------------------ setup
    def load(self) -> None:
        from planner.graph import build_graph
        from planner.mission import load

        self.mission = load(self.config.mission)
        self.ks = busmod.KeySpace(self.mission.name)
        self._set_graph(build_graph(self.mission))
        self.required = frozenset(self.net.required)
        self.k = self.config.robots or self.mission.team.robots

    def _set_graph(self, graph) -> None:
        from planner.network import network_from_graph, shortest_paths

        self.graph = graph
        self.net = network_from_graph(graph)
        self.sp = shortest_paths(self.net)
        self.digest = graph_digest(graph)
        prox = self.config.proximity if self.config.proximity is not None else 0.5 * self.mission.sensor.r_min
        self.graph_bytes = encode(
            GraphMessage(mission=self.mission.name, digest=self.digest, speed=self.mission.team.speed, graph=graph, proximity=prox,
                         objects=list(self.mission.objects))
        )

    def open(self) -> None:
        import zenoh

        zconf = busmod.make_config(mode="router", endpoints=self.config.listen, config_file=self.config.zenoh_config)
        self.session = s = zenoh.open(zconf)
        ks = self.ks
        for name in ("events", "commands", "control"):
            self._pubs[name] = busmod.reliable_publisher(s, ks.supervisor(name))
        self._pubs["status"] = busmod.lossy_publisher(s, ks.status)
        self._decls.append(s.declare_queryable(ks.graph, self._on_graph_query))
        self._decls.append(s.declare_queryable(f"{ks.root}/assign/*", self._on_assign_query))
        self._decls.append(s.declare_queryable(ks.command, self._on_command_query))
        for ch in ("heartbeat", "pose", "progress", "tour"):
            self._decls.append(s.declare_subscriber(ks.robots(ch), self._sample_cb(ch)))
        self._decls.append(s.liveliness().declare_subscriber(ks.robots("alive"), self._on_liveliness, history=True))
        self._token = s.liveliness().declare_token(ks.supervisor_alive)

    # ------------------------------------------------------------- callbacks
    def _sample_cb(self, channel: str):
        def cb(sample) -> None:
            self.inbox.put((channel, str(sample.key_expr), sample.payload.to_bytes(), time.monotonic()))

        return cb

    def _on_liveliness(self, sample) -> None:
        import zenoh

        kind = "alive" if sample.kind == zenoh.SampleKind.PUT else "gone"
        self.inbox.put((kind, str(sample.key_expr), b"", time.monotonic()))

    def _on_graph_query(self, query) -> None:
        with query:
            query.reply(self.ks.graph, self.graph_bytes)

    def _on_assign_query(self, query) -> None:
        with query:
            key = str(query.key_expr)
            parsed = self.ks.parse(key)
            if parsed is None or parsed[0] != "assign":
                return
            payload = self.assignments.get(parsed[1])
            if payload is not None:
                query.reply(self.ks.assign(parsed[1]), payload)

    def _on_command_query(self, query) -> None:
        payload = query.payload.to_bytes() if query.payload is not None else b""
        cmd, reason = decode("command", payload)
        if cmd is None:
            self.inbox.put(("badcmd", reason, b"", time.monotonic()))
            with query:
                query.reply(self.ks.command, encode(Reply(ok=False, command="?", message=f"bad command ({reason})")))
            return
        self.inbox.put(("command", query, cmd, time.monotonic()))

    # --------------------------------------------------------------- helpers
    def event(self, kind: str, robot: str = "", detail: str = "", robots: list[str] | None = None) -> None:
        busmod.put(self._pubs["events"], MissionEvent(kind=kind, robot=robot, detail=detail, plan_seq=self.plan_seq, robots=robots or []))
        print(f"[supervisor] {kind} {robot} {detail}".rstrip(), file=sys.stderr, flush=True)

    def _publish_assignment(self, a: Assignment) -> None:
        a = msgspec.structs.replace(a, ignored=list(self.ignored))
        data = encode(a)
        self.assignments[a.robot] = data
        pub = self._pubs.get("assign/" + a.robot)
        if pub is None:
            pub = self._pubs["assign/" + a.robot] = busmod.reliable_publisher(self.session, self.ks.assign(a.robot))
        pub.put(data)

    def _stand_down(self, r: _Robot, reason: str) -> None:
        a = Assignment(
            plan_seq=self.plan_seq, robot=r.name, edges=[], start_vertex=max(r.vertex, 0), end_vertex=self.graph.depot,
            graph_digest=self.digest, active=False, reason=reason,
        )
        r.assigned_seq = self.plan_seq
        self._publish_assignment(a)

    def _robot_plan_input(self, r: _Robot):
        """(Tour, Progress) of robot ``r`` for the revision, finishing leg prepended."""
        from planner.revision import Progress
        from planner.tour import Step, Tour

        tour = r.tour
        if r.on_leg is not None:
            edge, fr, to, seq, idx = r.on_leg
            if seq == r.assigned_seq and 0 <= idx < len(tour.steps) and tour.steps[idx].edge == edge:
                return tour, Progress(idx, 0.5)
            if 0 <= edge < len(self.net.edges):
                # finishing an edge of an older plan before the current tour starts
                steps = tuple(s for s in tour.steps[r.next_step :])
                lead = Step(edge, fr, to)
                start_ok = not steps or steps[0].start == to
                if start_ok:
                    length = self.net.edges[edge].cost + sum(self.net.edges[s.edge].cost for s in steps)
                    return Tour(fr, tour.end, (lead,) + steps, length), Progress(0, 0.5)
        return tour, Progress(min(r.next_step, len(tour.steps)), 0.0)

    def revise(self, *, lost: set[str] = frozenset(), added: tuple[str, ...] = (), dropped: frozenset[int] = frozenset(), reason: str = "") -> bool:
        """Run Section V's revision and publish plan_seq+1; False if every robot is lost."""
        from planner.revision import Changes, CurrentPlan, MissionState, RobotPlan, Revision, revise

        t0 = time.perf_counter()
        members = [r for r in self.robots.values() if r.status in ("active", "pending") and r.tour is not None]
        robots, progress = [], {}
        for r in members:
            tour, prog = self._robot_plan_input(r)
            robots.append(RobotPlan(r.name, tour, r.group))
            progress[r.name] = prog
        plan = CurrentPlan(tuple(robots), self.required)
        state = MissionState(progress, frozenset(self.inspected & self.required))
        changes = Changes(lost=frozenset(lost) & {r.name for r in members}, added=tuple(added), dropped=frozenset(dropped))
        try:
            result = revise(self.net, self.sp, plan, state, changes, method=self.config.method)
        except Exception as exc:  # inconsistent reports must not stop the mission: replan from the vertices
            print(f"[supervisor] revision from the tours failed ({exc!r}); replanning from the robots' vertices", file=sys.stderr, flush=True)
            from planner.revision import Progress
            from planner.tour import Tour

            robots = []
            for r in members:
                v = r.on_leg[2] if r.on_leg is not None else (r.vertex if r.vertex >= 0 else self.graph.depot)
                robots.append(RobotPlan(r.name, Tour(v, v, (), 0.0), None))
            plan = CurrentPlan(tuple(robots), self.required)
            state = MissionState({r.robot: Progress(0, 0.0) for r in robots}, state.inspected)
            result = revise(self.net, self.sp, plan, state, changes, method=self.config.method)
        self.plan_seq += 1
        if not isinstance(result, Revision):
            self.required = result.required
            for name in lost:
                self.robots[name].status = "lost" if self.robots[name].status != "removed" else "removed"
            self._fail(f"no robot left ({reason})")
            return False
        self.required = result.required
        self.plan = result.plan
        for name in lost:
            r = self.robots[name]
            if r.status not in ("removed",):
                r.status = "lost"
            self._stand_down(r, "lost" if r.status == "lost" else "removed")
        for rr in result.robots:
            r = self.robots[rr.robot]
            if r.status == "pending" and rr.added:
                r.status = "active" if r.seen else "pending"
            r.tour = rr.tour
            r.group = tuple(rr.group)
            r.next_step = 0
            r.assigned_seq = self.plan_seq
            self._publish_assignment(
                Assignment(
                    plan_seq=self.plan_seq, robot=r.name, edges=list(rr.group), start_vertex=rr.start,
                    end_vertex=self.graph.depot, graph_digest=self.digest, reason=reason,
                )
            )
        self.revision_ms.append((time.perf_counter() - t0) * 1000.0)
        self.event("replanned", detail=f"{reason}; plan_seq {self.plan_seq}; {len(result.remaining)} edges left", robots=[r.robot for r in result.robots])
        return True

    def _fail(self, why: str) -> None:
        self.phase = "failed"
        self.message = why
        self.event("failed", detail=f"{why}; uninspected objects: {', '.join(self.uninspected_objects()) or 'none'}")

    def uninspected_objects(self) -> list[str]:
        objs: set[str] = set()
        for e in self.required - self.inspected:
            objs.update(self.graph.edges[e].objects)
        return sorted(objs - set(self.ignored))

    # ----------------------------------------------------------------- start
    def initial_plan(self) -> None:
        from planner.krpp import solve
        from planner.revision import initial_plan

        t0 = time.perf_counter()
        plan = solve(self.net, self.sp, self.k, method=self.config.method)
        names = [f"r{i + 1}" for i in range(self.k)]
        self.plan = initial_plan(names, plan.tours, plan.groups)
        self.plan_seq = 1
        now = time.monotonic()
        for name, tour, group in zip(names, plan.tours, plan.groups):
            r = self.robots.setdefault(name, _Robot(name, now))
            r.tour, r.group, r.assigned_seq, r.vertex = tour, tuple(group), 1, self.graph.depot
            d = self.graph.vertices[self.graph.depot]
            r.x, r.y = d.x, d.y
            self._publish_assignment(
                Assignment(plan_seq=1, robot=name, edges=list(group), start_vertex=self.graph.depot, end_vertex=self.graph.depot,
                           graph_digest=self.digest, reason="initial")
            )
        self.revision_ms.append((time.perf_counter() - t0) * 1000.0)
        self.event("planned", detail=f"{self.k} robots, {len(self.required)} required edges, max tour {plan.max_length:.1f}", robots=names)

    def resume_state(self) -> None:
        """Rebuild the mission state from the agents (``--resume``) and revise."""
        from planner.tour import Step, Tour

        deadline = time.monotonic() + self.config.resume_wait
        states: dict[str, AgentState] = {}
        while time.monotonic() < deadline:
            for payload in busmod.query(self.session, self.ks.robots("state"), timeout=1.0):
                msg, reason = decode("state", payload)
                if msg is None:
                    self.drops.drop(reason)
                    continue
                states[msg.robot] = msg
            if states and time.monotonic() > deadline - self.config.resume_wait / 2:
                break
            time.sleep(0.1)
        self._recover_changes(states)
        now = time.monotonic()
        for st in states.values():
            r = self.robots.setdefault(st.robot, _Robot(st.robot, now))
            r.seen, r.token, r.last_hb, r.state = True, True, now, st.state
            r.x, r.y, r.edges_done = st.x, st.y, set(st.edges_done)
            self.inspected |= {e for e in st.edges_done if 0 <= e < len(self.net.edges)}
            if st.graph_digest == self.digest:
                self.inspected |= {e for e in st.inspected if 0 <= e < len(self.net.edges)}
            self.plan_seq = max(self.plan_seq, st.plan_seq)
            r.assigned_seq = st.plan_seq
            r.vertex = st.to_vertex
            if st.graph_digest != self.digest:
                r.status = "stood_down"
                continue
            steps = tuple(Step(e, a, b) for e, a, b in st.steps if 0 <= e < len(self.net.edges))
            start = steps[0].start if steps else st.to_vertex
            end = st.end_vertex if st.end_vertex >= 0 else self.graph.depot
            if not steps:
                end = start
            r.tour = Tour(start, end, steps, sum(self.net.edges[s.edge].cost for s in steps))
            r.group = tuple(st.assigned)
            r.next_step = 0
            r.on_leg = (steps[0].edge, steps[0].start, steps[0].end, st.plan_seq, 0) if (st.on_edge and steps) else None
            r.status = "active" if st.active else "stood_down"
        self.k = len(self.robots)
        self.event("resumed", detail=f"{len(states)} agents, plan_seq {self.plan_seq}, {len(self.inspected & self.required)}/{len(self.required)} edges inspected", robots=sorted(states))
        if not any(r.status == "active" for r in self.robots.values()):
            if self.required <= self.inspected:
                self.phase = "finished"
            else:
                self._fail("no active robot found on resume")
            return
        self.revise(reason="resume")

    def _recover_changes(self, states: dict[str, AgentState]) -> None:
        """``--resume``: objects added and ignored by the operator, as the agent holding the newest plan knows them."""
        if not states:
            return
        best = max(states.values(), key=lambda st: (st.plan_seq, st.robot))
        if best.graph_digest != self.digest and best.objects:
            from planner.graph import build_graph

            mission = msgspec.structs.replace(self.mission, objects=list(best.objects))
            try:
                graph = build_graph(mission)
            except Exception as exc:  # noqa: BLE001 - a bad report must not stop the resume
                graph = None
                print(f"[supervisor] resume: cannot rebuild the graph the agents hold ({exc!r})", file=sys.stderr, flush=True)
            if graph is not None and graph_digest(graph) == best.graph_digest:
                self.mission = mission
                self._set_graph(graph)
                self.graph_seq = min(st.plan_seq for st in states.values() if st.graph_digest == best.graph_digest)
            elif graph is not None:
                print("[supervisor] resume: the agents' objects do not rebuild their graph (digest differs); keeping the mission file's",
                      file=sys.stderr, flush=True)
        known = {o.id for o in self.mission.objects}
        self.ignored = [i for i in best.ignored if i in known]
        ign = set(self.ignored)
        self.required = frozenset(e.id for e in self.graph.edges if e.required and not (e.objects and set(e.objects) <= ign))

    # ------------------------------------------------------------------ loop
    def run(self, stop: threading.Event) -> int:
        period = 1.0 / self.config.rate
        while not stop.is_set():
            now = time.monotonic()
            self._drain(now)
            self._check_losses(now)
            try:
                self._flush_changes()
            except Exception as exc:
                self.drops.drop("error")
                print(f"[supervisor] error while revising: {exc!r}", file=sys.stderr, flush=True)
            if self.phase not in _TERMINAL:
                self._check_end()
            if now >= self._next_status:
                self._next_status = now + 1.0 / self.config.status_hz
                busmod.put(self._pubs["status"], self.status())
            if self.phase in _TERMINAL:
                if self._ended_at is None:
                    self._ended_at = now
                    self._next_status = now
                elif now - self._ended_at > self.config.linger:
                    busmod.put(self._pubs["status"], self.status())
                    break
            stop.wait(period)
        return 0 if self.phase == "finished" else 1

    def _drain(self, now: float) -> None:
        while True:
            try:
                kind, key, payload, t = self.inbox.get_nowait()
            except queue.Empty:
                return
            try:
                self._dispatch(kind, key, payload, t)
            except Exception as exc:  # never let one message kill the mission
                self.drops.drop("error")
                print(f"[supervisor] error handling {kind}: {exc!r}", file=sys.stderr, flush=True)

    def _dispatch(self, kind: str, key, payload, t: float) -> None:
        if kind == "command":
            self._command(key, payload)
            return
        if kind == "badcmd":
            self.drops.drop(key)
            return
        parsed = self.ks.parse(key)
        if parsed is None:
            self.drops.drop("wrong_key")
            return
        name = parsed[1]
        if kind in ("alive", "gone"):
            self._liveliness(name, kind == "alive", t)
            return
        msg, reason = decode(kind, payload)
        if msg is None:
            self.drops.drop(reason)
            return
        if msg.robot != name:
            self.drops.drop("wrong_key")
            return
        r = self.robots.get(name)
        if r is None:
            self.drops.drop("unknown_robot")
            return
        if kind == "heartbeat":
            r.last_hb = t
            r.seen = True
            r.state = msg.state
            r.hb_plan_seq = msg.plan_seq
            r.dropped = msg.dropped
            if r.status == "joining" and r.token and self.phase in ("running", "paused"):
                r.status = "pending"
                self._pending_join.append(name)
            elif r.status == "pending" and r.token:
                r.status = "active"
                self.event("joined", robot=name)
            if r.status in ("lost", "removed", "stood_down") and msg.plan_seq < r.assigned_seq and t - r.last_republish > 1.0:
                # a frozen robot came back: tell it again to stand down
                r.last_republish = t
                payload = self.assignments.get(name)
                if payload is not None:
                    self._pubs["assign/" + name].put(payload)
            return
        if kind == "pose":
            r.x, r.y, r.remaining = msg.x, msg.y, msg.remaining
            r.state = msg.state
            return
        if kind == "tour":
            if msg.plan_seq != r.assigned_seq:
                self.drops.drop("stale_plan_seq")
                return
            if r.status == "active":
                self._adopt_tour(r, msg)
            return
        if kind == "progress":
            if msg.plan_seq < self.graph_seq:
                self.drops.drop("stale_plan_seq")  # edge ids of the graph before add-object
                return
            new = {e for e in msg.edges_done if 0 <= e < len(self.net.edges) and self.net.edges[e].required}
            r.edges_done |= new
            self.inspected |= new
            r.x, r.y = msg.x, msg.y
            if msg.plan_seq < r.assigned_seq:
                self.drops.drop("stale_plan_seq")
                return
            if msg.event == "start":
                r.on_leg = (msg.edge, msg.from_vertex, msg.to_vertex, msg.plan_seq, msg.tour_index)
            else:
                r.on_leg = None
                r.vertex = msg.to_vertex
                if msg.tour_index >= 0:
                    r.next_step = msg.tour_index + 1
            return

    def _adopt_tour(self, r: _Robot, msg) -> None:
        from planner.tour import Step, Tour

        vs = msg.vertices
        if len(vs) != len(msg.edges) + 1:
            self.drops.drop("wrong_type")
            return
        steps = []
        for i, e in enumerate(msg.edges):
            if not 0 <= e < len(self.net.edges):
                self.drops.drop("wrong_type")
                return
            steps.append(Step(e, vs[i], vs[i + 1]))
        r.tour = Tour(msg.start, msg.end, tuple(steps), msg.length)
        r.next_step = 0

    def _liveliness(self, name: str, alive: bool, t: float) -> None:
        r = self.robots.get(name)
        if alive:
            if r is None:
                if self.phase in _TERMINAL or self.phase == "aborting":
                    self.drops.drop("unknown_robot")
                    return
                # a new robot becomes a member once it also heartbeats (a bare token is not an agent)
                r = self.robots[name] = _Robot(name, t)
                r.token, r.status = True, "joining"
                return
            # a member counts as joined at its first heartbeat (its setup may take a while)
            r.token = True
        else:
            if r is None:
                return
            r.token = False
            if self.phase in _TERMINAL:
                # the mission is over: agents exit on the final status, that is no loss
                self.event("left", robot=name, detail=f"mission {self.phase}")
                return
            if r.status == "active" and self._done_and_home(r):
                # home with nothing left: it leaves the team, there is nothing to replan
                r.status = "left"
                self.event("left", robot=name, detail="home with nothing left")
                return
            if r.status in ("active", "pending") and name not in self._pending_lost:
                self._pending_lost.add(name)
                self.event("lost", robot=name, detail="liveliness token dropped")

    def _done_and_home(self, r: _Robot) -> bool:
        """True when ``r`` holds the current plan, is home and none of its required edges is left."""
        return (r.state == "home" and r.hb_plan_seq >= r.assigned_seq and r.assigned_seq == self.plan_seq
                and not (set(r.group) & (self.required - self.inspected)))

    def _check_losses(self, now: float) -> None:
        if self.phase in _TERMINAL:
            return
        to = self.config.heartbeat_timeout
        for r in self.robots.values():
            if r.status == "active" and r.name not in self._pending_lost and now - r.last_hb > to:
                self._pending_lost.add(r.name)
                self.event("lost", robot=r.name, detail=f"no heartbeat for {now - r.last_hb:.2f} s")
            elif r.status == "pending" and not r.seen and now - r.created > self.config.join_timeout:
                self._pending_lost.add(r.name)
                self.event("lost", robot=r.name, detail="never joined")

    def _flush_changes(self) -> None:
        if self.phase in _TERMINAL:
            self._pending_lost.clear()
            self._pending_join.clear()
            return
        if not self._pending_lost and not self._pending_join:
            return
        lost = set(self._pending_lost)
        joins = [n for n in self._pending_join if n not in lost]
        self._pending_lost.clear()
        self._pending_join.clear()
        for n in joins:
            self.event("joined", robot=n, detail="new member")
        if self.phase == "aborting":
            for n in lost:
                self.robots[n].status = "lost"
            return
        ok = self.revise(lost=lost, added=tuple(joins), reason=("lost " + ", ".join(sorted(lost)) if lost else "") + ("; " if lost and joins else "") + ("joined " + ", ".join(joins) if joins else ""))
        if ok:
            for n in joins:
                self.robots[n].status = "active"

    def _fresh(self, r: _Robot) -> bool:
        return r.token and time.monotonic() - r.last_hb <= self.config.heartbeat_timeout

    def _check_end(self) -> None:
        if self.phase not in ("running", "aborting", "paused"):
            return
        alive = [r for r in self.robots.values() if self._fresh(r)]
        home = all(r.state == "home" and r.hb_plan_seq >= r.assigned_seq for r in alive)
        members = [r for r in self.robots.values() if r.status == "active"]
        if self.phase == "aborting":
            if home:
                self.phase = "aborted"
                self.message = "aborted by the operator"
                self.event("aborted", detail=f"uninspected objects: {', '.join(self.uninspected_objects()) or 'none'}")
            return
        if self.phase == "running" and self.required <= self.inspected and home and (members or any(r.status == "left" for r in self.robots.values())):
            self.phase = "finished"
            self.message = "every required edge inspected, every robot home"
            self.event("finished", detail=f"{len(self.required)} required edges inspected")

    # -------------------------------------------------------------- commands
    def _command(self, query, cmd) -> None:
        try:
            reply = self.handle_command(cmd)
        except Exception as exc:
            reply = Reply(ok=False, command=type(cmd).__name__, message=f"error: {exc}")
        with query:
            query.reply(self.ks.command, encode(reply))
        busmod.put(self._pubs["commands"], CommandRecord(command=cmd, reply=msgspec.structs.replace(reply, status=None)))
        self.event("command", detail=f"{type(cmd).__name__}: {reply.message}")

    def handle_command(self, cmd) -> Reply:
        name = type(cmd).__name__
        ended = self.phase in _TERMINAL

        def reply(ok: bool, message: str) -> Reply:
            return Reply(ok=ok, command=name, message=message, status=self.status())

        match cmd:
            case Status():
                return reply(True, f"{self.phase}: {len(self.inspected & self.required)}/{len(self.required)} required edges inspected")
            case _ if ended:
                return reply(False, f"the mission is over ({self.phase})")
            case RobotRemove(robot=robot):
                r = self.robots.get(robot)
                if r is None or r.status not in ("active", "pending"):
                    members = ", ".join(sorted(n for n, x in self.robots.items() if x.status in ("active", "pending")))
                    return reply(False, f"robot {robot!r} is not in the plan (members: {members or 'none'})")
                r.status = "removed"
                ok = self._revise_now(lost={robot}, reason=f"removed {robot}", keep_status=True)
                return reply(ok, f"{robot} retasked home; plan_seq {self.plan_seq}")
            case RobotAdd(count=count):
                if count < 1 or count > 100:
                    return reply(False, f"count must be 1..100 (got {count})")
                names = []
                i = 1
                while len(names) < count:
                    n = f"r{i}"
                    if n not in self.robots:
                        names.append(n)
                    i += 1
                self.event("spawn", detail=f"{count} new agents requested", robots=names)
                return reply(True, f"accepting {', '.join(names)}; under `start` they are spawned, otherwise run `bcov-mission agent NAME --connect ...`")
            case Ignore(ids=ids):
                known = {o.id for o in self.mission.objects}
                bad = [i for i in ids if i not in known]
                if bad:
                    return reply(False, f"unknown object id(s): {', '.join(bad)}")
                fresh = [i for i in ids if i not in self.ignored]
                self.ignored.extend(fresh)
                ign = set(self.ignored)
                dropped = frozenset(
                    e.id for e in self.graph.edges if e.required and e.id in self.required and e.objects and set(e.objects) <= ign
                )
                ok = self._revise_now(dropped=dropped, reason=f"ignore {', '.join(ids)}")
                return reply(ok, f"ignoring {', '.join(ids)}: {len(dropped)} required edges dropped; plan_seq {self.plan_seq}")
            case AddObject(objects=objects):
                return reply(*self._add_objects(list(objects)))
            case Pause():
                self._control(True)
                return reply(True, "paused: robots hold position")
            case Resume():
                self._control(False)
                return reply(True, "resumed")
            case Abort():
                self.phase = "aborting"
                self.plan_seq += 1
                for r in self.robots.values():
                    if r.status in ("active", "pending"):
                        r.assigned_seq = self.plan_seq
                        self._publish_assignment(
                            Assignment(plan_seq=self.plan_seq, robot=r.name, edges=[], start_vertex=max(r.vertex, 0),
                                       end_vertex=self.graph.depot, graph_digest=self.digest, reason="abort")
                        )
                if self.paused:
                    self._control(False)
                self.phase = "aborting"
                return reply(True, f"aborting: every robot returns to the depot; plan_seq {self.plan_seq}")
            case Replan():
                ok = self._revise_now(reason="operator replan")
                return reply(ok, f"replanned; plan_seq {self.plan_seq}")
        return reply(False, "unknown command")

    def _revise_now(self, keep_status: bool = False, **kwargs) -> bool:
        # Changes already observed go into the same revision.
        lost = set(kwargs.pop("lost", set())) | self._pending_lost
        joins = tuple(self._pending_join)
        self._pending_lost.clear()
        self._pending_join.clear()
        ok = self.revise(lost=lost, added=joins, **kwargs)
        for n in joins:
            if ok:
                self.robots[n].status = "active"
        return ok

    def _control(self, paused: bool) -> None:
        self.paused = paused
        self.control_seq += 1
        busmod.put(self._pubs["control"], Control(seq=self.control_seq, paused=paused))
        if self.phase in ("running", "paused"):
            self.phase = "paused" if paused else "running"

    def _add_objects(self, objects: list) -> tuple[bool, str]:
        """Beyond the paper: rebuild the graph with new objects and revise from the robots' positions."""
        from planner.errors import PlannerError
        from planner.graph import build_graph
        from planner.mission import check_new_objects
        from planner.revision import CurrentPlan, MissionState, RobotPlan, Revision, nearest_free_vertex, remap_state, revise
        from planner.shapes import shapes_of
        from planner.tour import Tour

        try:
            check_new_objects(self.mission, objects, "add-object")
        except PlannerError as exc:
            return False, str(exc)
        old_graph = self.graph
        mission = msgspec.structs.replace(self.mission, objects=list(self.mission.objects) + objects)
        graph = build_graph(mission)
        # What has been driven: every inspected edge, plus the edges live robots are finishing.
        paths = [list(old_graph.edges[e].waypoints) for e in sorted(self.inspected)]
        ends: dict[str, tuple[float, float]] = {}
        new_shapes = shapes_of(objects)
        for r in self.robots.values():
            if r.status != "active":
                continue
            if r.on_leg is not None and 0 <= r.on_leg[0] < len(old_graph.edges):
                e = old_graph.edges[r.on_leg[0]]
                if _enters(list(e.waypoints), new_shapes):
                    # the agent turns back (or stops) rather than drive into the new object: the
                    # edge is not counted as driven; its own tour starts from where it ends up
                    v = old_graph.vertices[r.on_leg[1]]
                else:
                    paths.append(list(e.waypoints))
                    v = old_graph.vertices[r.on_leg[2]]
            else:
                v = old_graph.vertices[r.vertex if r.vertex >= 0 else old_graph.depot]
            ends[r.name] = (v.x, v.y)
        self.mission = mission
        self._set_graph(graph)
        live_objs = [o for o in mission.objects if o.id not in set(self.ignored)]
        inspected = set(remap_state(graph, live_objs, mission.sensor, paths))
        shapes = shapes_of(mission.objects)
        ign = set(self.ignored)
        self.required = frozenset(e.id for e in graph.edges if e.required and not (e.objects and set(e.objects) <= ign))
        self.inspected = inspected
        robots, progress = [], {}
        for name, pt in ends.items():
            v = nearest_free_vertex(graph, pt, shapes)
            if v is None:
                v = graph.depot
            r = self.robots[name]
            r.vertex, r.on_leg, r.next_step = v, None, 0
            r.tour = Tour(v, v, (), 0.0)
            robots.append(RobotPlan(name, r.tour, None))
            from planner.revision import Progress

            progress[name] = Progress(0, 0.0)
        self.plan_seq += 1
        self.graph_seq = self.plan_seq
        result = revise(self.net, self.sp, CurrentPlan(tuple(robots), self.required), MissionState(progress, frozenset(inspected & self.required)), method=self.config.method)
        if not isinstance(result, Revision):
            self._fail("no robot left")
            return False, "no robot left"
        self.plan = result.plan
        for rr in result.robots:
            r = self.robots[rr.robot]
            r.tour, r.group, r.assigned_seq = rr.tour, tuple(rr.group), self.plan_seq
            self._publish_assignment(
                Assignment(plan_seq=self.plan_seq, robot=r.name, edges=list(rr.group), start_vertex=rr.start,
                           end_vertex=graph.depot, graph_digest=self.digest, reason="add-object", inspected=sorted(inspected))
            )
        for r in self.robots.values():
            if r.status in ("lost", "removed", "stood_down"):
                r.status = "stood_down"
        ids = ", ".join(o.id for o in objects)
        self.event("replanned", detail=f"added {ids}; new graph {len(graph.vertices)} vertices; plan_seq {self.plan_seq}", robots=[rr.robot for rr in result.robots])
        return True, f"added {ids}: graph rebuilt ({len(graph.edges)} edges), {len(self.required - self.inspected)} required edges left; plan_seq {self.plan_seq}"

    # ---------------------------------------------------------------- status
    def status(self) -> MissionStatus:
        req = self.required
        done = self.inspected & req
        robots = []
        for r in sorted(self.robots.values(), key=lambda x: (len(x.name), x.name)):
            state = r.state if r.status == "active" else r.status
            edge = r.on_leg[0] if r.on_leg else -1
            robots.append(
                RobotStatus(robot=r.name, state=state, alive=self._fresh(r), plan_seq=r.hb_plan_seq, edge=edge,
                            remaining=r.remaining, assigned=len(set(r.group) - self.inspected) if r.status == "active" else 0,
                            done=len(r.edges_done), x=r.x, y=r.y, dropped=r.dropped)
            )
        return MissionStatus(
            mission=self.mission.name, phase=self.phase, plan_seq=self.plan_seq, required=len(req), inspected=len(done),
            coverage=(len(done) / len(req)) if req else 1.0, robots=robots, dropped=self.drops.as_dict(),
            uninspected_objects=self.uninspected_objects(), ignored=list(self.ignored), elapsed=time.monotonic() - self.t0,
            graph_digest=self.digest, message=self.message,
        )

    def close(self) -> None:
        for d in self._decls:
            try:
                d.undeclare()
            except Exception:
                pass
        if self.session is not None:
            try:
                self.session.close()
            except Exception:
                pass
            self.session = None


def _enters(points: list, shapes) -> bool:
    """True when the polyline meets the interior of one of ``shapes`` (touching a boundary is allowed)."""
    from shapely.geometry import LineString

    if len(points) < 2 or not shapes:
        return False
    line = LineString(points)
    return any(line.intersects(sh) and not line.touches(sh) for sh in shapes)


def main(config: SupervisorConfig, stop: threading.Event | None = None) -> int:
    """Run a mission to its end: 0 when finished, 1 when aborted or failed."""
    sup = Supervisor(config)
    sup.load()
    stop = stop or threading.Event()
    sup.open()
    try:
        if config.resume:
            sup.resume_state()
        else:
            sup.initial_plan()
        return sup.run(stop)
    finally:
        sup.close()
