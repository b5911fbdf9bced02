"""One robot's agent process (Williams & Burdick ICRA 2006, Sections IV-A.2-4, IV-B, V).

The supervisor only partitions; the agent computes its own tour from its
assignment (connect -> postman -> refine, ``planner.krpp.route``) starting at
the vertex where it is free again (the end of the edge it is driving, V-3), and
drives it behind the robot seam of ``agents.robot`` (given to the constructor).
The routing contract (``planner.mission_core.assigned_tour``): its TourReport is
the supervisor's prediction.  The parts: ``agents.legs`` (the leg follower),
``agents.proximity`` (Section IV-B: within the radius the robot with the larger
remaining distance goes first, the others wait, still heartbeating) and
``agents.avoidance`` (never drive into an added object).

Lifecycle (py_trees ``Behaviour`` style): the constructor does no IO,
``setup()`` connects and fails fast, ``step()`` advances one tick and returns
an :class:`AgentStatus`, ``shutdown()`` releases everything.
"""

from __future__ import annotations

import contextlib
import enum
import math
import queue
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import msgspec

from agents.avoidance import clear_of_objects, free_start
from agents.legs import Leg, LegFollower, edge_leg, polyline_length
from agents.proximity import MOVING as _MOVING
from agents.proximity import ProximityPolicy
from agents.proximity import goes_first as _goes_first  # noqa: F401 - the priority rule, as tests name it
from agents.robot import PointRobot, Robot
from executive import bus as busmod
from executive.messages import (
    AgentState,
    Assignment,
    Control,
    CutReport,
    DropCounter,
    GraphMessage,
    Heartbeat,
    MissionStatus,
    Pose,
    Progress,
    TourReport,
    decode,
    encode,
    graph_digest,
)

__all__ = ["AgentConfig", "AgentStatus", "Agent", "AgentSetupError", "Leg", "main"]

class AgentSetupError(Exception):
    """The agent could not connect, find its mission or fetch a valid graph."""


class AgentStatus(enum.Enum):
    RUNNING = "running"
    SUCCESS = "success"
    FAILURE = "failure"


@dataclass
class AgentConfig:
    robot: str
    connect: list[str] = field(default_factory=lambda: [busmod.DEFAULT_ENDPOINT])
    zenoh_config: str | None = None
    mission: str | None = None
    """Mission name; None: discovered from the supervisor's liveliness token."""
    time_scale: float = 1.0
    proximity: float | None = None
    """Proximity radius (Section IV-B); None: the supervisor's suggestion; 0 disables."""
    rate: float = 50.0
    """Control ticks per second."""
    publish_hz: float = 10.0
    """Heartbeat and pose rate."""
    setup_timeout: float = 10.0
    max_wait: float = 15.0
    """Longest proximity wait, in mission seconds (divided by the time scale)."""
    resync_gap: float = 0.5
    """A tick gap longer than this (s) means the process was frozen: re-fetch the assignment first."""
    ros2: Any = None
    """executive.ros2.Ros2Options: also publish pose, path and tf as ROS 2 topics."""
    world: list = field(default_factory=list)
    """Ground truth of the simulation (``--world``): objects the sensor detects (``agents.sensor``)."""
    hang_limit: float = 1.0
    """The heartbeat thread stays silent once the control loop has not ticked for this long (s),
    unless the loop is routing: a hung agent must still look hung."""
    route_limit: float = 60.0
    """Longest routing (s) the heartbeat thread covers for."""
    contact_timeout: float = 1.0
    """No supervisor status (2 Hz) for this long (s): out of contact (a partition).  It drives on,
    keeps what it finishes and where it drives, and reports them when contact is back (CutReport)."""


class _Adoption:
    """What adopting an assignment will change (built by ``Agent._route``, applied by ``Agent._commit``)."""

    def __init__(self) -> None:
        self.tour = None
        self.legs: list[Leg] = []
        self.n_keep = 0
        self.restart_leg = False
        self.stop = False
        self.reset_done = False


