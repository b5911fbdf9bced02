"""The mission core: one deterministic state machine for a running mission
(Williams & Burdick ICRA 2006, Sections IV-A.1 and V).

Modelled on etcd-io/raft: the core keeps only the algorithm and leaves IO to
its user.  Events go in (robot joined / gone, heartbeat, progress, tour report,
operator commands, object added, timer tick), actions come out (publish an
order, re-send one, set the fleet-wide hold, emit a mission event, reply to a
command, end the mission), together with the next state::

    state, actions = step(state, event)

Time is what the events carry (``t``, seconds on the supervisor's monotonic
clock); the core reads no clock, so the same state and event always give the
same next state and actions.  The supervisor is the loop that turns Zenoh
samples into events and actions into messages, and records every event it
applies; ``bcov-mission log check`` replays that record through :func:`step`.
``planner.simulate`` is the same loop with a discrete-event clock.

Same-time changes: losses and joins are queued and revised together at the next
tick, or with the next command (each command revises at once: its reply names
the new plan_seq).  When a revision finds no robot left the mission has
failed; a robot that joins afterwards finds it over.

The routing contract: every :class:`Order` carries what an agent needs to route
exactly as the core predicted (:func:`assigned_tour`): the start vertex, the
edge it finishes first (or turns back on), whether to polish, and the walk
itself when it is not a routing result (keep-or-revise).  A tour report that
differs from the prediction is a ``tour_mismatch`` mission event.

Revision is ``planner.revision.revise`` (Section V); a planner exception is a
value here: the robot whose report broke it is replanned from its vertex and
named in a ``planner_error`` event; a revision that still raises is told and
retried once with every robot at its vertex; if that fails too the mission
fails with the error as its message (never a silent retry loop).
"""

from __future__ import annotations

import copy
import enum
import hashlib
import math
from collections.abc import Sequence
from typing import Literal, Union

import msgspec

from planner.cover_variants import CoverName
from planner.mission import Mission, SiteObject
from planner.schema import TERMINAL_PHASES, robot_order
from planner.tour import Step, Tour

__all__ = [
    "TERMINAL_PHASES",
    "Member",
    "CoreConfig",
    "RobotRecord",
    "CoreState",
    "Started",
    "Joined",
    "Gone",
    "Beat",
    "Moved",
    "Routed",
    "RemoveRobot",
    "AddRobots",
    "IgnoreObjects",
    "AddObjects",
    "Pause",
    "Resume",
    "Abort",
    "Replan",
    "AgentReport",
    "Resumed",
    "CutReported",
    "CUT_TRAIL_TOLERANCE",
    "cut_credit",
    "Tick",
    "CoreEvent",
    "heartbeat_age",
    "heartbeat_timeout",
    "tick_may_revise",
    "Order",
    "Publish",
    "Republish",
    "SetControl",
    "Emit",
    "CommandReply",
    "GraphChanged",
    "End",
    "Action",
    "graph_digest",
    "assigned_tour",
    "order_tour",
    "start",
    "step",
    "replay",
]


_ENC = msgspec.json.Encoder()


class Member(str, enum.Enum):
    """What a robot is to the mission."""

    REQUESTED = "requested"  # named by `robot add`, no agent seen yet
    JOINING = "joining"  # token seen, no heartbeat yet
    PENDING = "pending"  # in the plan (initial team) or about to join it
    ACTIVE = "active"
    LOST = "lost"
    REMOVED = "removed"
    STOOD_DOWN = "stood_down"
    LEFT = "left"


_IN_PLAN = (Member.ACTIVE, Member.PENDING)


class CoreConfig(msgspec.Struct, frozen=True):
    """What a mission is run with (recorded in :class:`Started`)."""

    robots: int
    method: Literal["improved", "paper"] = "improved"
    keep_or_revise: bool | None = None
    """Keep-or-revise in revisions (beyond the paper); None: on for "improved", off for "paper"."""
    heartbeat_timeout: float = 1.0
    join_timeout: float = 30.0
    cover: CoverName = "standard"
    """The cover graph's candidate set (``planner.graph.COVER_VARIANTS``) the initial plan chose
    (``planner.cover_choice``): a replay, ``simulate`` and a standby build the same graph."""

    @property
    def keep(self) -> bool:
        return self.method == "improved" if self.keep_or_revise is None else bool(self.keep_or_revise)

    @property
    def polish(self) -> bool:
        return self.method == "improved"

    @property
    def graph_kind(self) -> Literal["cover", "paper"]:
        """The inspection graph of the method: the paper's (Section III) or the cover graph."""
        return "paper" if self.method == "paper" else "cover"


# --------------------------------------------------------------------- events


class _Ev(msgspec.Struct, frozen=True, tag_field="kind", tag=True, kw_only=True):
    t: float


class Started(_Ev):
    """The mission starts (first record of the event log): plan it, or wait for ``Resumed``."""

    config: CoreConfig
    mission: Mission
    resume: bool = False


class Joined(_Ev):
    """A robot's liveliness token appeared."""

    robot: str


class Gone(_Ev):
    """A robot's liveliness token was dropped."""

    robot: str


class Beat(_Ev):
    """A heartbeat; ``session``: the id of the agent process that sent it ("" unknown)."""

    robot: str
    state: str
    plan_seq: int
    dropped: int = 0
    session: str = ""


class Moved(_Ev):
    """A progress report: an edge started or finished."""

    robot: str
    plan_seq: int
    tour_index: int
    edge: int
    event: Literal["start", "finish"]
    edges_done: tuple[int, ...]
    from_vertex: int
    to_vertex: int
    x: float = 0.0
    y: float = 0.0


class Routed(_Ev):
    """A tour report: the route an agent computed for its order."""

    robot: str
    plan_seq: int
    start: int
    end: int
    edges: tuple[int, ...]
    vertices: tuple[int, ...]
    length: float


class RemoveRobot(_Ev):
    robot: str


class AddRobots(_Ev):
    count: int = 1


class IgnoreObjects(_Ev):
    ids: tuple[str, ...]


class AddObjects(_Ev):
    objects: tuple[SiteObject, ...]
    detected_by: str = ""
    """Not an operator command: robot ``detected_by`` saw this object (``planner.discovery``).
    Added once; a sighting of an object already held is a duplicate, one that breaks the
    spacing rules is refused; both are counted (:attr:`CoreState.detections`) and the mission goes on."""


class Pause(_Ev):
    pass


class Resume(_Ev):
    pass


class Abort(_Ev):
    pass


class Replan(_Ev):
    pass


class AgentReport(msgspec.Struct, frozen=True, kw_only=True):
    """What an agent says of itself on ``--resume`` (the fields of its AgentState)."""

    robot: str
    plan_seq: int
    state: str
    assigned: tuple[int, ...] = ()
    edges_done: tuple[int, ...] = ()
    to_vertex: int = -1
    x: float = 0.0
    y: float = 0.0
    graph_digest: str = ""
    active: bool = True
    steps: tuple[tuple[int, int, int], ...] = ()
    on_edge: bool = False
    end_vertex: int = -1
    objects: tuple[SiteObject, ...] = ()
    ignored: tuple[str, ...] = ()
    inspected: tuple[int, ...] = ()


class Resumed(_Ev):
    """``--resume``: the agents' own states, gathered by the shell."""

    agents: tuple[AgentReport, ...]


