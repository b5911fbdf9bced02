"""Deterministic discrete-event mission simulator exercising plan revision
(Section V of Williams & Burdick, ICRA 2006; the experiments of Section VI-B/C).

Robots drive their tours' waypoints at ``team.speed`` from t = 0.  At each
event time every robot is advanced to that instant, all events of the instant
are applied together, plan revision (``planner.revision.revise``) runs once,
and the robots continue on their revised tours.  The run ends when every
required edge is inspected and every surviving robot is back at the depot,
or when no robot is left.

Events: ``fail`` (the robot stops where it is; its path is partial),
``retask`` (the robot leaves the mission: it finishes the edge it is on, then
drives to the depot by the shortest path, inspecting nothing more for the
mission), ``add_robot`` (joins at the depot), ``ignore`` (required edges whose
objects are all ignored are dropped), ``add_object`` (beyond the paper: the
graph is rebuilt with the object, the inspection state mapped onto it by
boundary coverage, and each moving robot, after finishing its current edge,
joins the new graph at the nearest vertex reachable by a free straight
segment).

An edge counts as inspected when a robot has driven all of it in the current
graph; a robot finishing its current edge is credited when it gets there.
Pure: no clock (an optional ``clock`` is injected to time revisions), no IO.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable, Sequence
from typing import Literal

import msgspec

from planner.errors import EventError, MissionError
from planner.events import Event
from planner.mission_core import enters
from planner.revision import (
    AllLost,
    Changes,
    CurrentPlan,
    MissionState,
    Progress,
    Revision,
    RobotPlan,
    edge_views,
    nearest_free_vertex,
    remap_state,
    revise,
)
from planner.tour import Tour

__all__ = ["SimRobot", "SimEvent", "SimRevision", "SimResult", "simulate"]

_EPS = 1e-9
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
    ``SimResult.revisions`` (shared by the events of one instant)."""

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
# internal mutable state (private to one simulate() call; inputs never mutated)
# ---------------------------------------------------------------------------


class _Leg:
    __slots__ = ("pts", "cum", "length", "edge", "gen", "step")

    def __init__(self, pts: Sequence[Point], edge: int | None, gen: int, step: int | None):
        self.pts = [(float(x), float(y)) for x, y in pts]
        cum = [0.0]
        for (x0, y0), (x1, y1) in zip(self.pts, self.pts[1:]):
            cum.append(cum[-1] + math.hypot(x1 - x0, y1 - y0))
        self.cum = cum
        self.length = cum[-1]
        self.edge = edge
        self.gen = gen
        self.step = step

    def at(self, s: float) -> Point:
        if s <= 0 or len(self.pts) == 1:
            return self.pts[0]
        if s >= self.length:
            return self.pts[-1]
        i = bisect.bisect_right(self.cum, s) - 1
        i = min(i, len(self.pts) - 2)
        seg = self.cum[i + 1] - self.cum[i]
        a = (s - self.cum[i]) / seg if seg > 0 else 0.0
        (x0, y0), (x1, y1) = self.pts[i], self.pts[i + 1]
        return (x0 + a * (x1 - x0), y0 + a * (y1 - y0))

    def between(self, s0: float, s1: float) -> list[Point]:
        """Points strictly after s0 up to s1 (the interior vertices and the point at s1)."""
        out = [p for p, c in zip(self.pts, self.cum) if s0 + _EPS < c < s1 - _EPS]
        out.append(self.at(s1))
        return out

    def tail(self, s: float, edge: int | None, step: int | None = None) -> "_Leg":
        return _Leg([self.at(s)] + [p for p, c in zip(self.pts, self.cum) if c > s + _EPS], edge, self.gen, step)


class _Robot:
    __slots__ = ("name", "status", "legs", "pos", "path", "times", "tour", "driven")

    def __init__(self, name: str, start: Point, t: float):
        self.name = name
        self.status = "active"  # active | returning | failed | home | stranded
        self.legs: list[_Leg] = []
        self.pos = 0.0
        self.path: list[Point] = [start]
        self.times: list[float] = [t]
        self.tour: Tour | None = None
        self.driven = 0.0

    @property
    def point(self) -> Point:
        return self.path[-1]

    def remaining(self) -> float:
        if not self.legs:
            return 0.0
        return self.legs[0].length - self.pos + sum(l.length for l in self.legs[1:])

    def record(self, p: Point, t: float) -> None:
        q = self.path[-1]
        d = math.hypot(p[0] - q[0], p[1] - q[1])
        if d > _EPS:
            self.path.append(p)
            self.times.append(t)
            self.driven += d