class Agent:
    """The agent of robot ``config.robot``; tests may inject ``graph`` to skip the bus."""

    def __init__(self, config: AgentConfig, robot: Robot | None = None) -> None:
        """``robot``: the robot seam (``agents.robot.Robot``); None: a ``PointRobot`` at the depot of the graph."""
        self.config = config
        self.robot_id = config.robot
        self.drops = DropCounter()
        self.plan_seq = -1
        self.epoch = 0
        """The highest supervisor epoch seen: orders, holds and final statuses of older epochs are ignored."""
        self.assignment: Assignment | None = None
        self.active = True
        self.state = "starting"
        self.graph = None
        self.net = None
        self.sp = None
        self.digest = ""
        self.speed = 1.0
        self.proximity = config.proximity if config.proximity is not None else 0.0
        self.robot: Robot | None = robot
        self.vertex = -1
        self.follower = LegFollower()
        self.edges_done: set[int] = set()
        self.tour_vertices: list[int] = []
        self.tour_edges: list[int] = []
        self.paused = False
        self.control_seq = -1
        self.mission_over = False
        self.mission_over_at = 0.0
        self.policy = ProximityPolicy(self.robot_id)
        self.outbox: list[tuple[str, Any]] = []
        """(channel, message) published when no session is open (unit tests)."""
        self._inbox: queue.SimpleQueue = queue.SimpleQueue()
        self._session = None
        self._ks: busmod.KeySpace | None = None
        self._pubs: dict[str, Any] = {}
        self._last_tour: bytes | None = None
        """The last TourReport, encoded: the answer to a tour query (a recorder or view started late)."""
        self._stack = contextlib.ExitStack()
        self._last_tick: float | None = None
        self._next_pub = 0.0
        self._hb_seq = 0
        self._lock = threading.Lock()
        self._pending: Assignment | None = None
        self.objects: list = []
        """Site objects of the graph held (GraphMessage.objects)."""
        self.ignored: list[str] = []
        """Object ids ignored by the operator (from the newest assignment)."""
        self._shapes = None
        self.inspected_before: list[int] = []
        """Edges of the held graph inspected before it replaced the previous one (Assignment.inspected)."""
        self.r_max = 0.0
        if config.world:
            from agents.sensor import WorldSensor

            self.sensor: Any = WorldSensor(config.world)
        else:
            self.sensor = None
        self.session_id = ""
        """Zenoh session id, carried by every heartbeat (one robot id, one live member)."""
        self._routing_since: float | None = None
        self._hb_thread: threading.Thread | None = None
        self._hb_stop = threading.Event()
        self._end_claim = False
        self._graph_fetched = -math.inf
        self._end_checked = -math.inf
        self._contact_at: float | None = None
        """When the last supervisor status came (monotonic); None before the first."""
        self._out_of_contact = False
        self._reported = False
        """A CutReport was made since the last supervisor status."""
        self._plan_record = self._new_plan_record()
        self._cut_report: CutReport | None = None
        self._cut_sends: list[float] = []
        self.cuts = 0

    # the leg follower's position in the walk, and the proximity policy's peers
    legs = property(lambda self: self.follower.legs)
    leg_i = property(lambda self: self.follower.leg_i)
    on_leg = property(lambda self: self.follower.on_leg)
    wp_i = property(lambda self: self.follower.wp_i)
    peers = property(lambda self: self.policy.peers)

    # ------------------------------------------------------------------ setup
    def setup(self, session: Any = None) -> None:
        """Connect, find the mission, declare the token, fetch the graph and the assignment.
        ``session``: an open Zenoh session shared with other agents (``agents.fleet``); the
        agent declares on it and never closes it."""
        import zenoh

        cfg = self.config
        from executive.security import explain_open_failure, redact

        if session is not None:
            self._session = session
        else:
            try:
                zconf = busmod.make_config(mode="client", endpoints=cfg.connect, config_file=cfg.zenoh_config)
            except Exception as exc:  # zenoh raises ZError
                raise AgentSetupError(f"bad Zenoh config {cfg.zenoh_config}: {redact(str(exc))}") from None
            try:
                self._session = self._stack.enter_context(zenoh.open(zconf))
            except Exception as exc:  # zenoh raises ZError
                raise AgentSetupError(explain_open_failure(zconf, exc)) from None
        deadline = time.monotonic() + cfg.setup_timeout
        mission = cfg.mission or self._discover_mission(deadline)
        self._ks = ks = busmod.KeySpace(mission)
        s, st = self._session, self._stack
        self.session_id = str(s.zid())
        self._pubs["heartbeat"] = st.enter_context(busmod.lossy_publisher(s, ks.robot(self.robot_id, "heartbeat"), urgent=True,
                                                                          express=session is None))  # a fleet's link batches them
        self._pubs["pose"] = st.enter_context(busmod.lossy_publisher(s, ks.robot(self.robot_id, "pose")))
        for ch in ("progress", "tour", "detection", "cut"):
            self._pubs[ch] = st.enter_context(busmod.reliable_publisher(s, ks.robot(self.robot_id, ch)))
        st.enter_context(s.declare_subscriber(ks.assign(self.robot_id), self._on_assign_sample))
        self._subscribe_shared(s, st, ks)
        st.enter_context(s.declare_queryable(ks.state(self.robot_id), self._on_state_query))
        st.enter_context(s.declare_queryable(ks.tour(self.robot_id), self._on_tour_query))
        if cfg.ros2 is not None:
            from executive.ros2.bridge import AgentBridge

            st.enter_context(AgentBridge(s, ks, self.robot_id, cfg.ros2))
        while not self._fetch_graph():
            if time.monotonic() > deadline:
                raise AgentSetupError(f"no valid graph from the supervisor on {ks.graph}")
            time.sleep(0.1)
        # Load the routing code now, not inside the first adoption (a cold import of the solver
        # stack can hold the interpreter for a second on a loaded host, silencing the heartbeat).
        import planner.krpp  # noqa: F401
        import planner.mission_core  # noqa: F401
        # One robot id, one live member: refuse to become a second one.
        if any(r.ok is not None for r in s.liveliness().get(ks.alive(self.robot_id), timeout=1.0)):
            raise AgentSetupError(f"robot id {self.robot_id} is already live in mission {mission} "
                                  f"(token {ks.alive(self.robot_id)}); refusing to run a second agent with it")
        # Presence last: from here on the agent heartbeats at once (step() publishes on its first tick).
        st.enter_context(s.liveliness().declare_token(ks.alive(self.robot_id)))
        self._fetch_assignment()

    def _subscribe_shared(self, s: Any, st: contextlib.ExitStack, ks: busmod.KeySpace) -> None:
        """The keys every agent hears (control, status, peers' poses); a fleet subscribes once for all."""
        st.enter_context(s.declare_subscriber(ks.control, self._on_control_sample))
        st.enter_context(s.declare_subscriber(ks.status, self._on_status_sample))
        st.enter_context(s.declare_subscriber(ks.robots("pose"), self._on_pose_sample))

    def _discover_mission(self, deadline: float) -> str:
        while time.monotonic() < deadline:
            for reply in self._session.liveliness().get("bcov/*/supervisor/alive", timeout=1.0):
                ok = reply.ok
                if ok is not None:
                    return str(ok.key_expr).split("/")[1]
            time.sleep(0.1)
        raise AgentSetupError("no supervisor found (no bcov/*/supervisor/alive token); give --mission or check --connect")

    def _fetch_graph(self) -> bool:
        for payload in busmod.query(self._session, self._ks.graph, timeout=2.0):
            msg, reason = decode("graph", payload)
            if msg is None:
                self.drops.drop(reason)
                continue
            self.set_graph(msg)
            if self.graph is not None and self.digest == msg.digest:
                return True
        return False

    def _fetch_assignment(self) -> None:
        for payload in busmod.query(self._session, self._ks.assign(self.robot_id), timeout=1.0):
            self._inbox.put(("assign", payload))

    def set_graph(self, msg: GraphMessage) -> bool:
        """Adopt a graph after verifying its digest (False and a drop if it does not match)."""
        from planner.network import network_from_graph, shortest_paths

        if not self._digest_ok(msg):
            self.drops.drop("bad_graph")
            return False
        self.graph = msg.graph
        self.net, self.sp = _routing_tables(msg.digest, msg.graph, network_from_graph, shortest_paths)
        self.digest = msg.digest
        self.objects = list(msg.objects)
        self._shapes = None
        self.r_max = msg.r_max
        self.speed = msg.speed * self.config.time_scale
        if self.config.proximity is None:
            self.proximity = msg.proximity
        if self.robot is None:
            d = msg.graph.vertices[msg.graph.depot]
            self.robot = PointRobot((d.x, d.y), self.speed)
        elif isinstance(self.robot, PointRobot):
            self.robot.speed = self.speed
        if self.vertex < 0:
            self.vertex = msg.graph.depot
        return True

    def _digest_ok(self, msg: GraphMessage) -> bool:
        """The graph hashes to its digest (a fleet checks it once for all its members)."""
        return graph_digest(msg.graph) == msg.digest

    # ------------------------------------------------------------- callbacks
    def _on_assign_sample(self, sample) -> None:
        self._inbox.put(("assign", sample.payload.to_bytes()))

    def _on_control_sample(self, sample) -> None:
        self._inbox.put(("control", sample.payload.to_bytes()))

    def _on_status_sample(self, sample) -> None:
        self._inbox.put(("status", sample.payload.to_bytes()))

    def _on_pose_sample(self, sample) -> None:
        msg, reason = decode("pose", sample.payload.to_bytes())
        if msg is None:
            self.drops.drop(reason)
            return
        parsed = self._ks.parse(str(sample.key_expr)) if self._ks else None
        if parsed is None or parsed[1] != msg.robot:
            self.drops.drop("wrong_key")
            return
        if msg.robot != self.robot_id:
            self.peers[msg.robot] = (msg, time.monotonic())

    def _on_state_query(self, query) -> None:
        with query:
            query.reply(self._ks.state(self.robot_id), encode(self.agent_state()))

    def _on_tour_query(self, query) -> None:
        """The tour this robot drives (its last TourReport), for a recorder or view started late:
        TourReports are published once per adopted plan, so a late subscriber never hears one."""
        with query:
            report = self._last_tour
            if report is not None:
                query.reply(self._ks.tour(self.robot_id), report)

    # ----------------------------------------------------------- message logic
    def handle(self, channel: str, payload: bytes) -> None:
        msg, reason = decode(channel, payload)
        if msg is None:
            self.drops.drop(reason)
            return
        if channel == "assign":
            self.on_assignment(msg)
        elif channel == "control":
            self.on_control(msg)
        elif channel == "status":
            self.on_status(msg)

    def on_control(self, msg: Control) -> None:
        if msg.epoch < self.epoch:
            self.drops.drop("stale_epoch")
            return
        if msg.epoch == self.epoch and msg.seq <= self.control_seq:
            self.drops.drop("stale_plan_seq")
            return
        self.epoch = msg.epoch
        self.control_seq = msg.seq
        self.paused = msg.paused

    def on_status(self, msg: MissionStatus) -> None:
        if msg.epoch < self.epoch:
            self.drops.drop("stale_epoch")  # a deposed supervisor's status never ends the mission
            return
        if msg.graph_digest == self.digest:
            mine = next((r for r in msg.robots if r.robot == self.robot_id), None)
            self._contact(time.monotonic(), revised_away=mine is None or mine.state in ("lost", "stood_down"))
        # only a status of the mission this agent holds ends it: its graph, and no older a plan
        # than the one it holds (a replayed or stale final status from another run is ignored)
        if msg.graph_digest != self.digest or msg.plan_seq < self.plan_seq:
            if msg.phase in busmod.TERMINAL_PHASES:
                self.drops.drop("stale_plan_seq")
            return
        if msg.phase in busmod.TERMINAL_PHASES and not self.mission_over:
            if self._session is not None:
                self._end_claim = True  # confirmed with the supervisor itself before stopping (_confirm_end)
                return
            self.mission_over = True
            self.mission_over_at = time.monotonic()

    def _confirm_end(self) -> None:
        """A final status came on the status key, where anyone can publish without the ACL: stop
        only if the supervisor says so when asked (its status queryable, which a robot may query
        under the ACL too), or once no supervisor is alive."""
        now = time.monotonic()
        if not self._end_claim or self.mission_over or now - self._end_checked < 0.5:
            return
        self._end_checked = now
        self._end_claim = False
        self._graph_fetched = -math.inf
        ended = None
        replies = busmod.query(self._session, self._ks.status, timeout=1.0, every=True)
        answers = [st for st in (decode("status", p)[0] for p in replies) if st is not None and st.epoch >= self.epoch]
        if answers:  # a standby does not answer; of two actives (a split), the newer term's
            st = max(answers, key=lambda x: x.epoch)
            ended = st.phase in busmod.TERMINAL_PHASES and st.graph_digest == self.digest
        if ended is None:  # no answer (gone, or not ours to ask): only a supervisor that has left is believed
            ended = not any(r.ok is not None for r in self._session.liveliness().get(self._ks.supervisor_alive, timeout=1.0))
        if ended:
            self.mission_over = True
            self.mission_over_at = time.monotonic()
        else:
            self.drops.drop("unconfirmed_end")

    # ------------------------------------------------------------ partitions
    def _new_plan_record(self) -> dict:
        """What it does under the plan it holds, from adopting it on: the steps it finishes and the
        positions it drives through (the content of a CutReport)."""
        return {"epoch": self.epoch, "plan_seq": self.plan_seq, "steps": [], "trail": []}

    def _report_cut(self, now: float, why: str) -> None:
        """Tell the supervisor what it did under the plan it followed when contact was lost (sent
        three times, 1 s apart: the first may beat the routes back; the supervisor is idempotent)."""
        rec = self._plan_record
        self.cuts += 1
        self._reported = True
        x, y = self.robot.position() if self.robot else (0.0, 0.0)
        leg = self.legs[self.leg_i] if self.on_leg and self.leg_i < len(self.legs) else None
        on = (leg.edge, leg.start, leg.end) if leg is not None and leg.edge >= 0 else (-1, -1, -1)
        self._cut_report = CutReport(
            robot=self.robot_id, epoch=rec["epoch"], plan_seq=rec["plan_seq"], steps=list(rec["steps"]),
            trail=rec["trail"] + [(x, y)], vertex=leg.end if leg is not None else self.vertex, on=on,
            cut_for=now - self._contact_at if self._contact_at is not None else 0.0, session=self.session_id, seq=self.cuts)
        self._cut_sends = [now, now + 1.0, now + 2.0]
        print(f"[agent {self.robot_id}] {why}: reporting {len(rec['steps'])} steps under plan_seq {rec['plan_seq']} "
              f"(epoch {rec['epoch']})", file=sys.stderr, flush=True)

    def _contact(self, now: float, revised_away: bool = True) -> None:
        """A supervisor status came: after a silence beyond ``contact_timeout`` (a partition) that got it
        revised away (its row says lost), report.  Still a member (the supervisor only stalled, or took
        over), its progress reached the bus or credits it now (cumulative): nothing to report."""
        if (self._contact_at is not None and now - self._contact_at > self.config.contact_timeout and not self._reported
                and revised_away):
            self._report_cut(now, f"back in contact after {now - self._contact_at:.1f} s")
        self._contact_at = now
        self._out_of_contact = False
        self._reported = False

    def _watch_contact(self, now: float) -> None:
        if self._cut_sends and now >= self._cut_sends[0]:
            self._cut_sends.pop(0)
            self._publish("cut", self._cut_report)
        if self._contact_at is not None and not self._out_of_contact and now - self._contact_at > self.config.contact_timeout:
            self._out_of_contact = True
            print(f"[agent {self.robot_id}] out of contact: no supervisor status for {now - self._contact_at:.1f} s; "
                  f"driving on under plan_seq {self._plan_record['plan_seq']}", file=sys.stderr, flush=True)

    def _trail_point(self) -> None:
        trail = self._plan_record["trail"]
        trail.append(tuple(self.robot.position()))
        if len(trail) > 2000:
            del trail[1::2]  # bounded: keep every other point

    def on_assignment(self, a: Assignment) -> bool:
        """Adopt ``a`` if it is newer than the held plan; returns True when adopted.

        Transactional: the route is built first; only when it succeeds are the plan_seq and the
        legs committed (a route that fails leaves the held plan as it was: a ``bad_assignment`` drop)."""
        if a.robot != self.robot_id:
            self.drops.drop("wrong_key")
            return False
        if a.epoch < self.epoch:
            self.drops.drop("stale_epoch")
            return False
        held = self.assignment
        if a.epoch > self.epoch and held is not None and a.plan_seq == self.plan_seq and \
                msgspec.structs.replace(a, epoch=held.epoch, stamp=held.stamp) == held:
            self.epoch, self.assignment = a.epoch, a  # a new supervisor confirms the held plan: keep driving it
            return True
        if a.epoch == self.epoch and a.plan_seq <= self.plan_seq:
            self.drops.drop("stale_plan_seq")
            return False
        if a.graph_digest != self.digest:
            # an unknown graph: fetch the supervisor's, at most once a second (an order naming a
            # graph nobody serves must not keep the control loop in queries)
            now = time.monotonic()
            if self._session is None or now - self._graph_fetched < 1.0:
                self._pending = a
                return False
            self._graph_fetched = now
            if not self._fetch_graph() or a.graph_digest != self.digest:
                self._pending = a  # retried next tick
                return False
        self._pending = None
        graph_changed = self.assignment is not None and self.assignment.graph_digest != a.graph_digest
        try:
            adopt = self._route(a, graph_changed)
        except Exception as exc:  # noqa: BLE001 - a bad order must never stop the robot or half-replace its plan
            self.drops.drop("bad_assignment")
            print(f"[agent {self.robot_id}] cannot route plan_seq {a.plan_seq} ({type(exc).__name__}: {exc}); keeping plan_seq {self.plan_seq}",
                  file=sys.stderr, flush=True)
            return False
        if not a.active and a.reason == "lost" and self.plan_seq >= 1 and not self._reported:
            # revised away as lost (a cut too short for it to notice, or a freeze): it still did its work
            self._report_cut(time.monotonic(), f"stood down as lost under plan_seq {a.plan_seq}")
        self.plan_seq = a.plan_seq
        self.epoch = a.epoch
        self.assignment = a
        self.active = a.active
        self.ignored = list(a.ignored)
        self._plan_record = self._new_plan_record()
        self._commit(a, adopt)
        return True

    def _route(self, a: Assignment, graph_changed: bool) -> "_Adoption":
        """The walk for ``a`` (the routing contract, ``planner.mission_core.assigned_tour``); changes nothing."""
        from planner.mission_core import assigned_tour
        from planner.refine import path_steps

        keep: list[Leg] = []
        ad = _Adoption()
        here = tuple(self.robot.position())
        if self.on_leg and self.leg_i < len(self.legs):
            cur = self.legs[self.leg_i]
            if a.turn_back and cur.edge == a.finishing and cur.edge >= 0 and not graph_changed:
                # drive back along the edge to where it began (the supervisor's prediction)
                back = [here] + [tuple(p) for p in reversed(cur.points[: self.wp_i])]
                keep.append(Leg(cur.edge, cur.end, cur.start, back, polyline_length(back), False, -1))
                ad.restart_leg = True
                free = cur.start
            else:
                keep.append(msgspec.structs.replace(cur, tour_index=-1))
                free = cur.end
        else:
            free = self.vertex
        start_vertex = a.start_vertex
        if graph_changed:
            # Another graph (add-object): the old edge ids mean nothing now; the supervisor
            # remapped what was inspected.  Never drive into a new object (as planner.simulate).
            ad.reset_done = True
            keep, note = clear_of_objects(here, keep[0] if keep else None, self.wp_i, self._object_shapes())
            if note:
                print(f"[agent {self.robot_id}] {note}", file=sys.stderr, flush=True)
            ad.restart_leg, ad.stop = bool(keep), not keep and self.on_leg
            free = -1
        if graph_changed or free < 0 or free >= self.net.n_vertices:
            # The old graph's vertices mean nothing now: bridge straight to the assigned start.
            at = tuple(keep[-1].points[-1] if keep else here)
            # straight to the assigned start if that is clear, else to the nearest vertex that is, and
            # from there along the new graph (below): the tour still starts where the supervisor predicted
            free, note = free_start(self.graph, at, start_vertex, self._object_shapes())
            if note:
                print(f"[agent {self.robot_id}] {note}", file=sys.stderr, flush=True)
            sv = self.graph.vertices[free]
            pts = [at, (sv.x, sv.y)]
            if math.hypot(pts[1][0] - pts[0][0], pts[1][1] - pts[0][1]) > 1e-9 or not keep:
                keep.append(Leg(-1, -1, free, pts, polyline_length(pts), False, -1))
        if not a.active:
            start_vertex = free  # standing down: the way home from where it is
        elif free != start_vertex:
            # its reports were in flight: reach the start the supervisor predicted first
            keep.extend(edge_leg(self.graph, st.edge, st.start, st.end, -1) for st in path_steps(self.sp, free, start_vertex))
        edges = list(a.edges) if a.active else []
        ad.tour = assigned_tour(self.net, self.sp, edges, start_vertex, a.end_vertex, polish=a.polish,
                                given=a.given if a.active else None)
        ad.legs = keep + [edge_leg(self.graph, st.edge, st.start, st.end, i) for i, st in enumerate(ad.tour.steps)]
        ad.n_keep = len(keep)
        return ad

    def _commit(self, a: Assignment, ad: "_Adoption") -> None:
        tour, legs = ad.tour, ad.legs
        if ad.reset_done:
            self.edges_done = set()
            self.inspected_before = list(a.inspected)
        f = self.follower
        if ad.stop:
            f.on_leg = False
            self.robot.stop()
        elif ad.restart_leg and legs:
            f.wp_i = 0
            self.robot.navigate(legs[0].points[0])
        f.load(legs)
        self.tour_edges = [st.edge for st in tour.steps]
        self.tour_vertices = [tour.start] + [st.end for st in tour.steps]
        if ad.n_keep == 0:
            f.on_leg = False
        self.state = ("driving" if a.active else "returning") if legs else "home"
        if ad.restart_leg and self.on_leg and legs and legs[0].edge >= 0:
            self._progress(legs[0], "start", 0.0)  # the supervisor learns it turned back
        wps: list[tuple[float, float]] = []
        for leg in legs[ad.n_keep:]:
            wps.extend(leg.points if not wps else leg.points[1:])
        self._publish(
            "tour",
            TourReport(robot=self.robot_id, plan_seq=a.plan_seq, start=tour.start, end=tour.end, edges=self.tour_edges,
                       waypoints=wps, length=tour.length, vertices=self.tour_vertices),
        )

    def _object_shapes(self) -> list:
        if self._shapes is None:
            from planner.shapes import shapes_of

            self._shapes = shapes_of(self.objects) if self.objects else []
        return self._shapes

    # ----------------------------------------------------------------- ticks
    def step(self, now: float | None = None) -> AgentStatus:
        """One control tick: messages, proximity, motion, heartbeat and pose."""
        now = time.monotonic() if now is None else now
        gap = 0.0 if self._last_tick is None else now - self._last_tick
        self._last_tick = now
        self._routing_since = time.monotonic()  # queries and routing below: the heartbeat thread covers them
        try:
            self._handle_inbox(gap)
        finally:
            self._routing_since = None
        dt = min(gap, 0.1)
        if self.robot is not None and self.assignment is not None:
            self._drive(now, dt)
        self._watch_contact(now)
        if now >= self._next_pub:
            # a fixed-rate schedule: late ticks do not stretch the period (publish_hz holds on average)
            period = 1.0 / self.config.publish_hz
            self._next_pub = self._next_pub + period if self._next_pub + period > now else now + period
            if self._hb_thread is None:
                self._publish_heartbeat()
            self._publish_pose()
        if self.mission_over and (self.state == "home" or now - self.mission_over_at > 5.0):
            self._publish_pose()  # where it stopped: its heartbeat (own thread) may have said "home" before a pose did
            return AgentStatus.SUCCESS
        return AgentStatus.RUNNING

    def _handle_inbox(self, gap: float) -> None:
        """Messages of this tick (and, after a freeze, the current assignment fetched first)."""
        if gap > self.config.resync_gap and self._session is not None:
            # Frozen (SIGSTOP) or starved: we may have been declared lost; learn the current plan first.
            self.robot.stop() if self.robot else None
            self._fetch_assignment()
        while True:
            try:
                channel, payload = self._inbox.get_nowait()
            except queue.Empty:
                break
            try:
                self.handle(channel, payload)
            except Exception as exc:  # a bad message must never stop the robot
                self.drops.drop("bad_assignment" if channel == "assign" else "wrong_type")
                print(f"[agent {self.robot_id}] error handling {channel}: {exc!r}", file=sys.stderr, flush=True)
        if self._pending is not None:
            self.on_assignment(self._pending)
        self._confirm_end()

    def _hold_reason(self, now: float) -> str | None:
        if self.paused:
            return "holding"
        if self._must_yield(now):
            return "waiting"
        return None

    def _drive(self, now: float, dt: float) -> None:
        f = self.follower
        if f.done:
            self.state = "home"
            return
        hold = self._hold_reason(now)
        if hold is not None:
            if self.state in _MOVING or self.state == "holding":
                self.robot.stop()
                self.state = hold
            return
        if self.state in ("waiting", "holding") or self.robot.arrived() and f.on_leg:
            # resume towards the current waypoint
            self.state = "driving" if self.active else "returning"
            f.resume(self.robot)
        here = tuple(self.robot.position())
        self.robot.update(dt)
        self._trail_point()
        self._sense(here)
        f.advance(self.robot, lambda leg: self._progress(leg, "start", 0.0), self._finished)
        self.robot.end_tick()
        if f.done:
            self.robot.stop()
            self.state = "home"

    def _sense(self, was: tuple[float, float]) -> None:
        """The simulated sensor on the stretch just driven (``--world``)."""
        if self.sensor is not None:
            for det in self.sensor.observe(self.robot_id, [was, tuple(self.robot.position())], self.objects, self.r_max):
                print(f"[agent {self.robot_id}] detected {det.object_id} from ({det.x:.1f}, {det.y:.1f})", file=sys.stderr, flush=True)
                self._publish("detection", det)

    def _finished(self, leg: Leg) -> None:
        if leg.required and leg.edge >= 0:
            self.edges_done.add(leg.edge)
        if leg.edge >= 0:
            self._plan_record["steps"].append((leg.edge, leg.start, leg.end))
            if self._out_of_contact:
                print(f"[agent {self.robot_id}] finished edge {leg.edge} out of contact", file=sys.stderr, flush=True)
        self.vertex = leg.end
        self._progress(leg, "finish", 1.0)

    def remaining(self) -> float:
        return self.follower.remaining(self.robot)

    def _fraction(self) -> float:
        return self.follower.fraction(self.robot)

    def _must_yield(self, now: float) -> bool:
        """Section IV-B (``agents.proximity``)."""
        if self.robot is None:
            return False
        max_wait = self.config.max_wait / max(self.config.time_scale, 1e-9)
        return self.policy.must_yield(now, self.proximity, self.robot.position(), self.remaining(), max_wait)

    # -------------------------------------------------------------- publishing
    def _publish(self, channel: str, msg: Any) -> None:
        pub = self._pubs.get(channel)
        if pub is None:
            self.outbox.append((channel, msg))
            return
        data = encode(msg)
        if channel == "tour":
            self._last_tour = data  # the answer to a tour query (_on_tour_query)
        pub.put(data)

    def _progress(self, leg: Leg, event: str, fraction: float) -> None:
        x, y = self.robot.position()
        self._publish(
            "progress",
            Progress(
                robot=self.robot_id,
                plan_seq=self.plan_seq,
                tour_index=leg.tour_index,
                edge=leg.edge,
                fraction=fraction,
                x=x,
                y=y,
                event=event,  # type: ignore[arg-type]
                edges_done=sorted(self.edges_done),
                from_vertex=leg.start,
                to_vertex=leg.end,
            ),
        )

    def _publish_periodic(self) -> None:
        self._publish_heartbeat()
        self._publish_pose()

    def _publish_heartbeat(self) -> None:
        self._hb_seq += 1
        self._publish(
            "heartbeat", Heartbeat(robot=self.robot_id, seq=self._hb_seq, state=self.state, plan_seq=self.plan_seq,  # type: ignore[arg-type]
                                   dropped=self.drops.total(), session=self.session_id)
        )

    def start_heartbeat(self) -> None:
        """Heartbeat from a thread of its own, so that routing a large assignment never silences it
        (it stays silent when the control loop is hung rather than routing: ``hang_limit``)."""
        if self._hb_thread is not None:
            return

        def beat() -> None:
            period = 1.0 / self.config.publish_hz
            while not self._hb_stop.wait(period):
                if self.heartbeat_covers(time.monotonic()):
                    try:
                        self._publish_heartbeat()
                    except Exception:  # noqa: BLE001 - the session is closing
                        return

        self._hb_thread = threading.Thread(target=beat, name=f"heartbeat-{self.robot_id}", daemon=True)
        self._hb_thread.start()

    def heartbeat_covers(self, now: float) -> bool:
        """True when a heartbeat outside ``step()`` is honest: the loop ticked within ``hang_limit``
        or is routing (within ``route_limit``); a hung agent must still look hung."""
        routing = self._routing_since
        ticking = self._last_tick is not None and now - self._last_tick <= self.config.hang_limit
        return ticking or (routing is not None and now - routing <= self.config.route_limit)

    def has_work(self, now: float) -> bool:
        """True when the next ``step()`` at ``now`` handles messages or resyncs after a gap
        (it may route, or query the bus)."""
        if self._last_tick is not None and now - self._last_tick > self.config.resync_gap:
            return True
        return not self._inbox.empty() or self._pending is not None or self._end_claim

    def _publish_pose(self) -> None:
        if self.robot is not None:
            x, y = self.robot.position()
            self._publish(
                "pose",
                Pose(
                    robot=self.robot_id,
                    x=x,
                    y=y,
                    heading=self.robot.heading(),
                    plan_seq=self.plan_seq,
                    state=self.state,  # type: ignore[arg-type]
                    remaining=self.remaining(),
                ),
            )

    def agent_state(self) -> AgentState:
        x, y = self.robot.position() if self.robot else (0.0, 0.0)
        leg = self.legs[self.leg_i] if self.leg_i < len(self.legs) else None
        return AgentState(
            robot=self.robot_id,
            plan_seq=self.plan_seq,
            state=self.state,  # type: ignore[arg-type]
            assigned=list(self.assignment.edges) if self.assignment else [],
            edges_done=sorted(self.edges_done),
            tour_index=leg.tour_index if leg else len(self.tour_edges),
            edge=leg.edge if (leg and self.on_leg) else -1,
            to_vertex=leg.end if (leg and self.on_leg) else self.vertex,
            x=x,
            y=y,
            graph_digest=self.digest,
            active=self.active,
            steps=[(lg.edge, lg.start, lg.end) for lg in self.legs[self.leg_i :] if lg.edge >= 0],
            on_edge=bool(leg and self.on_leg),
            end_vertex=self.assignment.end_vertex if self.assignment else self.vertex,
            objects=list(self.objects),
            ignored=list(self.ignored),
            inspected=list(self.inspected_before),
            epoch=self.epoch,
        )

    # ---------------------------------------------------------------- shutdown
    def shutdown(self) -> None:
        """Stop the robot and release every Zenoh declaration and the session (in reverse order)."""
        if self.robot is not None:
            self.robot.stop()
        self._hb_stop.set()
        if self._hb_thread is not None:
            self._hb_thread.join(timeout=2.0)
        self._stack.close()
        self._pubs.clear()
        self._session = None