class CutReported(_Ev):
    """Beyond the paper (its Section V assumes a lost robot is gone): robot ``robot`` was cut from
    the supervisor (a network partition), kept driving, and is back.  It reports the plan it was
    following when it lost contact (``plan_seq``), the steps (edge, from, to) it finished since, in
    driving order, and the positions it drove through meanwhile (``trail``).  ``vertex`` is where it
    is free now (the end of ``on``, the leg it is driving, (-1, -1, -1) at a vertex).

    An edge is credited when it was genuinely that robot's (:func:`_cut_report`): the session is the
    member's, ``plan_seq`` is an order the mission issued to it on the current graph, the edge is a
    required edge of that order's group, the steps form a walk, and the trail passes within
    :data:`CUT_TRAIL_TOLERANCE` x r_min of the edge's ends and middle.  A lost or stood-down robot
    then rejoins the plan from ``vertex``; credited edges other robots hold are revised away."""

    robot: str
    plan_seq: int
    steps: tuple[tuple[int, int, int], ...] = ()
    trail: tuple[tuple[float, float], ...] = ()
    vertex: int = -1
    on: tuple[int, int, int] = (-1, -1, -1)
    session: str = ""


CUT_TRAIL_TOLERANCE = 0.5
"""How far (in units of the sensor's r_min) a reported trail may pass from an edge it claims."""


class Tick(_Ev):
    """Timer: losses by heartbeat timeout, queued joins and losses revised, end of mission.

    ``stall``: seconds the shell itself did not run just before ``t`` (its loop was starved,
    frozen or busy).  Heartbeats that queued behind a stall are not the robots' fault, so no
    robot is judged lost by timeout on a gap that began before ``t`` (:func:`heartbeat_age`)."""

    stall: float = 0.0


CoreEvent = Union[Started, Joined, Gone, Beat, Moved, Routed, RemoveRobot, AddRobots, IgnoreObjects, AddObjects,
                  Pause, Resume, Abort, Replan, Resumed, CutReported, Tick]
_COMMANDS = (RemoveRobot, AddRobots, IgnoreObjects, AddObjects, Pause, Resume, Abort, Replan)


# -------------------------------------------------------------------- actions


class Order(msgspec.Struct, frozen=True, kw_only=True):
    """One robot's assignment under ``plan_seq`` (the routing contract, see :func:`assigned_tour`).

    ``active`` False (no edges) stands the robot down: it drives to ``end_vertex``.
    ``finishing`` is the edge the core believes the robot is on (-1: at a vertex);
    ``turn_back`` True: drive back along it to ``start_vertex`` instead of finishing it.
    ``given`` is the walk itself when it is not a routing result (keep-or-revise)."""

    plan_seq: int
    robot: str
    edges: tuple[int, ...]
    start_vertex: int
    end_vertex: int
    graph_digest: str
    active: bool = True
    reason: str = ""
    ignored: tuple[str, ...] = ()
    inspected: tuple[int, ...] = ()
    polish: bool = True
    finishing: int = -1
    turn_back: bool = False
    given: tuple[tuple[int, int, int], ...] | None = None
    length: float = 0.0
    """Length of the predicted tour (from ``start_vertex``)."""


class _Act(msgspec.Struct, frozen=True, tag_field="action", tag=True):
    pass


class Publish(_Act):
    order: Order


class Republish(_Act):
    """Send ``robot``'s held order again (a frozen robot came back)."""

    robot: str


class SetControl(_Act):
    seq: int
    paused: bool


class Emit(_Act):
    kind: str
    robot: str = ""
    detail: str = ""
    plan_seq: int = 0
    robots: tuple[str, ...] = ()


class CommandReply(_Act):
    ok: bool
    command: str
    message: str


class GraphChanged(_Act):
    """The graph was rebuilt (add-object): serve the new one."""

    digest: str


class End(_Act):
    phase: str
    message: str


Action = Union[Publish, Republish, SetControl, Emit, CommandReply, GraphChanged, End]


# ---------------------------------------------------------------------- state


class RobotRecord:
    """What the core knows about one robot (copied on every step)."""

    __slots__ = ("name", "status", "token", "last_hb", "seen", "created", "state", "hb_plan_seq", "assigned_seq", "tour",
                 "group", "next_step", "on_leg", "vertex", "x", "y", "edges_done", "last_republish", "dropped", "predicted",
                 "jitter", "session", "held")

    def __init__(self, name: str, t: float, status: Member = Member.PENDING) -> None:
        self.name = name
        self.status = status
        self.token = False
        self.last_hb = t
        self.seen = False
        self.created = t
        self.state = "starting"
        self.hb_plan_seq = -1
        self.assigned_seq = -1
        self.tour: Tour | None = None
        self.group: tuple[int, ...] = ()
        self.next_step = 0
        self.on_leg: tuple[int, int, int, int, int] | None = None  # (edge, from, to, plan_seq, tour_index)
        self.vertex = -1
        self.x = 0.0
        self.y = 0.0
        self.edges_done: frozenset[int] = frozenset()
        self.last_republish = -math.inf
        self.dropped = 0
        self.predicted: Tour | None = None
        """The tour the core predicts for the order under ``assigned_seq`` (None: stand-down)."""
        self.jitter = 0.0
        """Decaying maximum of the gaps between its heartbeats (the timeout adapts to it)."""
        self.session = ""
        """Session id of the agent process this member is (the first one that heartbeats)."""
        self.held: dict[int, frozenset[int]] = {}
        """plan_seq -> required edges of the order it was given under that plan_seq."""

    def copy(self) -> "RobotRecord":
        new = RobotRecord.__new__(RobotRecord)
        for k in RobotRecord.__slots__:
            setattr(new, k, getattr(self, k))
        return new

    def fresh(self, now: float, timeout: float, since: float = -math.inf) -> bool:
        return self.token and now - max(self.last_hb, since) <= timeout


class CoreState:
    """The whole mission state; :func:`step` returns a new one and never changes its input
    (robot records are shared between states until a step writes one: it copies it first)."""

    def __init__(self, config: CoreConfig, mission: Mission, graph, net, sp, t: float) -> None:
        self.config = config
        self.mission = mission
        self.graph = graph
        self.net = net
        self.sp = sp
        self.digest = graph_digest(graph)
        self.required: frozenset[int] = frozenset(net.required)
        self.inspected: frozenset[int] = frozenset()
        self.ignored: tuple[str, ...] = ()
        self.plan_seq = 0
        self.graph_seq = 0
        """plan_seq from which the current graph holds (add-object): older edge ids mean another graph."""
        self.phase = "running"
        self.message = ""
        self.paused = False
        self.control_seq = 0
        self.pending_lost: frozenset[str] = frozenset()
        self.pending_join: tuple[str, ...] = ()
        self.grace_from = -math.inf
        """Time the shell last stalled (``Tick.stall``): heartbeat gaps are counted from here at most."""
        self.robots: dict[str, RobotRecord] = {}
        self.orders: dict[str, Order] = {}
        self.k = config.robots
        self.now = t
        self.started = t
        self.build = None
        """Optional ``build(mission) -> InspectionGraph`` for add-object (a cache: same result as
        ``planner.graph.build_graph``; ``simulate`` injects a memoising one)."""
        self.views = None
        """Optional ``views(graph, objects, sensor)`` for ``remap_state`` (a cache, as ``build``)."""
        self.detections: tuple[int, int, int] = (0, 0, 0)
        """Robot detections (added, duplicate, refused)."""

    def copy(self) -> "CoreState":
        s = copy.copy(self)
        s.robots = dict(self.robots)  # records are copied on write (_Ctx.w)
        s.orders = dict(self.orders)
        return s

    # read-only views used by the shell
    def uninspected_objects(self) -> list[str]:
        objs: set[str] = set()
        for e in self.required - self.inspected:
            objs.update(self.graph.edges[e].objects)
        return sorted(objs - set(self.ignored))

    def members(self) -> list[RobotRecord]:
        return [r for r in self.robots.values() if r.status in _IN_PLAN]

    def fingerprint(self) -> dict:
        """A comparable summary of the state (``log check``, a standby following the stream)."""
        return {
            "phase": self.phase, "plan_seq": self.plan_seq, "digest": self.digest, "required": sorted(self.required),
            "inspected": sorted(self.inspected), "ignored": list(self.ignored),
            "robots": {n: (r.status.value, r.assigned_seq, r.group) for n, r in sorted(self.robots.items())},
        }


