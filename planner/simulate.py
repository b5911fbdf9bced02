"""Deterministic discrete-event mission simulator exercising plan revision
(Section V of Williams & Burdick, ICRA 2006; the experiments of Section VI-B/C).

``simulate`` is the supervisor's loop with a discrete-event clock: it drives the
same pure mission core (``planner.mission_core.step``) with the events a live
run would give it, and applies the core's orders the way an agent does
(``planner.mission_core.assigned_tour`` from the order's start vertex, the leg
it is on kept or turned back along, a bridge to the new graph after add-object
that enters no object).  Robots drive their legs' waypoints at ``team.speed``
from t = 0; every leg started or finished is a progress report to the core, in
time order, and a robot that gets home sends a heartbeat saying so.

Events: ``fail`` (the robot stops where it is, its liveliness token drops; its
path is partial), ``retask`` (``robot remove``: the robot is stood down and
drives home from where it is free), ``add_robot`` (an agent joins at the
depot), ``ignore`` and ``add_object`` (the operator commands; add-object is
beyond the paper: the graph is rebuilt, the inspection state mapped onto it by
boundary coverage, and a robot with no vertex of the new graph in a free
straight line is stranded).

Same-instant events (as the live supervisor): losses and joins of an instant
are folded into the revision of the instant's first command, or revised
together at the instant's tick; each command is one revision (the live
supervisor answers each command with its plan_seq).  When every robot is lost
the mission has failed (``all_lost``): a robot added later finds it over.
The run ends when the core ends the mission: every required edge inspected and
every robot still running back at the depot, or no robot left.
Pure: no clock (an optional ``clock`` is injected to time revisions), no IO.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable, Sequence
from typing import Literal

import msgspec

from planner.cover_variants import CoverName
from planner.errors import EventError, MissionError
from planner.events import Event
from planner.graph import driven_waypoints
from planner.mission_core import (
    Beat,
    CoreConfig,
    CoreState,
    Emit,
    End,
    GraphChanged,
    Gone,
    IgnoreObjects,
    Joined,
    Member,
    Moved,
    Order,
    Publish,
    AddObjects,
    RemoveRobot,
    Routed,
    Started,
    Tick,
    assigned_tour,
    start,
    step,
)
from planner.refine import path_steps
from planner.revision import nearest_free_vertex
from planner.schema import robot_order
from planner.shapes import enters, shapes_of
from planner.tour import Tour

__all__ = ["SimRobot", "SimEvent", "SimRevision", "SimResult", "simulate"]

_EPS = 1e-9
_NEVER = 1e12
"""Heartbeat and join timeouts (s): simulated agents are never silent (finite: it is recorded as JSON)."""
Point = tuple[float, float]
Status = Literal["done", "failed", "retasked", "stranded"]


class SimRobot(msgspec.Struct, frozen=True):
    """The path a robot actually drove (``times[i]`` is when it reached ``waypoints[i]``)."""

    robot: str
    status: Status
    partial: bool
    waypoints: tuple[Point, ...]
    times: tuple[float, ...]
    length: float


class SimEvent(msgspec.Struct, frozen=True):
    """One event as handled.  ``applied`` False: stale (robot already lost,
    object already ignored, mission already over).  ``revision`` indexes
    ``SimResult.revisions``: the revision the event caused or was folded into
    (losses and joins share the revision of their instant's first command)."""

    t: float
    kind: str
    detail: str
    applied: bool
    revision: int | None = None


class SimRevision(msgspec.Struct, frozen=True):
    """One run of plan revision at time ``t``.

    ``required``/``inspected``/``committed``/``groups`` are the sets revision
    saw and produced (``groups`` partition E'_R = required - inspected -
    committed).  ``lengths`` is each live robot's remaining distance,
    ``kept`` the robots that kept their original tour, ``uninspected`` the
    edges left when every robot is lost.  ``revision_ms`` is filled only when a
    clock is injected.
    """

    t: float
    result: Literal["revised", "all_lost"]
    rebuilt: bool
    required: tuple[int, ...]
    inspected: tuple[int, ...]
    committed: tuple[int, ...]
    groups: dict[str, tuple[int, ...]]
    lengths: dict[str, float]
    kept: tuple[str, ...]
    uninspected: tuple[int, ...]
    stranded: tuple[str, ...] = ()
    revision_ms: float | None = None


class SimResult(msgspec.Struct, frozen=True):
    """The simulated mission.

    ``makespan`` and ``planned_makespan`` are seconds; ``coverage_pct`` is
    ``planner.coverage`` over the objects still required (``required_objects``)
    by all driven paths; ``uninspected`` the required edges of the final graph
    never inspected (empty unless every robot was lost).  ``graph`` is the final
    graph (rebuilt when objects were added), ``objects`` the final object list.
    """

    robots: tuple[SimRobot, ...]
    events: tuple[SimEvent, ...]
    revisions: tuple[SimRevision, ...]
    planned_makespan: float
    makespan: float
    coverage_pct: float
    required_objects: tuple[str, ...]
    ignored: tuple[str, ...]
    uninspected: tuple[int, ...]
    all_lost: bool
    graph: object
    objects: tuple[object, ...]
    added_at: dict[str, float] = {}


# ---------------------------------------------------------------------------
# the discrete-event shell: kinematics of the agents' leg follower, in closed form
# ---------------------------------------------------------------------------


class _Leg:
    """One leg of a robot's walk (as ``agents.legs.Leg``): an edge, or edge -1 (a bridge)."""

    __slots__ = ("pts", "cum", "length", "edge", "start", "end", "required", "index")

    def __init__(self, pts: Sequence[Point], edge: int, start: int, end: int, required: bool, index: int):
        self.pts = [(float(x), float(y)) for x, y in pts]
        cum = [0.0]
        for (x0, y0), (x1, y1) in zip(self.pts, self.pts[1:]):
            cum.append(cum[-1] + math.hypot(x1 - x0, y1 - y0))
        self.cum = cum
        self.length = cum[-1]
        self.edge, self.start, self.end, self.required, self.index = edge, start, end, required, index

    def at(self, s: float) -> Point:
        if s <= 0 or len(self.pts) == 1:
            return self.pts[0]
        if s >= self.length:
            return self.pts[-1]
        i = min(bisect.bisect_right(self.cum, s) - 1, len(self.pts) - 2)
        seg = self.cum[i + 1] - self.cum[i]
        a = (s - self.cum[i]) / seg if seg > 0 else 0.0
        (x0, y0), (x1, y1) = self.pts[i], self.pts[i + 1]
        return (x0 + a * (x1 - x0), y0 + a * (y1 - y0))

    def rest(self, s: float) -> list[Point]:
        """From distance ``s`` to the end."""
        return [self.at(s)] + [p for p, c in zip(self.pts, self.cum) if c > s + _EPS]

    def back(self, s: float) -> list[Point]:
        """From distance ``s`` back to the start."""
        return [self.at(s)] + [p for p, c in reversed(list(zip(self.pts, self.cum))) if c < s - _EPS]


def _edge_leg(graph, step, index: int) -> _Leg:
    e = graph.edges[step.edge]
    pts = driven_waypoints(e, step.start)
    if not pts:
        a, b = graph.vertices[step.start], graph.vertices[step.end]
        pts = [(a.x, a.y), (b.x, b.y)]
    return _Leg(pts, step.edge, step.start, step.end, e.required, index)


class _Bot:
    """One simulated agent: its walk, where it is on it, and what it has driven."""

    __slots__ = ("name", "status", "legs", "i", "pos", "on_leg", "path", "times", "driven", "t", "vertex", "plan_seq",
                 "digest", "edges_done", "active")

    def __init__(self, name: str, start: Point, t: float, vertex: int, digest: str):
        self.name = name
        self.status = "active"  # active | returning | failed | stranded
        self.legs: list[_Leg] = []
        self.i = 0
        self.pos = 0.0
        self.on_leg = False
        self.path: list[Point] = [start]
        self.times: list[float] = [t]
        self.driven = 0.0
        self.t = t
        self.vertex = vertex
        self.plan_seq = 0
        self.digest = digest
        self.edges_done: set[int] = set()
        self.active = True

    @property
    def point(self) -> Point:
        return self.path[-1]

    @property
    def moving(self) -> bool:
        return self.status in ("active", "returning")

    def remaining(self) -> float:
        if self.i >= len(self.legs):
            return 0.0
        return self.legs[self.i].length - self.pos + sum(leg.length for leg in self.legs[self.i + 1:])

    def record(self, p: Point, t: float) -> None:
        q = self.path[-1]
        d = math.hypot(p[0] - q[0], p[1] - q[1])
        if d > _EPS:
            self.path.append(p)
            self.times.append(t)
            self.driven += d

    def state(self) -> str:
        if self.i >= len(self.legs):
            return "home"
        return "driving" if self.active else "returning"

    def advance(self, t_target: float, speed: float, out: list) -> None:
        """Drive to ``t_target``; ``out`` gets ``(t, event)`` for every leg started and finished
        (the agent's progress reports) and the heartbeat when it gets home."""
        if t_target <= self.t or not self.moving or self.i >= len(self.legs):
            self.t = max(self.t, t_target)
            return
        budget = (t_target - self.t) * speed
        tt = self.t
        while self.i < len(self.legs):
            leg = self.legs[self.i]
            if not self.on_leg:
                self.on_leg, self.pos = True, 0.0
                out.append((tt, self._moved(leg, "start", tt)))
            left = leg.length - self.pos
            if budget < left - _EPS:
                s0, s1 = self.pos, self.pos + budget
                for p, c in zip(leg.pts, leg.cum):
                    if s0 + _EPS < c < s1 - _EPS:
                        self.record(p, tt + (c - s0) / speed)
                self.record(leg.at(s1), t_target)
                self.pos = s1
                break
            s0 = self.pos
            for p, c in zip(leg.pts, leg.cum):
                if c > s0 + _EPS:
                    self.record(p, tt + (c - s0) / speed)
            tt += max(left, 0.0) / speed
            budget -= max(left, 0.0)
            self.on_leg, self.pos = False, 0.0
            self.i += 1
            if leg.required and leg.edge >= 0:
                self.edges_done.add(leg.edge)
            self.vertex = leg.end
            out.append((tt, self._moved(leg, "finish", tt)))
            if self.i >= len(self.legs):
                out.append((tt, Beat(t=tt, robot=self.name, state="home", plan_seq=self.plan_seq)))
        self.t = t_target

    def _moved(self, leg: _Leg, event: str, t: float) -> Moved:
        x, y = self.point
        return Moved(t=t, robot=self.name, plan_seq=self.plan_seq, tour_index=leg.index, edge=leg.edge, event=event,
                     edges_done=tuple(sorted(self.edges_done)), from_vertex=leg.start, to_vertex=leg.end, x=x, y=y)

    def stop(self) -> None:
        self.legs, self.i, self.pos, self.on_leg = [], 0, 0.0, False


def _adopt(bot: _Bot, o: Order, state: CoreState, shapes) -> tuple[Tour, list]:
    """Adopt order ``o`` as an agent does (``agents.agent.Agent._route``): keep the leg it is on
    (or turn back along it), bridge to the new graph after add-object without entering an
    object (``agents.avoidance``), reach the predicted start, then drive :func:`assigned_tour`.
    Returns the tour and the events the agent publishes now (tour report, heartbeat, a turn-back's start)."""
    graph, net, sp = state.graph, state.net, state.sp
    changed = bot.digest != o.graph_digest
    here = bot.point
    keep: list[_Leg] = []
    restart = stop = False
    cur = bot.legs[bot.i] if bot.on_leg and bot.i < len(bot.legs) else None
    free = bot.vertex
    if cur is not None:
        if o.turn_back and cur.edge == o.finishing and cur.edge >= 0 and not changed:
            keep.append(_Leg(cur.back(bot.pos), cur.edge, cur.end, cur.start, False, -1))
            restart, free = True, cur.start
        else:
            keep.append(_Leg(cur.pts, cur.edge, cur.start, cur.end, cur.required, -1))  # driven on from bot.pos
            free = cur.end
    if changed:
        bot.edges_done = set()
        keep = []
        if cur is not None:
            rest, back = cur.rest(bot.pos), cur.back(bot.pos)
            pts = rest if not enters(rest, shapes) else back if len(back) >= 2 and not enters(back, shapes) else None
            if pts is not None and len(pts) >= 2:
                keep = [_Leg(pts, -1, -1, -1, False, -1)]
        restart, stop = bool(keep), not keep and cur is not None
        free = -1
    if changed or not 0 <= free < len(graph.vertices):
        at = keep[-1].pts[-1] if keep else here
        sv = graph.vertices[o.start_vertex]
        free = o.start_vertex
        if shapes and enters([at, (sv.x, sv.y)], shapes):
            v = nearest_free_vertex(graph, at, shapes)
            free = o.start_vertex if v is None else v
        fv = graph.vertices[free]
        if math.hypot(fv.x - at[0], fv.y - at[1]) > 1e-9 or not keep:
            keep.append(_Leg([at, (fv.x, fv.y)], -1, -1, free, False, -1))
    start_vertex = o.start_vertex
    if not o.active:
        start_vertex = free
    elif free != start_vertex:
        keep.extend(_edge_leg(graph, st, -1) for st in path_steps(sp, free, start_vertex))
    tour = assigned_tour(net, sp, list(o.edges) if o.active else [], start_vertex, o.end_vertex, polish=o.polish,
                         given=o.given if o.active else None)
    bot.legs = keep + [_edge_leg(graph, st, i) for i, st in enumerate(tour.steps)]
    bot.on_leg = bool(keep) and cur is not None and not stop and (restart or not changed)
    bot.i = 0
    if not bot.on_leg or restart:
        bot.pos = 0.0  # (a leg driven on keeps its position)
    bot.plan_seq, bot.digest, bot.active = o.plan_seq, o.graph_digest, o.active
    if not o.active and bot.status == "active":
        bot.status = "returning"
    t = bot.t
    out: list = []
    if restart and bot.on_leg and bot.legs[0].edge >= 0:
        out.append(bot._moved(bot.legs[0], "start", t))  # the core learns it turned back
    vertices = (tour.start,) + tuple(st.end for st in tour.steps)
    out.append(Routed(t=t, robot=bot.name, plan_seq=o.plan_seq, start=tour.start, end=tour.end,
                      edges=tuple(st.edge for st in tour.steps), vertices=vertices, length=tour.length))
    out.append(Beat(t=t, robot=bot.name, state=bot.state(), plan_seq=o.plan_seq))
    return tour, out


def simulate(
    mission,
    graph,
    net,
    sp,
    plan,
    events: Sequence[Event],
    *,
    method: Literal["improved", "paper"] = "improved",
    clock: Callable[[], float] | None = None,
    build: Callable | None = None,
    coverage_fn: Callable | None = None,
    views_fn: Callable | None = None,
    keep: bool | None = None,
    trace: Callable | None = None,
    cover: CoverName = "standard",
) -> SimResult:
    """Simulate a mission with events and plan revision (Sections V, VI-B, VI-C), driving
    ``planner.mission_core.step`` as the live supervisor does.

    Parameters
    ----------
    mission : Mission
    graph, net, sp : InspectionGraph, Network, ShortestPaths
        The mission's graph, routing network and shortest paths (reused).
    plan : planner.krpp.Plan
        The initial plan (``planner.krpp.solve(net, sp, k, method=method)``); robot ``i`` is ``r{i+1}``.
    events : sequence of Event
        Absolute times; several may share an instant.
    method : {"improved", "paper"}
    clock : callable, optional
        Injected clock (seconds) to time each revision (``revision_ms``).
    build : callable, optional
        ``build(mission) -> InspectionGraph`` for added objects (default
        ``planner.graph.build_graph``); inject a memoising one to share work.
    coverage_fn : callable, optional
        ``coverage(objects, sensor, paths)`` (default ``planner.coverage.coverage``).
    views_fn : callable, optional
        ``views_fn(graph, objects, sensor)`` for ``planner.revision.remap_state``
        (default ``planner.revision.edge_views``); inject a memoising one to share work.
    keep : bool, optional
        Keep-or-revise in each revision (beyond the paper); default: on for
        "improved", off for "paper" (``planner.mission_core.CoreConfig.keep``).
    trace : callable, optional
        ``trace(state, event, next_state, actions)`` after every core step, ``Started`` first (its
        state None): the event stream a live supervisor would record (``CoreRecord``).
    cover : CoverName
        The cover ``graph`` was built with (``planner.cover_choice``), recorded in ``Started``
        as the supervisor records it (a replay of the trace rebuilds that graph).

    Raises
    ------
    EventError
        On an unknown robot or object id, a negative time, or an added object
        that overlaps (or is too close to) an existing one.
    """
    from planner.mission import check_new_objects

    speed = float(mission.team.speed)
    k = len(plan.tours)
    names = [f"r{i + 1}" for i in range(k)]

    # ---- validate every event up front (ids known by then, objects fit) ----
    evs = sorted(events, key=lambda e: e.t)  # stable: same-instant order kept
    known = set(names)
    next_id = k + 1
    added_names: dict[int, str] = {}
    object_ids = {o.id for o in mission.objects}
    staged_mission = mission
    for idx, ev in enumerate(evs):
        if not math.isfinite(ev.t) or ev.t < 0:
            raise EventError(f"{ev.kind}: time {ev.t} must be finite and >= 0")
        if ev.kind in ("fail", "retask"):
            if ev.robot not in known:
                raise EventError(f"{ev.kind}: unknown robot {ev.robot!r} at t = {ev.t:g} s; robots are {', '.join(sorted(known, key=robot_order))}")
        elif ev.kind == "add_robot":
            while f"r{next_id}" in known:
                next_id += 1
            name = ev.robot or f"r{next_id}"
            if name in known:
                raise EventError(f"add_robot: robot {name!r} already exists")
            known.add(name)
            added_names[idx] = name
        elif ev.kind == "ignore":
            if not ev.ids:
                raise EventError("ignore: no object ids given")
            for oid in ev.ids:
                if oid not in object_ids:
                    raise EventError(f"ignore: unknown object id {oid!r} at t = {ev.t:g} s")
        elif ev.kind == "add_object":
            if not ev.objects:
                raise EventError(f"add_object: {ev.source or 'event'} has no objects")
            try:
                check_new_objects(staged_mission, list(ev.objects), ev.source or "<objects>")
            except MissionError as exc:
                raise EventError(str(exc)) from None
            staged_mission = msgspec.structs.replace(staged_mission, objects=list(staged_mission.objects) + list(ev.objects))
            object_ids |= {o.id for o in ev.objects}
        else:
            raise EventError(f"unknown event kind {ev.kind!r}")

    if coverage_fn is None:
        from planner.coverage import coverage as coverage_fn  # noqa: N806

    # ---- the core, started as the supervisor starts it ----
    config = CoreConfig(robots=k, method=method, keep_or_revise=keep, heartbeat_timeout=_NEVER, join_timeout=_NEVER,
                        cover=cover)
    state, first = start(Started(t=0.0, config=config, mission=mission), graph=graph, net=net, sp=sp, plan=plan)
    state.build, state.views = build, views_fn
    depot_pt = (graph.vertices[graph.depot].x, graph.vertices[graph.depot].y)
    bots: dict[str, _Bot] = {}
    for name in names:
        bots[name] = _Bot(name, depot_pt, 0.0, graph.depot, "")
    shapes = shapes_of(mission.objects)
    added_at: dict[str, float] = {}
    revisions: list[SimRevision] = []
    over = ""  # the phase the core ended the mission with
    stats = {"rev": None}

    def apply(ev, acts, ms: float | None) -> None:
        """Apply a step's actions (orders -> routes -> legs), then feed what the agents publish back."""
        nonlocal shapes, over
        follow: list = []
        published: list[Order] = []
        revised = rebuilt = False
        stranded: list[str] = []
        failed = None
        for a in acts:
            if isinstance(a, GraphChanged):
                rebuilt = True
                shapes = shapes_of(state.mission.objects)
            elif isinstance(a, Publish):
                published.append(a.order)
                bot = bots.get(a.order.robot)
                if bot is not None and bot.moving:
                    follow.extend(_adopt(bot, a.order, state, shapes)[1])
            elif isinstance(a, Emit):
                if a.kind == "replanned":
                    revised = True
                elif a.kind == "stranded" and a.robot in bots:
                    bots[a.robot].status = "stranded"
                    bots[a.robot].stop()
                    stranded.append(a.robot)
                elif a.kind == "tour_mismatch":
                    raise AssertionError(f"simulate: {a.robot}: {a.detail}")  # the routing contract is broken
            elif isinstance(a, End):
                over = a.phase
                if a.phase == "failed":
                    failed = a.message
        if revised or failed is not None:
            req = state.required
            ins = state.inspected & req
            active = [o for o in published if o.active and o.robot in bots and bots[o.robot].moving]
            committed = {o.finishing for o in active if o.finishing >= 0 and not o.turn_back} & (req - ins)
            if revised:
                revisions.append(SimRevision(
                    ev.t, "revised", rebuilt, tuple(sorted(req)), tuple(sorted(ins)), tuple(sorted(committed)),
                    {o.robot: tuple(o.edges) for o in active}, {o.robot: bots[o.robot].remaining() for o in active},
                    tuple(o.robot for o in active if o.given is not None), (), tuple(stranded), ms))
            else:
                revisions.append(SimRevision(ev.t, "all_lost", rebuilt, tuple(sorted(req)), tuple(sorted(ins)), (), {}, {}, (),
                                             tuple(sorted(req - ins)), tuple(stranded), ms))
            stats["rev"] = len(revisions) - 1
        for f in follow:
            feed(f)

    def feed(ev) -> None:
        nonlocal state
        if over:
            return
        before = state
        t0 = clock() if clock else 0.0
        state, acts = step(state, ev)
        ms = (clock() - t0) * 1000.0 if clock else None
        if trace is not None:
            trace(before, ev, state, acts)
        apply(ev, acts, ms)

    started = Started(t=0.0, config=config, mission=mission)
    if trace is not None:
        trace(None, started, state, first)
    apply(started, first, None)
    for name in names:
        feed(Joined(t=0.0, robot=name))
        feed(Beat(t=0.0, robot=name, state=bots[name].state(), plan_seq=bots[name].plan_seq))

    t_now = 0.0

    def advance(t: float) -> None:
        nonlocal t_now
        out: list = []
        for b in bots.values():
            b.advance(t, speed, out)
        out.sort(key=lambda x: x[0])  # stable: robot order within an instant
        for _, ev in out:
            feed(ev)
        t_now = max(t_now, t)

    def finish_time() -> float:
        return t_now + max((b.remaining() for b in bots.values() if b.moving), default=0.0) / speed

    sim_events: list[SimEvent] = []
    idx = 0
    while idx < len(evs) and not over:
        te = evs[idx].t
        tf = finish_time()
        if te >= tf - _EPS:
            advance(tf)
            feed(Tick(t=tf))
            if over:
                break
        advance(te)
        batch = []
        while idx < len(evs) and abs(evs[idx].t - te) <= _EPS:
            batch.append((idx, evs[idx]))
            idx += 1
        # losses and joins first: the instant's first command (or the tick) revises with them
        batch.sort(key=lambda x: x[1].kind not in ("fail", "add_robot"))
        records: list[list] = []  # [event, detail, applied, revision]
        waiting: list[list] = []  # losses and joins: their revision is the next one
        for i, ev in batch:
            stats["rev"] = None
            if over:
                records.append([ev, f"stale: the mission ended at {t_now:.1f} s", False, None, i])
                continue
            if ev.kind == "fail":
                b = bots.get(ev.robot)
                if b is not None and b.moving:
                    b.status = "failed"
                    b.stop()
                    rec = [ev, f"{ev.robot} fails at ({b.point[0]:.1f}, {b.point[1]:.1f})", True, None]
                    feed(Gone(t=te, robot=ev.robot))
                    if state.robots[ev.robot].status in (Member.ACTIVE, Member.PENDING) or ev.robot in state.pending_lost:
                        waiting.append(rec)
                else:
                    st = "not yet joined" if b is None else "already " + {"failed": "failed", "stranded": "stranded"}.get(b.status, b.status)
                    rec = [ev, f"{ev.robot}: stale, {st}", False, None]
            elif ev.kind == "add_robot":
                name = added_names[i]
                bots[name] = _Bot(name, depot_pt, te, state.graph.depot, state.digest)
                feed(Joined(t=te, robot=name))
                feed(Beat(t=te, robot=name, state="home", plan_seq=0))
                rec = [ev, f"{name} joins at the depot", True, None]
                waiting.append(rec)
            elif ev.kind == "retask":
                b = bots.get(ev.robot)
                r = state.robots.get(ev.robot)
                if b is not None and b.status == "active" and r is not None and r.status in (Member.ACTIVE, Member.PENDING):
                    feed(RemoveRobot(t=te, robot=ev.robot))
                    rec = [ev, f"{ev.robot} retasked: leaves the mission and returns to the depot", True, stats["rev"]]
                else:
                    st = "not yet joined" if b is None else "already " + ("retasked" if b.status == "returning" else b.status)
                    rec = [ev, f"{ev.robot}: stale, {st}", False, None]
            elif ev.kind == "ignore":
                fresh = [o for o in ev.ids if o not in state.ignored]
                if fresh:
                    feed(IgnoreObjects(t=te, ids=tuple(ev.ids)))
                    rec = [ev, "ignore " + ", ".join(fresh), True, stats["rev"]]
                else:
                    rec = [ev, "ignore " + ", ".join(ev.ids) + ": stale, already ignored", False, None]
            else:  # add_object
                for o in ev.objects:
                    added_at[o.id] = te
                feed(AddObjects(t=te, objects=tuple(ev.objects)))
                rec = [ev, "add " + ", ".join(o.id for o in ev.objects) + (f" from {ev.source}" if ev.source else ""), True, stats["rev"]]
            if stats["rev"] is not None:
                for w in waiting:
                    w[3] = stats["rev"]
                waiting = []
            rec.append(i)
            records.append(rec)
        stats["rev"] = None
        feed(Tick(t=te))
        for w in waiting:
            w[3] = stats["rev"]
        for ev, detail, applied, rev, _ in sorted(records, key=lambda r: r[4]):  # reported in the given order
            sim_events.append(SimEvent(te, ev.kind, detail, applied, rev if applied else None))

    # drive to the end (after a failed mission, robots standing down still drive home)
    advance(finish_time())
    feed(Tick(t=t_now))
    for ev in evs[idx:]:
        sim_events.append(SimEvent(ev.t, ev.kind, f"stale: the mission ended at {t_now:.1f} s", False, None))

    cur = state.mission
    ignored = set(state.ignored)
    uninspected = tuple(sorted(state.required - state.inspected))
    live_objs = [o for o in cur.objects if o.id not in ignored]
    paths = [b.path for b in bots.values() if len(b.path) >= 2]
    pct = float(coverage_fn(live_objs, cur.sensor, paths).overall_pct) if live_objs else 100.0
    out_robots = []
    for b in bots.values():
        status = {"active": "done", "returning": "retasked"}.get(b.status, b.status)
        out_robots.append(SimRobot(b.name, status, status in ("failed", "stranded"), tuple(b.path), tuple(b.times), b.driven))
    makespan = max((r.times[-1] for r in out_robots if len(r.times) > 1), default=0.0)
    planned = max((t.length for t in plan.tours), default=0.0) / speed
    return SimResult(
        tuple(out_robots), tuple(sim_events), tuple(revisions), planned, makespan, pct,
        tuple(o.id for o in live_objs), tuple(sorted(ignored)), uninspected, state.phase == "failed" and bool(uninspected),
        state.graph, tuple(cur.objects), added_at,
    )
