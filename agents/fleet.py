"""A fleet: N simulated agents in one process (issue 12 pt 6), each the same ``agents.agent.Agent``
behind its own ``PointRobot`` seam (Williams & Burdick ICRA 2006, Sections IV-A.2-4, IV-B, V).

What the members share, so that 100-500 of them fit in one process:
- one Zenoh session (each member still declares its own liveliness token, publishers, assignment
  subscriber and state queryable on it, so the supervisor detects the loss of each robot alone);
- one subscriber each for control, status and every robot's pose, decoded once: the tick loop hands
  control and status to every member; poses go into a grid index, and a member's proximity check
  reads the cells around it only;
- the graph (fetched, and its digest checked, once) and its routing tables (``agents.agent._routing_tables``);
- bounded threads: one tick loop steps every idle member (kinematics, heartbeat, pose); a member
  with an order or a query to handle steps on a worker pool instead, and while it waits there or
  routes, the tick loop heartbeats for it (up to ``route_limit``: the delay is the fleet's, and a hung
  fleet stops the loop and so every heartbeat); set-ups run on a pool of their own;
- one link: its transmit queue widened, the members' heartbeats batched rather than express.

``fail`` simulates the crash of a member, for tests and benchmarks: ``(robot, seconds)`` drops
every declaration of that member (its token first among them, as a killed process would) that many
seconds after it adopted its first assignment; it publishes nothing more.
"""

from __future__ import annotations

import collections
import concurrent.futures
import contextlib
import math
import queue
import sys
import threading
import time
from dataclasses import dataclass, field, replace
from typing import Any

import msgspec

from agents.agent import Agent, AgentConfig, AgentSetupError, AgentStatus
from executive import bus as busmod
from executive.messages import decode

__all__ = ["FleetConfig", "Fleet", "FleetError", "PeerIndex", "parse_fail", "member_ids", "main"]


SETUP_THREADS = 16
"""Members set up at once (``Agent.setup``: queries and a liveliness check, mostly waiting)."""


class FleetError(ValueError):
    """A bad fleet option (``--fail``, ``--robots``)."""


@dataclass
class FleetConfig:
    robots: int
    agent: AgentConfig
    """The members' common config (its ``robot`` is ignored; ``rate`` is the fleet's tick rate)."""
    id_prefix: str = "r"
    first: int = 1
    """Members are ``{id_prefix}{first}`` .. ``{id_prefix}{first + robots - 1}``."""
    workers: int = 4
    """Threads that step members with messages to handle (routing)."""
    fail: list[tuple[str, float]] = field(default_factory=list)
    """(robot, seconds after its first assignment): simulated crashes."""


def member_ids(prefix: str, first: int, n: int) -> list[str]:
    return [f"{prefix}{i}" for i in range(first, first + n)]


def parse_fail(specs: list[str], ids: list[str]) -> list[tuple[str, float]]:
    """``ROBOT@SECONDS`` options, checked against the fleet's ids."""
    out = []
    for spec in specs:
        robot, sep, t = spec.partition("@")
        try:
            seconds = float(t)
        except ValueError:
            seconds = math.nan
        if not sep or not math.isfinite(seconds) or seconds < 0:
            raise FleetError(f"--fail {spec!r}: expected ROBOT@SECONDS, e.g. r7@12.5 (seconds after its first assignment)")
        if robot not in ids:
            raise FleetError(f"--fail {spec!r}: {robot} is not a member of this fleet ({ids[0]}..{ids[-1]})")
        out.append((robot, seconds))
    return out


class PeerIndex:
    """Every robot's newest pose (``(Pose, time seen)``), bucketed on a grid of ``cell`` units so that
    the peers within ``cell`` of a point are found in its 3x3 cells (Section IV-B's radius <= cell)."""

    def __init__(self, cell: float) -> None:
        self.cell = max(float(cell), 1e-6)
        self._lock = threading.Lock()
        self._at: dict[str, tuple[int, int]] = {}
        self._cells: dict[tuple[int, int], dict[str, tuple[Any, float]]] = {}

    def _key(self, x: float, y: float) -> tuple[int, int]:
        return (math.floor(x / self.cell), math.floor(y / self.cell))

    def put(self, pose: Any, seen: float) -> None:
        k = self._key(pose.x, pose.y)
        with self._lock:
            old = self._at.get(pose.robot)
            if old is not None and old != k:
                self._cells[old].pop(pose.robot, None)
            self._at[pose.robot] = k
            self._cells.setdefault(k, {})[pose.robot] = (pose, seen)

    def near(self, x: float, y: float) -> list[tuple[str, tuple[Any, float]]]:
        i, j = self._key(x, y)
        with self._lock:
            return [item for di in (-1, 0, 1) for dj in (-1, 0, 1) for item in self._cells.get((i + di, j + dj), {}).items()]

    def __len__(self) -> int:
        return len(self._at)