def graph_digest(graph) -> str:
    """sha256 of the graph's canonical JSON (agents recompute it to verify the graph they fetched)."""
    return hashlib.sha256(_ENC.encode(graph)).hexdigest()


def graph_of_digest(mission: Mission, digest: str, *, graph_kind: str = "cover",
                    first: CoverName = "standard") -> tuple[CoverName, object] | None:
    """``(cover, graph)`` of ``mission`` whose :func:`graph_digest` is ``digest``, or None: the cover
    graph on ``first``, then on each other cover (``planner.cover_variants``), the paper's graph as
    is.  A graph seen on the bus (an agent's, a status's) names no cover: this finds it."""
    from planner.cover_variants import COVER_VARIANTS
    from planner.graph import build_graph

    covers = [first] + ([c for c in COVER_VARIANTS if c != first] if graph_kind == "cover" else [])
    for cover in covers:
        graph = build_graph(mission, graph=graph_kind, cover=cover)  # type: ignore[arg-type]
        if graph_digest(graph) == digest:
            return cover, graph  # type: ignore[return-value]
    return None


# -------------------------------------------------------------------- routing


def assigned_tour(net, sp, edges: Sequence[int], start_vertex: int, end_vertex: int, *, polish: bool,
                  given: Sequence[Sequence[int]] | None = None) -> Tour:
    """The tour an order means (Sections IV-A.2 - IV-A.4): the one routing function the core's
    prediction, ``simulate`` and the agents share.

    ``given``: the walk itself, as (edge, from, to) steps (keep-or-revise); otherwise
    ``planner.krpp.route`` of ``edges`` from ``start_vertex`` to ``end_vertex``.
    """
    from planner.krpp import route
    from planner.tour import tour_from_steps

    if given is not None:
        return tour_from_steps(net, start_vertex, end_vertex, [Step(int(e), int(a), int(b)) for e, a, b in given])
    return route(net, sp, [int(e) for e in edges], start_vertex, end_vertex, polish=polish)


def order_tour(net, sp, order: Order) -> Tour:
    """:func:`assigned_tour` of an order (a stand-down is the shortest way to its end)."""
    edges = order.edges if order.active else ()
    return assigned_tour(net, sp, edges, order.start_vertex, order.end_vertex, polish=order.polish, given=order.given)


# ---------------------------------------------------------------- transitions


class _Ctx:
    """One step's working copy and the actions it produces."""

    def __init__(self, state: CoreState, t: float) -> None:
        self.s = state.copy()
        self.s.now = max(state.now, t)
        self.out: list = []
        self._owned: set[str] = set()

    def w(self, name: str) -> RobotRecord:
        """Robot ``name``'s record, writable in this step (copied from the input state on first write)."""
        if name not in self._owned:
            self.s.robots[name] = self.s.robots[name].copy()
            self._owned.add(name)
        return self.s.robots[name]

    def new(self, rec: RobotRecord) -> RobotRecord:
        self.s.robots[rec.name] = rec
        self._owned.add(rec.name)
        return rec

    def emit(self, kind: str, robot: str = "", detail: str = "", robots: Sequence[str] = ()) -> None:
        self.out.append(Emit(kind, robot, detail, self.s.plan_seq, tuple(robots)))

    def publish(self, o: Order) -> None:
        o = msgspec.structs.replace(o, ignored=tuple(self.s.ignored))
        self.s.orders[o.robot] = o
        if o.robot in self.s.robots:
            r = self.w(o.robot)
            r.held = {**r.held, o.plan_seq: frozenset(o.edges)}
        self.out.append(Publish(o))

    def control(self, paused: bool) -> None:
        s = self.s
        s.paused = paused
        s.control_seq += 1
        self.out.append(SetControl(s.control_seq, paused))
        if s.phase in ("running", "paused"):
            s.phase = "paused" if paused else "running"

    def fail(self, why: str) -> None:
        s = self.s
        s.phase = "failed"
        s.message = why
        self.emit("failed", detail=f"{why}; uninspected objects: {', '.join(s.uninspected_objects()) or 'none'}")
        self.out.append(End("failed", why))


def start(event: Started, *, graph=None, net=None, sp=None, plan=None, solved=None) -> tuple[CoreState, list]:
    """The state after ``Started``: the initial plan (Section IV-A) and its orders, or (resume)
    an empty team waiting for :class:`Resumed`.  ``graph``/``net``/``sp`` may be given to reuse them;
    ``plan``, a plan handed in, driven as it is (each order carries its walk, as ``simulate`` does);
    ``solved``, exactly ``planner.krpp.solve(net, sp, k, method=...)`` of this config (e.g. from the
    cover choice, ``planner.cover_choice``), not solved again: the orders are the ones the core would
    make, each agent routes its own (a replay of the log solves it again and gets the same)."""
    from planner.network import network_from_graph, shortest_paths

    if graph is None:
        from planner.graph import build_graph

        graph = build_graph(event.mission, graph=event.config.graph_kind, cover=event.config.cover)
    if net is None:
        net = network_from_graph(graph)
    if sp is None:
        sp = shortest_paths(net)
    state = CoreState(event.config, event.mission, graph, net, sp, event.t)
    if event.resume:
        return state, []
    cx = _Ctx(state, event.t)
    _initial_plan(cx, plan, solved)
    return cx.s, cx.out


def step(state: CoreState, event) -> tuple[CoreState, list]:
    """Apply one event: ``(next state, actions)``.  ``state`` is not changed."""
    cx = _Ctx(state, event.t)
    match event:
        case Tick():
            _tick(cx, event)
        case Joined(robot=name):
            _liveliness(cx, name, True)
        case Gone(robot=name):
            _liveliness(cx, name, False)
        case Beat():
            _beat(cx, event)
        case Moved():
            _moved(cx, event)
        case Routed():
            _routed(cx, event)
        case Resumed():
            _resumed(cx, event)
        case CutReported():
            _cut_report(cx, event)
        case AddObjects(detected_by=robot) if robot:
            _detected(cx, event)
        case Started():
            raise ValueError("Started begins a mission: use start()")
        case _ if isinstance(event, _COMMANDS):
            _command(cx, event)
        case _:
            raise ValueError(f"not a core event: {type(event).__name__}")
    return cx.s, cx.out


def replay(events: Sequence, *, graph=None, net=None, sp=None, plan=None):
    """Run a recorded event stream (``Started`` first) through the core, yielding
    ``(event, state, actions)`` after each event (``plan``: as :func:`start`)."""
    it = iter(events)
    first = next(it, None)
    if not isinstance(first, Started):
        raise ValueError("an event log starts with Started")
    state, actions = start(first, graph=graph, net=net, sp=sp, plan=plan)
    yield first, state, actions
    for ev in it:
        state, actions = step(state, ev)
        yield ev, state, actions


# -- plan ----------------------------------------------------------------------