def _edge_points(graph, step) -> list[Point]:
    e = graph.edges[step.edge]
    pts = list(e.waypoints)
    if e.u != e.v and step.start == e.v:
        pts.reverse()
    if not pts:
        a, b = graph.vertices[step.start], graph.vertices[step.end]
        pts = [(a.x, a.y), (b.x, b.y)]
    return pts


def _tour_legs(graph, tour: Tour, gen: int, credit: bool = True) -> list[_Leg]:
    return [_Leg(_edge_points(graph, s), s.edge if credit else None, gen, j if credit else None) for j, s in enumerate(tour.steps)]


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
    robots: Sequence[str] | None = None,
    coverage_fn: Callable | None = None,
    views_fn: Callable | None = None,
    keep: bool | None = None,
) -> SimResult:
    """Simulate a mission with events and plan revision (Sections V, VI-B, VI-C).

    Parameters
    ----------
    mission : Mission
    graph, net, sp : InspectionGraph, Network, ShortestPaths
        The mission's graph, routing network and shortest paths (reused).
    plan : planner.krpp.Plan
        The initial plan; robot ``i`` drives ``plan.tours[i]``.
    events : sequence of Event
        Absolute times; several may share an instant.
    method : {"improved", "paper"}
        Passed to ``revise``.
    clock : callable, optional
        Injected clock (seconds) to time each revision (``revision_ms``).
    build : callable, optional
        ``build(mission) -> InspectionGraph`` for added objects (default
        ``planner.graph.build_graph``); inject a memoising one to share work.
    robots : sequence of str, optional
        Robot names (default ``r1..rK``); added robots are ``r{K+1}``...
    coverage_fn : callable, optional
        ``coverage(objects, sensor, paths)`` (default ``planner.coverage.coverage``).
    views_fn : callable, optional
        ``views_fn(graph, objects, sensor)``, what each required edge of a
        rebuilt graph inspects (default ``planner.revision.edge_views``);
        inject a memoising one to share work between runs.
    keep : bool, optional
        Keep-or-revise in each revision (beyond the paper); default: on for
        "improved", off for "paper" (``planner.mission_core.CoreConfig.keep``).

    Returns
    -------
    SimResult

    Raises
    ------
    EventError
        On an unknown robot or object id, a negative time, or an added object
        that overlaps (or is too close to) an existing one.
    """
    from planner.mission import check_new_objects

    keep = (method == "improved") if keep is None else bool(keep)
    speed = float(mission.team.speed)
    k = len(plan.tours)
    names = list(robots) if robots is not None else [f"r{i + 1}" for i in range(k)]
    if len(names) != k:
        raise EventError(f"{len(names)} robot names for {k} tours")
    depot_pt = (graph.vertices[graph.depot].x, graph.vertices[graph.depot].y)
    planned = max((t.length for t in plan.tours), default=0.0) / speed

    # ---- validate every event up front (ids known by then, objects fit) ----
    evs = sorted(events, key=lambda e: e.t)  # stable: same-instant order kept
    known = set(names)
    next_id = k + 1
    added_names: dict[int, str] = {}
    objects = list(mission.objects)
    object_ids = {o.id for o in objects}
    staged_mission = mission
    for idx, ev in enumerate(evs):
        if not math.isfinite(ev.t) or ev.t < 0:
            raise EventError(f"{ev.kind}: time {ev.t} must be finite and >= 0")
        if ev.kind in ("fail", "retask"):
            if ev.robot not in known:
                raise EventError(f"{ev.kind}: unknown robot {ev.robot!r} at t = {ev.t:g} s; robots are {', '.join(sorted(known, key=_robot_key))}")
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
    if build is None:
        from planner.graph import build_graph as build
    from planner.network import network_from_graph, shortest_paths
    from planner.refine import path_steps
    from planner.shapes import shape_of

    # ---- state ----
    cur_mission = mission
    gen = 0
    shapes = [shape_of(o) for o in mission.objects]
    added_at: dict[str, float] = {}
    ignored: set[str] = set()
    credited: set[int] = set()  # edges of the current graph fully driven
    t_now = 0.0
    bots: dict[str, _Robot] = {}
    order: list[str] = []
    for name, tour in zip(names, plan.tours):
        r = _Robot(name, depot_pt, 0.0)
        r.tour = tour
        r.legs = _tour_legs(graph, tour, gen)
        bots[name] = r
        order.append(name)
    groups_now: dict[str, tuple[int, ...] | None] = {n: tuple(g) for n, g in zip(names, plan.groups)} if getattr(plan, "groups", None) else {n: None for n in names}
    sim_events: list[SimEvent] = []
    revisions: list[SimRevision] = []
    all_lost = False

    def required_now() -> frozenset[int]:
        out = set()
        for e in graph.edges:
            if e.required and not (e.objects and all(o in ignored for o in e.objects)):
                out.add(e.id)
        return frozenset(out)

    def advance(t_target: float) -> None:
        nonlocal t_now
        if t_target <= t_now:
            return
        for name in order:
            r = bots[name]
            budget = (t_target - t_now) * speed
            tt = t_now
            while r.legs and budget > _EPS:
                leg = r.legs[0]
                left = leg.length - r.pos
                if budget >= left - _EPS:
                    # record the rest of the leg with its times
                    base_t = tt
                    s0 = r.pos
                    for p, c in zip(leg.pts, leg.cum):
                        if c > s0 + _EPS:
                            r.record(p, base_t + (c - s0) / speed)
                    tt += left / speed
                    budget -= left
                    if leg.edge is not None and leg.gen == gen:
                        credited.add(leg.edge)
                    r.legs.pop(0)
                    r.pos = 0.0
                else:
                    s0, s1 = r.pos, r.pos + budget
                    for p, c in zip(leg.pts, leg.cum):
                        if s0 + _EPS < c < s1 - _EPS:
                            r.record(p, tt + (c - s0) / speed)
                    r.record(leg.at(s1), t_target)
                    r.pos = s1
                    budget = 0.0
            # zero-length legs at the end of the budget
            while r.legs and r.legs[0].length - r.pos <= _EPS:
                leg = r.legs.pop(0)
                if leg.edge is not None and leg.gen == gen:
                    credited.add(leg.edge)
                r.pos = 0.0
            if not r.legs and r.status == "returning":
                r.status = "home"
        t_now = t_target

    def finish_time() -> float:
        return t_now + max((bots[n].remaining() for n in order), default=0.0) / speed

    def progress_of(r: _Robot) -> Progress:
        if not r.legs:
            return Progress(len(r.tour.steps) if r.tour is not None else 0, 0.0)
        leg = r.legs[0]
        if leg.step is None:
            return Progress(0, 0.0)
        frac = r.pos / leg.length if leg.length > 0 else 0.0
        return Progress(leg.step, min(1.0, max(0.0, frac)))

    def committed_legs(r: _Robot) -> list[_Leg]:
        """The legs the robot drives before it is free at a vertex of the current graph."""
        keep: list[_Leg] = []
        for i, leg in enumerate(r.legs):
            if leg.step is None:
                keep.append(leg.tail(r.pos, leg.edge) if i == 0 else leg)
                continue
            if i == 0 and r.pos > _EPS:
                keep.append(leg.tail(r.pos, leg.edge))
            break
        return keep

    def free_vertex(r: _Robot) -> int:
        """Vertex (current graph) where the robot is free after its committed legs."""
        if r.tour is None:
            return graph.depot
        if not r.legs:
            return r.tour.end
        leg = r.legs[0]
        steps = r.tour.steps
        if leg.step is None:
            return r.tour.start
        s = steps[leg.step]
        return s.end if r.pos > _EPS else s.start

    memo: dict = {}

    def mapped_inspected() -> frozenset[int]:
        if gen == 0:
            return frozenset(credited)
        key = (gen, t_now, len(ignored), tuple((n, len(bots[n].path), bots[n].status) for n in order))
        if memo.get("key") != key:
            if memo.get("views_gen") != gen:
                memo["views"] = (views_fn or edge_views)(graph, list(cur_mission.objects), cur_mission.sensor)
                memo["views_gen"] = gen
            paths = [bots[n].path for n in order]
            for n in order:
                r = bots[n]
                if r.status == "active":
                    for leg in committed_legs(r):
                        if leg.gen != gen:
                            paths.append([r.point] + leg.pts)
            memo["value"] = remap_state(graph, list(cur_mission.objects), cur_mission.sensor, paths, ignored=frozenset(ignored), views=memo["views"])
            memo["key"] = key
        return frozenset(credited) | memo["value"]

    def mission_over(i: int) -> bool:
        if any(bots[n].legs for n in order):
            return False
        if required_now() <= mapped_inspected():
            return True
        # every robot lost: over unless a robot joins later
        return not any(bots[n].status == "active" for n in order) and not any(e.kind == "add_robot" for e in evs[i:])

    idx = 0
    while idx < len(evs):
        te = evs[idx].t
        tf = finish_time()
        if te >= tf - _EPS:
            advance(tf)
            if mission_over(idx):
                break
        advance(te)
        batch = []
        while idx < len(evs) and abs(evs[idx].t - te) <= _EPS:
            batch.append((idx, evs[idx]))
            idx += 1

        # progress of every active robot before anything changes
        active_before = [n for n in order if bots[n].status == "active"]
        progress = {n: progress_of(bots[n]) for n in active_before}
        lost: set[str] = set()
        added: list[str] = []
        new_objects: list = []
        changed = False
        records: list[tuple[Event, str, bool]] = []
        for i, ev in batch:
            if ev.kind == "fail":
                r = bots.get(ev.robot)
                if r is not None and r.status in ("active", "returning"):
                    was = r.status
                    r.status = "failed"
                    r.legs = []
                    r.pos = 0.0
                    if was == "active":
                        lost.add(r.name)
                        changed = True
                    records.append((ev, f"{ev.robot} fails at ({r.point[0]:.1f}, {r.point[1]:.1f})", True))
                else:
                    state = "not yet joined" if r is None else ("already " + {"failed": "failed", "home": "retasked", "stranded": "stranded"}.get(r.status, r.status))
                    records.append((ev, f"{ev.robot}: stale, {state}", False))
            elif ev.kind == "retask":
                r = bots.get(ev.robot)
                if r is not None and r.status == "active":
                    r.status = "returning"
                    lost.add(r.name)
                    changed = True
                    records.append((ev, f"{ev.robot} retasked: leaves the mission and returns to the depot", True))
                else:
                    state = "not yet joined" if r is None else "already " + ("retasked" if r.status in ("returning", "home") else r.status)
                    records.append((ev, f"{ev.robot}: stale, {state}", False))
            elif ev.kind == "add_robot":
                name = added_names[i]
                r = _Robot(name, depot_pt, te)
                r.tour = Tour(graph.depot, graph.depot, (), 0.0)
                bots[name] = r
                order.append(name)
                added.append(name)
                changed = True
                records.append((ev, f"{name} joins at the depot", True))
            elif ev.kind == "ignore":
                fresh = [o for o in ev.ids if o not in ignored]
                if fresh:
                    ignored.update(fresh)
                    changed = True
                    records.append((ev, "ignore " + ", ".join(fresh), True))
                else:
                    records.append((ev, "ignore " + ", ".join(ev.ids) + ": stale, already ignored", False))
            elif ev.kind == "add_object":
                new_objects.extend(ev.objects)
                changed = True
                records.append((ev, "add " + ", ".join(o.id for o in ev.objects) + (f" from {ev.source}" if ev.source else ""), True))

        rev_index = None
        if changed:
            stranded: list[str] = []
            rebuilt = bool(new_objects)
            plan_robots = []
            prog_in: dict[str, Progress] = {}
            t0 = clock() if clock else 0.0
            if rebuilt:
                cur_mission = msgspec.structs.replace(cur_mission, objects=list(cur_mission.objects) + list(new_objects))
                for o in new_objects:
                    added_at[o.id] = te
                new_shapes = [shape_of(o) for o in new_objects]
                shapes = shapes + new_shapes
                old_next = {n: _next_group_edge(bots[n], groups_now.get(n), credited) for n in active_before}
                old_graph = graph
                new_graph = build(cur_mission)
                new_net = network_from_graph(new_graph)
                new_sp = shortest_paths(new_net)
                starts: dict[str, int] = {}
                for n in order:
                    r = bots[n]
                    if r.status not in ("active", "returning"):
                        continue
                    keep = committed_legs(r)
                    keep_pts = [r.point] + [p for leg in keep for p in leg.pts]
                    if len(keep_pts) >= 2 and enters(keep_pts, new_shapes):
                        # turn back along the current leg to where it began
                        if r.legs and r.pos > _EPS:
                            back = [r.point] + [p for p, c in reversed(list(zip(r.legs[0].pts, r.legs[0].cum))) if c < r.pos - _EPS]
                            keep = [_Leg(back, None, gen, None)] if not enters(back, new_shapes) else None
                        else:
                            keep = None
                    if keep is None:
                        stranded.append(n)
                        continue
                    free_pt = keep[-1].pts[-1] if keep else r.point
                    v = nearest_free_vertex(new_graph, free_pt, shapes)
                    if v is None:
                        stranded.append(n)
                        continue
                    vp = (new_graph.vertices[v].x, new_graph.vertices[v].y)
                    legs = [_Leg(leg.pts, leg.edge, leg.gen, None) for leg in keep]
                    if math.hypot(vp[0] - free_pt[0], vp[1] - free_pt[1]) > _EPS:
                        legs.append(_Leg([free_pt, vp], None, gen + 1, None))
                    r.legs = legs
                    r.pos = 0.0
                    starts[n] = v
                for n in stranded:
                    r = bots[n]
                    if r.status == "active":
                        lost.add(n)
                    r.status = "stranded"
                    r.legs = []
                graph, net, sp = new_graph, new_net, new_sp
                gen += 1
                credited = set()
                for n in order:
                    r = bots[n]
                    if n in starts:
                        v = starts[n]
                        r.tour = Tour(v, v, (), 0.0)
                        if r.status == "returning":
                            r.legs = r.legs + _tour_legs(graph, Tour(v, graph.depot, tuple(path_steps(sp, v, graph.depot)), 0.0), gen, credit=False)
                    elif n in added:
                        r.tour = Tour(graph.depot, graph.depot, (), 0.0)
                for n in active_before:
                    if n in starts or n in lost:
                        # old tours mean nothing in the new graph: live robots sit at their
                        # new start vertex, lost ones are only named so revision drops them
                        tour = bots[n].tour if n in starts else Tour(graph.depot, graph.depot, (), 0.0)
                        hint = _match_edge(old_graph, graph, old_next.get(n), cur_mission.sensor.r_min) if n in starts else None
                        plan_robots.append(RobotPlan(n, tour, None, hint))
                        prog_in[n] = Progress(0, 0.0)
            else:
                for n in active_before:
                    plan_robots.append(RobotPlan(n, bots[n].tour, groups_now.get(n)))
                    prog_in[n] = progress[n]
                # retasked robots: finish the current edge, then the shortest path home
                for n in lost:
                    r = bots[n]
                    if r.status == "returning":
                        keep = committed_legs(r)
                        v = free_vertex(r)
                        r.legs = [_Leg(leg.pts, None, leg.gen, None) for leg in keep] + _tour_legs(
                            graph, Tour(v, graph.depot, tuple(path_steps(sp, v, graph.depot)), 0.0), gen, credit=False
                        )
                        r.pos = 0.0
            required = required_now()
            inspected = mapped_inspected() & required
            # committed prefix edges of live robots (current graph) count as done: they will be driven
            pre = set()
            for n in active_before:
                r = bots[n]
                if n in lost or r.status != "active":
                    continue
                for leg in r.legs:
                    if leg.step is not None:
                        break
                    if leg.edge is not None and leg.gen == gen:
                        pre.add(leg.edge)
            inspected_in = (inspected | (pre & required))
            cplan = CurrentPlan(tuple(plan_robots), required)
            state = MissionState({n: p for n, p in prog_in.items()}, frozenset(inspected_in))
            res = revise(net, sp, cplan, state, Changes(lost=frozenset(lost & {p.robot for p in plan_robots}), added=tuple(added)), method=method, keep=keep)
            ms = (clock() - t0) * 1000.0 if clock else None
            if isinstance(res, Revision):
                groups_out: dict[str, tuple[int, ...]] = {}
                lengths: dict[str, float] = {}
                kept: list[str] = []
                for rr in res.robots:
                    r = bots[rr.robot]
                    if rebuilt:
                        prefix = r.legs  # committed legs and the connector, all unnumbered
                    elif rr.turned_back:
                        leg = r.legs[0]  # the step it is on: drive back to where it began
                        prefix = [_Leg([r.point] + [p for p, c in reversed(list(zip(leg.pts, leg.cum))) if c < r.pos - _EPS], None, gen, None)]
                    else:
                        prefix = [_Leg(leg.pts, leg.edge, leg.gen, None) for leg in committed_legs(r)]
                    r.legs = prefix + _tour_legs(graph, rr.tour, gen)
                    r.pos = 0.0
                    r.tour = rr.tour
                    groups_now[rr.robot] = rr.group
                    groups_out[rr.robot] = rr.group
                    lengths[rr.robot] = r.remaining()
                    if rr.kept:
                        kept.append(rr.robot)
                revisions.append(
                    SimRevision(te, "revised", rebuilt, tuple(sorted(required)), tuple(sorted(inspected_in)), res.committed, groups_out, lengths, tuple(kept), (), tuple(stranded), ms)
                )
                all_lost = False
            else:
                assert isinstance(res, AllLost)
                all_lost = True
                revisions.append(
                    SimRevision(te, "all_lost", rebuilt, tuple(sorted(required)), tuple(sorted(inspected_in)), (), {}, {}, (), res.uninspected, tuple(stranded), ms)
                )
            rev_index = len(revisions) - 1
        for ev, detail, applied in records:
            sim_events.append(SimEvent(te, ev.kind, detail, applied, rev_index if applied else None))

    advance(finish_time())
    for ev in evs[idx:]:
        sim_events.append(SimEvent(ev.t, ev.kind, f"stale: the mission ended at {t_now:.1f} s", False, None))

    required = required_now()
    inspected = mapped_inspected()
    uninspected = tuple(sorted(required - inspected))
    req_objects = tuple(o.id for o in cur_mission.objects if o.id not in ignored)
    live_objs = [o for o in cur_mission.objects if o.id not in ignored]
    paths = [bots[n].path for n in order if len(bots[n].path) >= 2]
    if live_objs:
        report = coverage_fn(live_objs, cur_mission.sensor, paths)
        pct = float(report.overall_pct)
    else:
        pct = 100.0
    out_robots = []
    for n in order:
        r = bots[n]
        status = {"active": "done", "home": "retasked", "returning": "retasked"}.get(r.status, r.status)
        out_robots.append(SimRobot(n, status, status in ("failed", "stranded"), tuple(r.path), tuple(r.times), r.driven))
    makespan = max((r.times[-1] for r in out_robots if len(r.times) > 1), default=0.0)
    return SimResult(
        tuple(out_robots),
        tuple(sim_events),
        tuple(revisions),
        planned,
        makespan,
        pct,
        req_objects,
        tuple(sorted(ignored)),
        uninspected,
        bool(uninspected) and not any(bots[n].status == "active" for n in order),
        graph,
        tuple(cur_mission.objects),
        added_at,
    )