class _Peers:
    """A member's view of the index, as ``ProximityPolicy.peers``: the others near its robot."""

    def __init__(self, index: PeerIndex, member: Agent) -> None:
        self._index, self._member = index, member

    def items(self) -> list[tuple[str, tuple[Any, float]]]:
        robot = self._member.robot
        if robot is None:
            return []
        x, y = robot.position()
        return [(rid, v) for rid, v in self._index.near(x, y) if rid != self._member.robot_id]

    def __len__(self) -> int:
        return len(self._index)


class _Member(Agent):
    """An agent of a fleet: the fleet's subscriptions and graph replies feed it."""

    def __init__(self, config: AgentConfig, fleet: "Fleet") -> None:
        super().__init__(config)
        self.fleet = fleet
        self.policy.peers = _Peers(fleet.peers, self)
        self.first_assigned: float | None = None

    def _subscribe_shared(self, s: Any, st: contextlib.ExitStack, ks: busmod.KeySpace) -> None:
        pass  # Fleet._subscribe_shared hands each member the decoded control and status, and the pose index

    def _fetch_graph(self) -> bool:
        msg = self.fleet.graph_message(self._session, self._ks)
        if msg is None:
            return False
        self.set_graph(msg)
        return self.graph is not None and self.digest == msg.digest

    def _digest_ok(self, msg: Any) -> bool:
        return msg is self.fleet.verified_graph or super()._digest_ok(msg)

    def handle(self, channel: str, payload: Any) -> None:
        if isinstance(payload, msgspec.Struct):  # decoded once by the fleet for every member
            self.on_control(payload) if channel == "control" else self.on_status(payload)
        else:
            super().handle(channel, payload)

    def on_assignment(self, a: Any) -> bool:
        adopted = super().on_assignment(a)
        if adopted and self.first_assigned is None:
            self.first_assigned = time.monotonic()
        return adopted

    def _publish(self, channel: str, msg: Any) -> None:
        super()._publish(channel, msg)
        self.fleet.count(channel)

    def deliver(self, channel: str, msg: Any) -> None:
        self._inbox.put((channel, msg))