def _initial_plan(cx: _Ctx, plan=None, solved=None) -> None:
    from planner.krpp import solve

    s = cx.s
    cfg = s.config
    given = plan is not None and len(plan.tours) == s.k
    if not given:
        plan = solved if solved is not None and len(solved.tours) == s.k else solve(s.net, s.sp, s.k, method=cfg.method)
    names = [f"r{i + 1}" for i in range(s.k)]
    s.plan_seq = 1
    depot = s.graph.depot
    d = s.graph.vertices[depot]
    for name, tour, group in zip(names, plan.tours, plan.groups):
        r = cx.w(name) if name in s.robots else cx.new(RobotRecord(name, s.now))
        r.tour, r.group, r.assigned_seq, r.vertex = tour, tuple(group), 1, depot
        r.predicted = tour
        r.x, r.y = d.x, d.y
        # a plan handed in is driven as it is (its walk is in the order: the routing contract)
        walk = tuple((x.edge, x.start, x.end) for x in tour.steps) if given else None
        cx.publish(Order(plan_seq=1, robot=name, edges=tuple(group), start_vertex=depot, end_vertex=depot,
                         graph_digest=s.digest, reason="initial", polish=cfg.polish, given=walk, length=tour.length))
    cx.emit("planned", detail=f"{s.k} robots, {len(s.required)} required edges, max tour {plan.max_length:.1f}", robots=names)


def _robot_plan_input(s: CoreState, r: RobotRecord):
    """(Tour, TourProgress) of robot ``r`` for the revision, the edge it is finishing prepended."""
    from planner.revision import TourProgress

    tour = r.tour
    if r.on_leg is not None:
        edge, fr, to, seq, idx = r.on_leg
        if seq == r.assigned_seq and 0 <= idx < len(tour.steps) and tour.steps[idx].edge == edge:
            return tour, TourProgress(idx, 0.5)
        if 0 <= edge < len(s.net.edges):
            # finishing an edge of an older plan (or a bridge) before the current tour starts
            steps = tuple(tour.steps[r.next_step:])
            if not steps or steps[0].start == to:
                length = s.net.edges[edge].cost + sum(s.net.edges[x.edge].cost for x in steps)
                return Tour(fr, tour.end, (Step(edge, fr, to),) + steps, length), TourProgress(0, 0.5)
    return tour, TourProgress(min(r.next_step, len(tour.steps)), 0.0)


def _at_vertex(s: CoreState, r: RobotRecord) -> Tour:
    """An empty tour at the vertex where ``r`` is free (the end of the edge it is on)."""
    v = r.on_leg[2] if r.on_leg is not None else (r.vertex if r.vertex >= 0 else s.graph.depot)
    return Tour(v, v, (), 0.0)


def _input_problem(s: CoreState, tour: Tour, prog) -> str | None:
    from planner.tour import tour_problems

    probs = tour_problems(s.net, tour)
    if probs:
        return probs[0]
    if not 0 <= prog.step <= len(tour.steps):
        return f"progress step {prog.step} outside the tour (0..{len(tour.steps)})"
    return None


def _orders_from(cx: _Ctx, result, reason: str, inspected: tuple[int, ...] = ()) -> None:
    s = cx.s
    for rr in result.robots:
        r = cx.w(rr.robot)
        if r.status is Member.PENDING and rr.added:
            r.status = Member.ACTIVE if r.seen else Member.PENDING
        r.tour = rr.tour
        r.predicted = rr.tour
        r.group = tuple(rr.group)
        r.next_step = 0
        r.assigned_seq = s.plan_seq
        given = None if rr.routed else tuple((x.edge, x.start, x.end) for x in rr.tour.steps)
        cx.publish(Order(plan_seq=s.plan_seq, robot=r.name, edges=tuple(rr.group), start_vertex=rr.start,
                         end_vertex=s.graph.depot, graph_digest=s.digest, reason=reason, inspected=inspected,
                         polish=s.config.polish, finishing=-1 if rr.finishing is None else rr.finishing,
                         turn_back=rr.turned_back, given=given, length=rr.tour.length))


def _stand_down(cx: _Ctx, r: RobotRecord, reason: str, inspected: tuple[int, ...] = ()) -> None:
    s = cx.s
    r.assigned_seq = s.plan_seq
    r.predicted = None
    cx.publish(Order(plan_seq=s.plan_seq, robot=r.name, edges=(), start_vertex=max(r.vertex, 0), end_vertex=s.graph.depot,
                     graph_digest=s.digest, active=False, reason=reason, inspected=inspected, polish=s.config.polish))


def _revise(cx: _Ctx, *, lost: frozenset[str] = frozenset(), added: tuple[str, ...] = (), dropped: frozenset[int] = frozenset(),
            reason: str = "") -> bool:
    """Section V's revision and orders under plan_seq+1; False when the mission failed."""
    from planner.revision import AllLost, Changes, CurrentPlan, MissionState, TourProgress, RobotPlan, revise

    s = cx.s
    members = [r for r in s.members() if r.tour is not None]
    robots, progress = [], {}
    for r in members:
        tour, prog = _robot_plan_input(s, r)
        problem = _input_problem(s, tour, prog)
        if problem is not None:
            # the robot's reports do not make a walk: replan it from where it is free, and say so
            tour, prog = _at_vertex(s, r), TourProgress(0, 0.0)
            cx.emit("planner_error", robot=r.name, detail=f"inconsistent reports ({problem}); replanned from vertex {tour.start}")
        robots.append(RobotPlan(r.name, tour, r.group))
        progress[r.name] = prog
    names = {r.name for r in members}
    changes = Changes(lost=frozenset(lost) & names, added=tuple(a for a in added if a not in names), dropped=frozenset(dropped))
    def attempt(robots, progress):
        return revise(s.net, s.sp, CurrentPlan(tuple(robots), s.required), MissionState(progress, s.inspected & s.required),
                      changes, method=s.config.method, keep=s.config.keep)

    try:
        try:
            result = attempt(robots, progress)
        except Exception as exc:  # noqa: BLE001 - told, then one retry from the robots' vertices (not a loop)
            cx.emit("planner_error", detail=f"revision from the tours failed ({reason}): {type(exc).__name__}: {exc}; "
                                            "replanning every robot from its vertex")
            robots = [RobotPlan(rp.robot, _at_vertex(s, s.robots[rp.robot]), None) for rp in robots]
            result = attempt(robots, {rp.robot: TourProgress(0, 0.0) for rp in robots})
    except Exception as exc:  # noqa: BLE001 - a planner bug is reported and ends the mission, never retried in a loop
        s.plan_seq += 1
        for name in lost:
            r = cx.w(name)
            r.status = Member.REMOVED if r.status is Member.REMOVED else Member.LOST
            _stand_down(cx, r, r.status.value)
        cx.emit("planner_error", detail=f"revision failed ({reason}): {type(exc).__name__}: {exc}")
        cx.fail(f"planner error: {type(exc).__name__}: {exc}")
        return False
    s.plan_seq += 1
    s.required = result.required
    if isinstance(result, AllLost):
        for name in lost:
            r = cx.w(name)
            r.status = Member.REMOVED if r.status is Member.REMOVED else Member.LOST
        cx.fail(f"no robot left ({reason})")
        return False
    for name in sorted(lost):
        r = cx.w(name)
        if r.status is not Member.REMOVED:
            r.status = Member.LOST
        _stand_down(cx, r, r.status.value)
    _orders_from(cx, result, reason)
    cx.emit("replanned", detail=f"{reason}; plan_seq {s.plan_seq}; {len(result.remaining)} edges left",
            robots=[r.robot for r in result.robots])
    return True


def _revise_now(cx: _Ctx, **kwargs) -> bool:
    """Revise now, with the losses and joins already observed in the same revision."""
    s = cx.s
    lost = frozenset(kwargs.pop("lost", frozenset())) | s.pending_lost
    joins = tuple(s.pending_join)
    s.pending_lost, s.pending_join = frozenset(), ()
    ok = _revise(cx, lost=lost, added=joins, **kwargs)
    if ok:
        for n in joins:
            cx.w(n).status = Member.ACTIVE
    return ok