def _next_group_edge(r: _Robot, group, credited) -> int | None:
    """The next edge of the robot's group it would serve (V-2), in the current graph."""
    if r.tour is None:
        return None
    mine = set(group) if group is not None else None
    for leg in r.legs:
        if leg.step is None or leg.edge is None:
            continue
        if leg is r.legs[0] and r.pos > _EPS:
            continue  # being finished
        if (mine is None or leg.edge in mine) and leg.edge not in credited:
            return leg.edge
    return None


def _match_edge(old_graph, new_graph, eid: int | None, tol: float) -> int | None:
    """The required edge of the rebuilt graph that is the old edge ``eid`` (same
    objects, end points within ``tol``), if any."""
    if eid is None:
        return None
    old = old_graph.edges[eid]
    if not old.waypoints:
        return None
    a, b = old.waypoints[0], old.waypoints[-1]
    best, best_d = None, tol
    for e in new_graph.edges:
        if not e.required or e.objects != old.objects or not e.waypoints:
            continue
        p, q = e.waypoints[0], e.waypoints[-1]
        d = min(max(math.dist(a, p), math.dist(b, q)), max(math.dist(a, q), math.dist(b, p)))
        if d < best_d:
            best, best_d = e.id, d
    return best


def _robot_key(name: str):
    return (len(name), name)