_TABLES: dict[str, tuple] = {}
_TABLES_LOCK = threading.Lock()


def _routing_tables(digest: str, graph: Any, network_from_graph: Any, shortest_paths: Any) -> tuple:
    """(network, all-pairs shortest paths) of a graph, computed once per digest in this process
    (the agents of a fleet share them; they are read-only).  The two newest graphs are kept."""
    with _TABLES_LOCK:
        if digest not in _TABLES:
            net = network_from_graph(graph)
            _TABLES[digest] = (net, shortest_paths(net))
            while len(_TABLES) > 2:
                _TABLES.pop(next(iter(_TABLES)))
        return _TABLES[digest]


def main(config: AgentConfig, stop: threading.Event | None = None) -> int:
    """Run the agent until the mission ends (0) or ``stop`` is set; setup failure is 2."""
    import sys

    agent = Agent(config)
    stop = stop or threading.Event()
    try:
        agent.setup()
    except AgentSetupError as exc:
        print(f"error: agent {config.robot}: {exc}", file=sys.stderr)
        agent.shutdown()
        return 2
    period = 1.0 / config.rate
    agent.start_heartbeat()
    try:
        status = AgentStatus.RUNNING
        next_t = time.monotonic()
        while not stop.is_set():
            status = agent.step()
            if status is not AgentStatus.RUNNING:
                break
            next_t += period
            delay = next_t - time.monotonic()
            if delay > 0:
                stop.wait(delay)
            else:
                next_t = time.monotonic()
        return 0 if status is not AgentStatus.FAILURE else 1
    finally:
        agent.shutdown()