# -- registry ------------------------------------------------------------------


def _liveliness(cx: _Ctx, name: str, alive: bool) -> None:
    s = cx.s
    r = s.robots.get(name)
    if alive:
        if r is None or r.status is Member.REQUESTED:
            if s.phase in TERMINAL_PHASES or s.phase == "aborting":
                return
            # a new robot becomes a member once it also heartbeats (a bare token is not an agent)
            r = cx.new(RobotRecord(name, s.now, Member.JOINING))
            r.token = True
            return
        cx.w(name).token = True  # a member counts as joined at its first heartbeat
        return
    if r is None:
        return
    r = cx.w(name)
    r.token = False
    if s.phase in TERMINAL_PHASES:
        cx.emit("left", robot=name, detail=f"mission {s.phase}")  # agents exit on the final status: no loss
        return
    if r.status is Member.ACTIVE and _done_and_home(s, r):
        r.status = Member.LEFT
        cx.emit("left", robot=name, detail="home with nothing left")
        return
    if r.status in _IN_PLAN and name not in s.pending_lost:
        s.pending_lost = s.pending_lost | {name}
        cx.emit("lost", robot=name, detail="liveliness token dropped")


def _done_and_home(s: CoreState, r: RobotRecord) -> bool:
    """True when ``r`` holds the current plan, is home and none of its required edges is left."""
    return (r.state == "home" and r.hb_plan_seq >= r.assigned_seq and r.assigned_seq == s.plan_seq
            and not (set(r.group) & (s.required - s.inspected)))


def heartbeat_timeout(s: CoreState, r: RobotRecord) -> float:
    """The timeout for ``r``: the configured one, stretched to twice its observed heartbeat jitter
    (a loaded host delays beats without the agent being hung), at most three times the configured one."""
    to = s.config.heartbeat_timeout
    return min(3.0 * to, max(to, 2.0 * r.jitter))


def heartbeat_age(s: CoreState, r: RobotRecord, now: float) -> float:
    """Seconds of heartbeat silence that count against ``r`` at ``now``: a gap is counted from the
    last heartbeat, or from the end of the shell's last stall if that is later (``Tick.stall``)."""
    return now - max(r.last_hb, s.grace_from)


def _overdue(s: CoreState, r: RobotRecord, now: float) -> bool:
    return heartbeat_age(s, r, now) > heartbeat_timeout(s, r)


def tick_may_revise(s: CoreState, t: float) -> bool:
    """True when a :class:`Tick` at ``t`` may revise the plan (losses or joins to act on): the shell
    then steps it off its loop.  Never wrong the other way: a False tick only checks the end."""
    if s.phase in TERMINAL_PHASES:
        return False
    if s.pending_lost or s.pending_join:
        return True
    now = max(s.now, t)
    return any((r.status is Member.ACTIVE and _overdue(s, r, now))
               or (r.status is Member.PENDING and not r.seen and now - r.created > s.config.join_timeout)
               for r in s.robots.values())


def _beat(cx: _Ctx, ev: Beat) -> None:
    s = cx.s
    r = s.robots.get(ev.robot)
    if r is None or r.status is Member.REQUESTED:
        return
    if ev.session and r.session and ev.session != r.session:
        if r.fresh(s.now, heartbeat_timeout(s, r), s.grace_from):
            # one robot id, one live member: a second process with this id is refused, and told
            cx.emit("duplicate", robot=ev.robot, detail=f"session {ev.session} refused: {ev.robot} is session {r.session}")
            return
    r = cx.w(ev.robot)
    if ev.session:
        r.session = ev.session
    if r.seen:
        gap = ev.t - max(r.last_hb, s.grace_from)
        r.jitter = max(gap, 0.98 * r.jitter)
    r.last_hb = ev.t
    r.seen = True
    r.state = ev.state
    r.hb_plan_seq = ev.plan_seq
    r.dropped = ev.dropped
    if r.status is Member.JOINING and r.token and s.phase in ("running", "paused"):
        r.status = Member.PENDING
        s.pending_join = s.pending_join + (ev.robot,)
        _hold_if_paused(cx)
    elif r.status is Member.PENDING and r.token:
        r.status = Member.ACTIVE
        cx.emit("joined", robot=ev.robot)
        _hold_if_paused(cx)
    if r.status in (Member.LOST, Member.REMOVED, Member.STOOD_DOWN) and ev.plan_seq < r.assigned_seq and ev.t - r.last_republish > 1.0:
        r.last_republish = ev.t  # a frozen robot came back: tell it again to stand down
        if ev.robot in s.orders:
            cx.out.append(Republish(ev.robot))


def _hold_if_paused(cx: _Ctx) -> None:
    """A robot joining during a pause must hold too: the hold is sent again, under a new seq so that
    robots already holding take it as news, not as a stale duplicate."""
    s = cx.s
    if s.paused:
        s.control_seq += 1
        cx.out.append(SetControl(s.control_seq, True))


def _moved(cx: _Ctx, ev: Moved) -> None:
    s = cx.s
    r = s.robots.get(ev.robot)
    if r is None or ev.plan_seq < s.graph_seq:
        return  # edge ids of the graph before add-object
    r = cx.w(ev.robot)
    # credit only edges the robot was given, by an order under a plan_seq it was actually issued
    # (a report under a plan_seq never issued to it, or naming edges it never held, credits nothing)
    held = frozenset().union(*(g for q, g in r.held.items() if s.graph_seq <= q <= ev.plan_seq)) if ev.plan_seq in r.held else frozenset()
    new = {e for e in ev.edges_done if e in held and 0 <= e < len(s.net.edges) and s.net.edges[e].required}
    r.edges_done = r.edges_done | new
    fresh = frozenset(new - s.inspected)
    s.inspected = s.inspected | new
    r.x, r.y = ev.x, ev.y
    if ev.plan_seq < r.assigned_seq:
        if r.status not in _IN_PLAN:
            _revise_away(cx, ev.robot, fresh)  # a robot revised away (lost: a partition) reports work of its old plan
        return
    if ev.event == "start":
        r.on_leg = (ev.edge, ev.from_vertex, ev.to_vertex, ev.plan_seq, ev.tour_index)
    else:
        r.on_leg = None
        r.vertex = ev.to_vertex
        if ev.tour_index >= 0:
            r.next_step = ev.tour_index + 1


def _routed(cx: _Ctx, ev: Routed) -> None:
    s = cx.s
    r = s.robots.get(ev.robot)
    if r is None or ev.plan_seq != r.assigned_seq or r.status is not Member.ACTIVE and r.status is not Member.PENDING:
        return
    vs = ev.vertices
    if len(vs) != len(ev.edges) + 1 or any(not 0 <= e < len(s.net.edges) for e in ev.edges):
        cx.emit("tour_mismatch", robot=ev.robot, detail=f"plan_seq {ev.plan_seq}: the reported tour is not a walk")
        return
    steps = tuple(Step(e, vs[i], vs[i + 1]) for i, e in enumerate(ev.edges))
    reported = Tour(ev.start, ev.end, steps, ev.length)
    p = r.predicted
    if p is not None and (p.start, p.end, p.steps, p.length) != (reported.start, reported.end, reported.steps, reported.length):
        cx.emit("tour_mismatch", robot=ev.robot,
                detail=f"plan_seq {ev.plan_seq}: drives {ev.length!r} from {ev.start} over {len(steps)} steps, "
                       f"predicted {p.length!r} from {p.start} over {len(p.steps)}")
    r = cx.w(ev.robot)
    r.tour = reported
    r.next_step = 0


# -- partitions ----------------------------------------------------------------