class Fleet:
    """``robots`` members on one session; ``run(stop)`` until every member is done or ``stop``."""

    def __init__(self, config: FleetConfig) -> None:
        self.config = config
        self.ids = member_ids(config.id_prefix, config.first, config.robots)
        self.peers = PeerIndex(1.0)
        self.members: dict[str, _Member] = {}
        self.sent: collections.Counter = collections.Counter()
        """Messages published by the members, per channel."""
        self._count_lock = threading.Lock()
        self._graph_lock = threading.Lock()
        self._graph_at = -math.inf
        self.verified_graph: Any = None
        """The newest graph message whose digest the fleet checked (members skip the check for it)."""
        self._ks: busmod.KeySpace | None = None
        self.ticks: collections.deque = collections.deque(maxlen=100_000)
        """Duration of each pass of the tick loop (s)."""
        self.pool_steps: collections.deque = collections.deque(maxlen=100_000)
        """Duration of each step on the pool (s): routing, queries."""
        self._feeds: list[tuple[str, Any]] = []
        """(channel, subscriber) of the shared feeds: control, status, poses (:meth:`_drain_shared`)."""
        self._done: queue.SimpleQueue = queue.SimpleQueue()
        """(robot, member set up | None if it failed | AgentStatus of a step on the pool)."""

    # -------------------------------------------------------------- shared feeds
    def count(self, channel: str) -> None:
        with self._count_lock:
            self.sent[channel] += 1

    def graph_message(self, session: Any, ks: busmod.KeySpace) -> Any:
        """The supervisor's graph, decoded and checked against its digest once for the whole fleet
        (asked again at most once a second, when a member needs another); None if no valid one came."""
        from executive.messages import graph_digest

        with self._graph_lock:
            if time.monotonic() - self._graph_at > 1.0 or self.verified_graph is None:
                self._graph_at = time.monotonic()
                for payload in busmod.query(session, ks.graph, timeout=2.0):
                    msg, _ = decode("graph", payload)
                    if msg is not None and graph_digest(msg.graph) == msg.digest:
                        self.verified_graph = msg
                        break
            return self.verified_graph

    def _subscribe_shared(self, s: Any, st: contextlib.ExitStack, ks: busmod.KeySpace) -> None:
        """Control, status and every robot's pose: one subscriber each, queued in Zenoh's FIFO and
        drained by the tick loop (:meth:`_drain_shared`), so no Python callback runs on Zenoh's
        receive thread for them (with 100 robots, 1,000 poses a second)."""
        import zenoh

        self._feeds = [(ch, st.enter_context(s.declare_subscriber(key, zenoh.handlers.FifoChannel(busmod.QUEUED_CAPACITY))))
                       for ch, key in (("control", ks.control), ("status", ks.status), ("pose", ks.robots("pose")))]

    def _drain_shared(self) -> list[tuple[str, Any]]:
        """What came on the shared feeds since the last pass: poses go into the peer index; decoded
        control and status messages are returned, in order, for every member."""
        out: list[tuple[str, Any]] = []
        ks = self._ks
        now = time.monotonic()
        for channel, sub in self._feeds:
            recv = sub.handler.try_recv
            while (sample := recv()) is not None:
                msg, reason = decode(channel, sample.payload.to_bytes())
                if channel == "pose":
                    parsed = ks.parse(str(sample.key_expr)) if ks is not None else None
                    if msg is not None and parsed is not None and parsed[1] == msg.robot:
                        self.peers.put(msg, now)
                elif msg is not None:
                    out.append((channel, msg))
                else:
                    for m in list(self.members.values()):
                        m.drops.drop(reason)
        return out

    # -------------------------------------------------------------------- run
    def run(self, stop: threading.Event) -> int:
        """0 when every member finished, 1 if one failed, 2 when set-up failed (a line on stderr)."""
        import zenoh

        from executive.security import explain_open_failure, redact

        acfg = self.config.agent
        with contextlib.ExitStack() as st:
            try:
                zconf = busmod.make_config(mode="client", endpoints=acfg.connect, config_file=acfg.zenoh_config)
                if acfg.zenoh_config is None:
                    _fleet_link(zconf)
            except Exception as exc:  # zenoh raises ZError
                return _setup_failed(f"bad Zenoh config {acfg.zenoh_config}: {redact(str(exc))}")
            try:
                session = st.enter_context(zenoh.open(zconf))
            except Exception as exc:  # zenoh raises ZError
                return _setup_failed(explain_open_failure(zconf, exc))
            st.callback(self._shutdown_members)  # after the pool's last step, before the session closes
            pool = concurrent.futures.ThreadPoolExecutor(self.config.workers, thread_name_prefix="fleet")
            st.callback(pool.shutdown, wait=True, cancel_futures=True)
            # set-ups mostly wait for replies (graph, liveliness, assignment): more of them at once, and
            # never in the way of a member that routes
            joins = concurrent.futures.ThreadPoolExecutor(min(SETUP_THREADS, self.config.robots), thread_name_prefix="fleet-join")
            st.callback(joins.shutdown, wait=True, cancel_futures=True)
            first = _Member(replace(acfg, robot=self.ids[0]), self)
            try:
                first.setup(session)  # finds the mission (discovery if not given) and the graph
            except AgentSetupError as exc:
                first.shutdown()
                return _setup_failed(str(exc))
            self._ks = first._ks
            self.peers = PeerIndex(max(first.proximity * 1.2, 1e-3))  # the cells hold the proximity radius
            first.policy.peers = _Peers(self.peers, first)
            self._subscribe_shared(session, st, self._ks)
            self.members[first.robot_id] = first
            print(f"fleet: {self.config.robots} agents joining mission {self._ks.mission} ({self.ids[0]}..{self.ids[-1]}) "
                  f"on one session {session.zid()}", file=sys.stderr, flush=True)
            return self._loop(session, pool, joins, stop)

    def _loop(self, session: Any, pool: Any, joins: Any, stop: threading.Event) -> int:
        """The tick loop; members set up on ``joins`` join it as they come up (each heartbeats at once)."""
        period = 1.0 / self.config.agent.rate
        beat_period = 1.0 / self.config.agent.publish_hz
        done = self._done
        busy: dict[str, list[float]] = {}
        """Members handed to the pool (queued or stepping) -> [since, when the tick loop last heartbeat for them]."""
        fails = dict(self.config.fail)
        mcfg = replace(self.config.agent, mission=self._ks.mission)
        failed = False
        setup_error: list[str] = []
        joining = len(self.ids) - 1

        def up(rid: str) -> None:
            m = _Member(replace(mcfg, robot=rid), self)
            try:
                m.setup(session)
            except AgentSetupError as exc:
                m.shutdown()
                setup_error.append(str(exc))
                m = None
            done.put((rid, m))

        def on_pool(m: _Member) -> None:
            t0 = time.monotonic()
            status = self._step(m, None)
            self.pool_steps.append(time.monotonic() - t0)
            done.put((m.robot_id, status))

        for rid in self.ids[1:]:
            joins.submit(up, rid)
        next_t = time.monotonic()
        while (self.members or joining) and not stop.is_set():
            if setup_error:
                return _setup_failed(setup_error[0])
            now = time.monotonic()
            finished: list[tuple[str, AgentStatus]] = []
            while True:
                try:
                    rid, result = done.get_nowait()
                except queue.Empty:
                    break
                if isinstance(result, _Member):
                    joining -= 1
                    self.members[rid] = result
                elif result is None:
                    joining -= 1
                else:
                    busy.pop(rid, None)
                    finished.append((rid, result))
            for channel, msg in self._drain_shared():
                for rid, m in self.members.items():
                    # handled at once by an idle member (cheap: no routing, at most an end claim that makes
                    # it step on the pool next); a member on the pool finds it in its inbox
                    try:
                        m.deliver(channel, msg) if rid in busy else m.handle(channel, msg)
                    except Exception as exc:  # noqa: BLE001 - a bad message must never stop the robot
                        m.drops.drop("wrong_type")
                        print(f"[fleet] {rid}: error handling {channel}: {exc!r}", file=sys.stderr, flush=True)
            for rid, m in list(self.members.items()):
                if rid in busy:
                    # queued behind other members, or routing: the fleet's own delay, never a hang of the
                    # member (a hung fleet stops this loop, and so every heartbeat), up to route_limit
                    since, beat = busy[rid]
                    if now - beat >= beat_period and now - since <= m.config.route_limit:
                        busy[rid][1] = now
                        m._publish_heartbeat()
                    continue
                t_fail = fails.get(rid)
                if t_fail is not None and m.first_assigned is not None and now - m.first_assigned >= t_fail:
                    print(f"[fleet] {rid}: simulated crash ({t_fail:g} s after its first assignment): "
                          f"its token and declarations are dropped", file=sys.stderr, flush=True)
                    self._drop(rid)
                    continue
                if m.has_work(now):
                    busy[rid] = [now, now]
                    pool.submit(on_pool, m)
                    continue
                finished.append((rid, self._step(m, now)))
            for rid, status in finished:
                if status is not AgentStatus.RUNNING and rid in self.members:
                    failed |= status is AgentStatus.FAILURE
                    self._drop(rid)
            self.ticks.append(time.monotonic() - now)
            next_t += period
            delay = next_t - time.monotonic()
            if delay > 0:
                stop.wait(delay)
            else:
                next_t = time.monotonic()  # behind: tick at once, never in a burst
        return 1 if failed else 0

    @staticmethod
    def _step(m: _Member, now: float | None) -> AgentStatus:
        try:
            return m.step(now)
        except Exception as exc:  # noqa: BLE001 - one member's bug must not stop the fleet
            print(f"[fleet] {m.robot_id}: {type(exc).__name__}: {exc}", file=sys.stderr, flush=True)
            return AgentStatus.FAILURE

    def _drop(self, rid: str) -> None:
        m = self.members.pop(rid, None)
        if m is not None:
            m.shutdown()

    def _shutdown_members(self) -> None:
        while True:  # members whose set-up ended after the loop did
            try:
                rid, result = self._done.get_nowait()
            except queue.Empty:
                break
            if isinstance(result, _Member):
                self.members.setdefault(rid, result)
        for rid in list(self.members):
            self._drop(rid)