def cut_credit(s: CoreState, ev: CutReported) -> tuple[frozenset[int], list[str]]:
    """The edges of ``ev`` that robot ``ev.robot`` genuinely inspected while cut, and why the
    others are refused (see :class:`CutReported` for the rule)."""
    from shapely import LineString, Point

    r = s.robots.get(ev.robot)
    if r is None or r.status in (Member.REQUESTED, Member.JOINING):
        return frozenset(), [f"{ev.robot} is not a member"]
    if ev.session and r.session and ev.session != r.session:
        return frozenset(), [f"session {ev.session} is not {ev.robot}'s ({r.session})"]
    if ev.plan_seq < s.graph_seq or ev.plan_seq not in r.held:
        return frozenset(), [f"plan_seq {ev.plan_seq} was never issued to {ev.robot} on this graph"]
    held = r.held[ev.plan_seq]
    pts = [p for p in ev.trail if len(p) == 2 and all(math.isfinite(c) for c in p)]
    trail = LineString(pts) if len(pts) >= 2 else (Point(pts[0]) if pts else None)
    tol = CUT_TRAIL_TOLERANCE * s.mission.sensor.r_min
    m = len(s.net.edges)
    ok: set[int] = set()
    why: list[str] = []
    prev = None
    for e, a, b in ev.steps:
        walk = prev is None or a == prev
        prev = b
        if not 0 <= e < m or {a, b} != {s.graph.edges[e].u, s.graph.edges[e].v}:
            why.append(f"step ({e}, {a}, {b}) is not an edge of the graph")
            prev = None
            continue
        if not s.net.edges[e].required or e not in held:
            continue  # driving other edges (connections, others' edges on the way) credits nothing
        if not walk:
            why.append(f"edge {e}: the steps do not make a walk")
            continue
        wps = s.graph.edges[e].waypoints
        probe = [wps[0], wps[len(wps) // 2], wps[-1]] if wps else []
        if trail is None or any(trail.distance(Point(p)) > tol for p in probe):
            why.append(f"edge {e}: the trail does not pass along it")
            continue
        ok.add(e)
    return frozenset(ok), why


def _cut_report(cx: _Ctx, ev: CutReported) -> None:
    s = cx.s
    credited, why = cut_credit(s, ev)
    if why:
        cx.emit("credit_refused", robot=ev.robot, detail=f"plan_seq {ev.plan_seq}: " + "; ".join(why))
    if ev.robot not in s.robots or s.robots[ev.robot].status in (Member.REQUESTED, Member.JOINING):
        return
    if ev.session and s.robots[ev.robot].session and ev.session != s.robots[ev.robot].session:
        return
    new = credited - s.inspected
    r = cx.w(ev.robot)
    r.edges_done = r.edges_done | credited
    s.inspected = s.inspected | credited
    if credited:
        cx.emit("credited", robot=ev.robot,
                detail=f"{len(credited)} edges inspected out of contact under plan_seq {ev.plan_seq}"
                       f" ({len(new)} new): {' '.join(map(str, sorted(credited)))}")
    if s.phase not in ("running", "paused"):
        return
    n_v = len(s.graph.vertices)
    if r.status in (Member.LOST, Member.STOOD_DOWN) and r.token and ev.plan_seq in r.held and 0 <= ev.vertex < n_v:
        # back from a partition: a member again, free at the vertex it reports (Section V from there)
        e, a, b = ev.on
        r.status = Member.ACTIVE
        # the report is the robot speaking: its heartbeat silence ends here, not at its next beat
        # (which may still be queued behind the report; a tick between them must not lose it again)
        r.last_hb = max(r.last_hb, ev.t)
        r.vertex, r.next_step, r.group = ev.vertex, 0, ()
        r.tour = Tour(ev.vertex, ev.vertex, (), 0.0)
        r.on_leg = (e, a, b, ev.plan_seq, -1) if 0 <= e < len(s.net.edges) and b == ev.vertex else None
        s.pending_lost = s.pending_lost - {ev.robot}
        cx.emit("rejoined", robot=ev.robot, detail=f"back from a partition at vertex {ev.vertex}")
        _revise_now(cx, reason=f"{ev.robot} rejoined")
        return
    _revise_away(cx, ev.robot, new)


def _revise_away(cx: _Ctx, robot: str, new: frozenset[int]) -> None:
    """Edges just credited to ``robot`` that another member still holds are revised away from it
    (they are not driven again); nothing to do when nobody else holds them."""
    s = cx.s
    others = {x for o in s.members() if o.name != robot for x in o.group}
    if new & others and s.phase in ("running", "paused"):
        _revise_now(cx, reason=f"{robot} inspected {len(new & others)} of others' edges out of contact")


# -- tick ----------------------------------------------------------------------


def _tick(cx: _Ctx, ev: Tick) -> None:
    s = cx.s
    now = s.now
    if ev.stall > 0.0:
        s.grace_from = max(s.grace_from, ev.t)
    if s.phase in TERMINAL_PHASES:
        s.pending_lost, s.pending_join = frozenset(), ()
        return
    for r in s.robots.values():
        if r.status is Member.ACTIVE and r.name not in s.pending_lost and _overdue(s, r, now):
            s.pending_lost = s.pending_lost | {r.name}
            cx.emit("lost", robot=r.name, detail=f"no heartbeat for {now - r.last_hb:.2f} s")
        elif r.status is Member.PENDING and not r.seen and now - r.created > s.config.join_timeout:
            s.pending_lost = s.pending_lost | {r.name}
            cx.emit("lost", robot=r.name, detail="never joined")
    _flush_changes(cx)
    if s.phase not in TERMINAL_PHASES:
        _check_end(cx)


def _flush_changes(cx: _Ctx) -> None:
    s = cx.s
    if not s.pending_lost and not s.pending_join:
        return
    lost = set(s.pending_lost)
    joins = [n for n in s.pending_join if n not in lost]
    s.pending_lost, s.pending_join = frozenset(), ()
    for n in joins:
        cx.emit("joined", robot=n, detail="new member")
    if s.phase == "aborting":
        for n in lost:
            cx.w(n).status = Member.LOST
        return
    why = ("lost " + ", ".join(sorted(lost)) if lost else "") + ("; " if lost and joins else "") + ("joined " + ", ".join(joins) if joins else "")
    if _revise(cx, lost=frozenset(lost), added=tuple(joins), reason=why):
        for n in joins:
            cx.w(n).status = Member.ACTIVE


def _check_end(cx: _Ctx) -> None:
    s = cx.s
    if s.phase not in ("running", "aborting", "paused"):
        return
    alive = [r for r in s.robots.values() if r.fresh(s.now, heartbeat_timeout(s, r), s.grace_from)]
    home = all(r.state == "home" and r.hb_plan_seq >= r.assigned_seq for r in alive)
    if s.phase == "aborting":
        if home:
            s.phase, s.message = "aborted", "aborted by the operator"
            cx.emit("aborted", detail=f"uninspected objects: {', '.join(s.uninspected_objects()) or 'none'}")
            cx.out.append(End("aborted", s.message))
        return
    members = [r for r in s.robots.values() if r.status is Member.ACTIVE]
    if (s.phase == "running" and s.required <= s.inspected and home
            and (members or any(r.status is Member.LEFT for r in s.robots.values()))):
        s.phase, s.message = "finished", "every required edge inspected, every robot home"
        cx.emit("finished", detail=f"{len(s.required)} required edges inspected")
        cx.out.append(End("finished", s.message))


# -- commands ------------------------------------------------------------------


def _command(cx: _Ctx, ev) -> None:
    s = cx.s
    name = type(ev).__name__
    names = {"RemoveRobot": "RobotRemove", "AddRobots": "RobotAdd", "IgnoreObjects": "Ignore", "AddObjects": "AddObject"}
    wire = names.get(name, name)
    if s.phase in TERMINAL_PHASES:
        ok, message = False, f"the mission is over ({s.phase})"
    else:
        ok, message = _handle(cx, ev)
    cx.out.append(CommandReply(ok, wire, message))
    cx.emit("command", detail=f"{wire}: {message}")


def _handle(cx: _Ctx, ev) -> tuple[bool, str]:
    s = cx.s
    match ev:
        case RemoveRobot(robot=robot):
            r = s.robots.get(robot)
            if r is None or r.status not in _IN_PLAN:
                members = ", ".join(sorted((x.name for x in s.members()), key=robot_order))
                return False, f"robot {robot!r} is not in the plan (members: {members or 'none'})"
            cx.w(robot).status = Member.REMOVED
            ok = _revise_now(cx, lost=frozenset({robot}), reason=f"removed {robot}")
            return ok, f"{robot} retasked home; plan_seq {s.plan_seq}"
        case AddRobots(count=count):
            if count < 1 or count > 100:
                return False, f"count must be 1..100 (got {count})"
            names, i = [], 1
            while len(names) < count:
                n = f"r{i}"
                if n not in s.robots:
                    names.append(n)
                    # reserved: the next `robot add` must not name it again before its agent is up
                    cx.new(RobotRecord(n, s.now, Member.REQUESTED))
                i += 1
            cx.emit("spawn", detail=f"{count} new agents requested", robots=names)
            return True, f"accepting {', '.join(names)}; under `start` they are spawned, otherwise run `bcov-mission agent NAME --connect ...`"
        case IgnoreObjects(ids=ids):
            known = {o.id for o in s.mission.objects}
            bad = [i for i in ids if i not in known]
            if bad:
                return False, f"unknown object id(s): {', '.join(bad)}"
            s.ignored = s.ignored + tuple(i for i in dict.fromkeys(ids) if i not in s.ignored)
            ign = set(s.ignored)
            dropped = frozenset(e.id for e in s.graph.edges
                                if e.required and e.id in s.required and e.objects and set(e.objects) <= ign)
            ok = _revise_now(cx, dropped=dropped, reason=f"ignore {', '.join(ids)}")
            return ok, f"ignoring {', '.join(ids)}: {len(dropped)} required edges dropped; plan_seq {s.plan_seq}"
        case AddObjects(objects=objects):
            return _add_objects(cx, list(objects))
        case Pause():
            cx.control(True)
            return True, "paused: robots hold position"
        case Resume():
            cx.control(False)
            return True, "resumed"
        case Abort():
            s.phase = "aborting"
            s.plan_seq += 1
            for r in [cx.w(x.name) for x in s.members()]:
                r.assigned_seq = s.plan_seq
                r.predicted = None
                cx.publish(Order(plan_seq=s.plan_seq, robot=r.name, edges=(), start_vertex=max(r.vertex, 0),
                                 end_vertex=s.graph.depot, graph_digest=s.digest, reason="abort", polish=s.config.polish))
            if s.paused:
                cx.control(False)
            s.phase = "aborting"
            return True, f"aborting: every robot returns to the depot; plan_seq {s.plan_seq}"
        case Replan():
            ok = _revise_now(cx, reason="operator replan")
            return ok, f"replanned; plan_seq {s.plan_seq}"
    return False, "unknown command"  # pragma: no cover - _COMMANDS is matched above


def _add_objects(cx: _Ctx, objects: list) -> tuple[bool, str]:
    """Beyond the paper: rebuild the graph with new objects and revise from the robots' positions."""
    from planner.errors import PlannerError
    from planner.graph import build_graph
    from planner.mission import check_new_objects
    from planner.network import network_from_graph, shortest_paths
    from planner.revision import AllLost, Changes, CurrentPlan, MissionState, TourProgress, RobotPlan, nearest_free_vertex, remap_state, revise
    from planner.shapes import enters, shapes_of

    s = cx.s
    try:
        check_new_objects(s.mission, objects, "add-object")
    except PlannerError as exc:
        return False, str(exc)
    old_graph = s.graph
    mission = msgspec.structs.replace(s.mission, objects=list(s.mission.objects) + objects)
    graph = s.build(mission) if s.build is not None else build_graph(mission, graph=s.config.graph_kind, cover=s.config.cover)
    # what has been driven: every inspected edge, plus the edges live robots are finishing
    paths = [list(old_graph.edges[e].waypoints) for e in sorted(s.inspected)]
    ends: dict[str, tuple[float, float]] = {}
    new_shapes = shapes_of(objects)
    # losses and joins observed at the same time are folded into this revision (as _revise_now)
    lost, joins = set(s.pending_lost), tuple(n for n in s.pending_join if n not in s.pending_lost)
    s.pending_lost, s.pending_join = frozenset(), ()
    for name in sorted(lost):
        if s.robots[name].status in _IN_PLAN:
            cx.w(name).status = Member.LOST
    old_next: dict[str, int | None] = {}
    for r in s.robots.values():
        if r.status not in (Member.ACTIVE, Member.REMOVED):
            continue  # (removed robots drive home: they get the way home in the new graph)
        old_next[r.name] = _next_group_edge(s, r)
        if r.on_leg is not None and 0 <= r.on_leg[0] < len(old_graph.edges):
            e = old_graph.edges[r.on_leg[0]]
            if enters(list(e.waypoints), new_shapes):
                # the agent turns back (or stops) rather than drive into the new object: not driven
                v = old_graph.vertices[r.on_leg[1]]
            else:
                paths.append(list(e.waypoints))
                v = old_graph.vertices[r.on_leg[2]]
        else:
            v = old_graph.vertices[r.vertex if r.vertex >= 0 else old_graph.depot]
        ends[r.name] = (v.x, v.y)
    s.mission = mission
    s.graph = graph
    s.net = network_from_graph(graph)
    s.sp = shortest_paths(s.net)
    s.digest = graph_digest(graph)
    cx.out.append(GraphChanged(s.digest))
    ign = set(s.ignored)
    # every object blocks sight lines, ignored ones are not asked to be inspected (planner.revision.remap_state)
    views = s.views(graph, list(mission.objects), mission.sensor) if s.views is not None else None
    inspected = frozenset(remap_state(graph, list(mission.objects), mission.sensor, paths, ignored=frozenset(ign), views=views))
    shapes = shapes_of(mission.objects)
    s.required = frozenset(e.id for e in graph.edges if e.required and not (e.objects and set(e.objects) <= ign))
    s.inspected = inspected
    robots, progress, homing = [], {}, []
    for name, pt in ends.items():
        v = nearest_free_vertex(graph, pt, shapes)
        r = cx.w(name)
        if v is None:
            # no vertex of the new graph in a free straight line: it cannot rejoin the mission
            r.status, r.on_leg, r.tour = Member.LOST, None, None
            cx.emit("stranded", robot=name, detail=f"no vertex of the new graph in a free straight line from ({pt[0]:.1f}, {pt[1]:.1f})")
            continue
        r.vertex, r.on_leg, r.next_step = v, None, 0
        r.tour = Tour(v, v, (), 0.0)
        if r.status is Member.REMOVED:
            homing.append(r)
            continue
        # its next edge to serve, matched in the new graph, stays its representative (Section V-2)
        robots.append(RobotPlan(name, r.tour, None, _match_edge(old_graph, graph, old_next.get(name), mission.sensor.r_min)))
        progress[name] = TourProgress(0, 0.0)
    s.plan_seq += 1
    s.graph_seq = s.plan_seq
    try:
        result = revise(s.net, s.sp, CurrentPlan(tuple(robots), s.required), MissionState(progress, inspected & s.required),
                        Changes(added=joins), method=s.config.method, keep=s.config.keep)
    except Exception as exc:  # noqa: BLE001 - reported, never retried
        cx.emit("planner_error", detail=f"revision after add-object failed: {type(exc).__name__}: {exc}")
        cx.fail(f"planner error: {type(exc).__name__}: {exc}")
        return False, f"planner error: {exc}"
    if isinstance(result, AllLost):
        cx.fail("no robot left")
        return False, "no robot left"
    _orders_from(cx, result, "add-object", inspected=tuple(sorted(inspected)))
    for n in joins:
        cx.w(n).status = Member.ACTIVE
    for r in homing:
        _stand_down(cx, r, "removed", inspected=tuple(sorted(inspected)))
    for name in [n for n, r in s.robots.items() if r.status in (Member.LOST, Member.REMOVED)]:
        cx.w(name).status = Member.STOOD_DOWN
    ids = ", ".join(o.id for o in objects)
    cx.emit("replanned", detail=f"added {ids}; new graph {len(graph.vertices)} vertices; plan_seq {s.plan_seq}",
            robots=[rr.robot for rr in result.robots])
    return True, (f"added {ids}: graph rebuilt ({len(graph.edges)} edges), {len(s.required - s.inspected)} required edges left; "
                  f"plan_seq {s.plan_seq}")


def _next_group_edge(s: CoreState, r: RobotRecord) -> int | None:
    """The next edge of ``r``'s group it would serve (V-2), not the one it is finishing, not yet inspected."""
    if r.tour is None:
        return None
    mine = set(r.group)
    finishing = r.on_leg[0] if r.on_leg is not None else None
    for st in r.tour.steps[r.next_step:]:
        if st.edge == finishing:
            finishing = None
            continue
        if st.edge in mine and st.edge not in s.inspected:
            return st.edge
    return None


def _match_edge(old_graph, new_graph, eid: int | None, tol: float) -> int | None:
    """The required edge of the rebuilt graph that is the old edge ``eid`` (same objects, end
    points within ``tol``), if any."""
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


def _detected(cx: _Ctx, ev: AddObjects) -> None:
    """Beyond the paper (its Section VII): a robot saw an object the plan does not hold."""
    from planner.schema import MAX_MAGNITUDE
    from planner.shapes import shape_of

    s = cx.s
    added, dup, refused = s.detections
    known = {o.id: o for o in s.mission.objects}
    for obj in ev.objects:
        old = known.get(obj.id)
        if old is not None and shape_of(old).intersects(shape_of(obj)):
            dup += 1  # seen again, or by another robot: it is in the plan already
            continue
        far = next((c for p in obj.polygon or () for c in p if not abs(c) <= MAX_MAGNITUDE), None)
        if s.phase not in ("running", "paused"):
            ok, message = False, f"the mission is {s.phase}"
        elif far is not None:
            ok, message = False, f"outline coordinate {far:g} is not a number of at most {MAX_MAGNITUDE:g} in magnitude"
        else:
            ok, message = _add_objects(cx, [obj])
        if ok:
            added += 1
            known[obj.id] = obj
            cx.emit("detected", robot=ev.detected_by, detail=f"{obj.id}: {message}")
        else:
            refused += 1
            cx.emit("detection_refused", robot=ev.detected_by, detail=f"{obj.id}: {message}")
    s.detections = (added, dup, refused)


# -- resume --------------------------------------------------------------------


def _resumed(cx: _Ctx, ev: Resumed) -> None:
    """``--resume``: the state rebuilt from the agents' reports, then revised."""
    s = cx.s
    states = {a.robot: a for a in ev.agents}
    _recover_changes(cx, states)
    now = s.now
    m = len(s.net.edges)
    for st in states.values():
        r = cx.w(st.robot) if st.robot in s.robots else cx.new(RobotRecord(st.robot, now))
        r.seen, r.token, r.last_hb, r.state = True, True, now, st.state
        r.x, r.y, r.edges_done = st.x, st.y, frozenset(st.edges_done)
        s.inspected = s.inspected | {e for e in st.edges_done if 0 <= e < m}
        if st.graph_digest == s.digest:
            s.inspected = s.inspected | {e for e in st.inspected if 0 <= e < m}
        s.plan_seq = max(s.plan_seq, st.plan_seq)
        r.assigned_seq = st.plan_seq
        r.vertex = st.to_vertex
        if st.graph_digest != s.digest:
            r.status = Member.STOOD_DOWN
            continue
        steps = tuple(Step(e, a, b) for e, a, b in st.steps if 0 <= e < m)
        first = steps[0].start if steps else st.to_vertex
        end = st.end_vertex if st.end_vertex >= 0 else s.graph.depot
        if not steps:
            end = first
        r.tour = Tour(first, end, steps, sum(s.net.edges[x.edge].cost for x in steps))
        r.group = tuple(st.assigned)
        r.held = {**r.held, st.plan_seq: frozenset(st.assigned) | frozenset(st.edges_done)}
        r.next_step = 0
        r.on_leg = (steps[0].edge, steps[0].start, steps[0].end, st.plan_seq, 0) if (st.on_edge and steps) else None
        r.status = Member.ACTIVE if st.active else Member.STOOD_DOWN
    s.k = len(s.robots)
    cx.emit("resumed", detail=f"{len(states)} agents, plan_seq {s.plan_seq}, {len(s.inspected & s.required)}/{len(s.required)} edges inspected",
            robots=sorted(states))
    if not any(r.status is Member.ACTIVE for r in s.robots.values()):
        if s.required <= s.inspected:
            s.phase = "finished"
            cx.out.append(End("finished", "nothing left on resume"))
        else:
            cx.fail("no active robot found on resume")
        return
    _revise(cx, reason="resume")


def _recover_changes(cx: _Ctx, states: dict[str, AgentReport]) -> None:
    """Objects added and ignored by the operator, as the agent holding the newest plan knows them."""
    from planner.network import network_from_graph, shortest_paths

    s = cx.s
    if not states:
        return
    best = max(states.values(), key=lambda st: (st.plan_seq, st.robot))
    if best.graph_digest != s.digest and best.objects:
        mission = msgspec.structs.replace(s.mission, objects=list(best.objects))
        # the agents' graph may be on another cover than this supervisor's (the one the killed
        # supervisor chose, planner.cover_choice): ours first, then the others
        try:
            found = graph_of_digest(mission, best.graph_digest, graph_kind=s.config.graph_kind, first=s.config.cover)
        except Exception as exc:  # noqa: BLE001 - a bad report must not stop the resume
            found = None
            cx.emit("planner_error", detail=f"resume: cannot rebuild the graph the agents hold ({exc!r})")
        else:
            if found is None:
                cx.emit("planner_error", detail="resume: the agents' objects do not rebuild their graph (digest differs); keeping the mission file's")
        if found is not None:
            cover, graph = found
            s.config = msgspec.structs.replace(s.config, cover=cover)  # later rebuilds (add-object) on it too
            s.mission, s.graph = mission, graph
            s.net = network_from_graph(graph)
            s.sp = shortest_paths(s.net)
            s.digest = best.graph_digest
            cx.out.append(GraphChanged(s.digest))
            s.graph_seq = min(st.plan_seq for st in states.values() if st.graph_digest == best.graph_digest)
    known = {o.id for o in s.mission.objects}
    s.ignored = tuple(i for i in best.ignored if i in known)
    ign = set(s.ignored)
    s.required = frozenset(e.id for e in s.graph.edges if e.required and not (e.objects and set(e.objects) <= ign))