FLEET_WAIT_BEFORE_DROP_US = 20_000
"""How long the fleet waits for room in its transmit queue before its lossy publishers drop (Zenoh's
default 1 ms).  One link carries every member's express heartbeat (a batch each) and one tick
publishes hundreds of them; on a loaded host the transmit thread is not scheduled within 1 ms."""


def _fleet_link(conf: Any) -> None:
    import json

    busmod.widen_tx_queue(conf)  # the most Zenoh allows (16)
    conf.insert_json5("transport/link/tx/queue/congestion_control/drop/wait_before_drop", json.dumps(FLEET_WAIT_BEFORE_DROP_US))


def _setup_failed(message: str) -> int:
    print(f"error: fleet: {message}", file=sys.stderr, flush=True)
    return 2


def main(config: FleetConfig, stop: threading.Event | None = None) -> int:
    """Run the fleet (``Fleet.run``); prints what the members published on exit."""
    fleet = Fleet(config)
    code = fleet.run(stop or threading.Event())
    sent = ", ".join(f"{ch} {n}" for ch, n in sorted(fleet.sent.items()))
    print(f"fleet: published {sent or 'nothing'}", file=sys.stderr, flush=True)
    for what, xs in (("tick loop passes", fleet.ticks), ("steps on the pool", fleet.pool_steps)):
        if xs:
            xs = sorted(xs)
            print(f"fleet: {len(xs)} {what}: p50 {xs[len(xs) // 2] * 1e3:.1f} ms, p95 {xs[int(len(xs) * 0.95)] * 1e3:.1f} ms, "
                  f"max {xs[-1] * 1e3:.1f} ms, total {sum(xs):.1f} s", file=sys.stderr, flush=True)
    return code
