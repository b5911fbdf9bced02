"""Helpers for the recorder tests: a Zenoh router on a free loopback port, a recorder
in a thread, and a realistic recorded mission built from executive.messages types.

The fixture mission is planned with the real planner (graph, kRPP tours), then
"driven" message by message: TourReports, Progress start/finish per edge, Poses
along each edge's waypoints, heartbeats, a robot lost half-way (its token
dropped, a MissionEvent, a revision with plan_seq 2 giving its remaining edges
to the survivor), a command with its reply, MissionStatus and some garbage.
"""

from __future__ import annotations

import contextlib
import math
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

import zenoh

from executive import bus
from executive import messages as m
from executive.recorder import Recorder, RecorderConfig
from planner.graph import build_graph
from planner.krpp import route, solve
from planner.mission import Mission
from planner.network import network_from_graph, shortest_paths
from tests.common import CIRCLE, SQUARE, mission_from, shared_path, wait_until  # noqa: F401 (used by the recorder tests)

VALIDATOR = "tools/validate_mcap.py"
SCHEMAS_DIR = "tools/foxglove_schemas"
"""Paths under ../shared (resolve with ``tests.common.shared_path``, which skips when absent)."""
MISSION_TOML = """name = "fixture"
[sensor]
r_min = 5.0
r_max = 25.0
[depot]
position = [0.0, 0.0]
[team]
robots = 2
speed = 2.0
[[objects]]
id = "square"
polygon = [[20.0, 20.0], [40.0, 20.0], [40.0, 40.0], [20.0, 40.0]]
[[objects]]
id = "circle"
circle = { center = [80.0, 30.0], radius = 10.0 }
"""


def validate_strict(path: str | Path) -> subprocess.CompletedProcess:
    """Run ../shared/tools/validate_mcap.py --strict on ``path``; skips the test when it is absent
    (call it last, after the test's own checks)."""
    return subprocess.run([sys.executable, str(shared_path(VALIDATOR)), str(path), "--strict"],
                          capture_output=True, text=True, timeout=120)


@contextlib.contextmanager
def router() -> Iterator[str]:
    """An in-process Zenoh router on a free tcp/127.0.0.1 port; yields its endpoint."""
    ep = f"tcp/127.0.0.1:{bus.free_port()}"
    session = zenoh.open(bus.router_config([ep]))
    try:
        yield ep
    finally:
        session.close()


@contextlib.contextmanager
def running_recorder(output: str | Path, endpoint: str, **kw: Any) -> Iterator[Recorder]:
    """A Recorder writing ``output`` in a background thread; finished on exit."""
    rec = Recorder(RecorderConfig(output=str(output), connect=[endpoint], quiet=True, **kw))
    rec.setup()
    stop = threading.Event()
    th = threading.Thread(target=rec.run, args=(stop,), daemon=True)
    th.start()
    try:
        yield rec
    finally:
        stop.set()
        th.join(timeout=30)
        rec.shutdown()


def fixture_mission() -> Mission:
    return mission_from([SQUARE, CIRCLE], robots=2, name="fixture")


@dataclass
class Traffic:
    """An ordered list of bus operations and what they should produce."""

    mission: Mission
    graph: Any
    ops: list[tuple[str, str, Any]] = field(default_factory=list)
    """("put", key, message) | ("raw", key, bytes) | ("token", key, None) | ("drop", key, None)."""
    lost: str = ""
    robots: tuple[str, ...] = ()

    def puts(self) -> list[tuple[str, Any]]:
        return [(k, v) for op, k, v in self.ops if op in ("put", "raw")]


def _walk(graph, steps) -> list[tuple[int, int, int, list[tuple[float, float]]]]:
    out = []
    for s in steps:
        e = graph.edges[s.edge]
        pts = [tuple(p) for p in e.waypoints]
        if s.start != e.u:
            pts.reverse()
        out.append((s.edge, s.start, s.end, pts))
    return out


def _samples(pts: list[tuple[float, float]], spacing: float) -> list[tuple[float, float, float]]:
    """Points every ``spacing`` along a polyline (with headings), endpoints included."""
    out = []
    for a, b in zip(pts, pts[1:]):
        d = math.dist(a, b)
        h = math.atan2(b[1] - a[1], b[0] - a[0])
        n = max(1, int(d // spacing))
        for i in range(n):
            f = i / n
            out.append((a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]), h))
    if pts:
        out.append((pts[-1][0], pts[-1][1], out[-1][2] if out else 0.0))
    return out


def mission_traffic(mission: Mission | None = None, spacing: float = 4.0) -> Traffic:
    """The fixture mission's bus traffic: r1 and r2 start, r2 is lost half-way,
    r1 takes its remaining edges under plan 2 and finishes at the depot."""
    mission = mission or fixture_mission()
    graph = build_graph(mission)
    net = network_from_graph(graph)
    sp = shortest_paths(net)
    plan = solve(net, sp, 2, method="paper")
    ks = bus.KeySpace(mission.name)
    digest = m.graph_digest(graph)
    robots = ("r1", "r2")
    tr = Traffic(mission=mission, graph=graph, robots=robots, lost="r2")
    ops = tr.ops
    for r in robots:
        ops.append(("token", ks.alive(r), None))
    ops.append(("token", ks.supervisor_alive, None))
    seq = {r: 0 for r in robots}
    done: dict[str, list[int]] = {r: [] for r in robots}

    def heartbeat(r: str, state: str, plan_seq: int) -> None:
        seq[r] += 1
        ops.append(("put", ks.heartbeat(r), m.Heartbeat(robot=r, seq=seq[r], state=state, plan_seq=plan_seq)))

    def tour_ops(r: str, plan_seq: int, tour, group) -> None:
        ops.append(("put", ks.assign(r), m.Assignment(plan_seq=plan_seq, robot=r, edges=list(group),
                                                      start_vertex=tour.start, end_vertex=tour.end,
                                                      graph_digest=digest)))
        wps: list[tuple[float, float]] = []
        for _e, _a, _b, pts in _walk(graph, tour.steps):
            wps += pts if not wps else pts[1:]
        ops.append(("put", ks.tour(r), m.TourReport(robot=r, plan_seq=plan_seq, start=tour.start, end=tour.end,
                                                    edges=[s.edge for s in tour.steps], waypoints=wps,
                                                    length=tour.length,
                                                    vertices=[tour.start] + [s.end for s in tour.steps])))

    def drive(r: str, plan_seq: int, tour, upto: int | None = None, renumber_last: bool = False) -> tuple[float, float]:
        """``renumber_last``: the last required edge finishes under plan_seq + 1 with tour_index -1,
        as an agent does when a revision arrives mid-edge."""
        walk = _walk(graph, tour.steps)
        last_req = max((i for i, w in enumerate(walk[:upto]) if graph.edges[w[0]].required), default=-1)
        remaining = tour.length
        x = y = 0.0
        for i, (edge, a, b, pts) in enumerate(walk[:upto]):
            ops.append(("put", ks.progress(r), m.Progress(robot=r, plan_seq=plan_seq, tour_index=i, edge=edge,
                                                          fraction=0.0, x=pts[0][0], y=pts[0][1], event="start",
                                                          edges_done=list(done[r]), from_vertex=a, to_vertex=b)))
            for x, y, h in _samples(pts, spacing):
                ops.append(("put", ks.pose(r), m.Pose(robot=r, x=x, y=y, heading=h, plan_seq=plan_seq,
                                                      state="driving", remaining=max(remaining, 0.0))))
            heartbeat(r, "driving", plan_seq)
            remaining -= graph.edges[edge].cost
            if graph.edges[edge].required and edge not in done[r]:
                done[r].append(edge)
            last = renumber_last and i == last_req
            ops.append(("put", ks.progress(r), m.Progress(robot=r, plan_seq=plan_seq + last, tour_index=-1 if last else i,
                                                          edge=edge, fraction=1.0, x=pts[-1][0], y=pts[-1][1], event="finish",
                                                          edges_done=list(done[r]), from_vertex=a, to_vertex=b)))
        return x, y

    for r, tour, group in zip(robots, plan.tours, plan.groups):
        tour_ops(r, 1, tour, group)
    ops.append(("put", ks.commands, m.CommandRecord(command=m.Pause(), reply=m.Reply(ok=True, command="Pause",
                                                                                     message="robots hold"))))
    ops.append(("put", ks.commands, m.CommandRecord(command=m.Resume(), reply=m.Reply(ok=True, command="Resume",
                                                                                      message="robots drive"))))
    # r2 drives half its tour and is lost; r1 finishes its own tour
    half = max(1, len(plan.tours[1].steps) // 2)
    drive("r2", 1, plan.tours[1], upto=half)
    ops.append(("raw", ks.pose("r2"), b"\x00garbage, not JSON\xff"))
    ops.append(("raw", ks.heartbeat("r1"), m.encode(m.Pose(robot="r1", x=0, y=0, heading=0, plan_seq=1,
                                                             state="driving", remaining=0))))  # wrong type
    ops.append(("drop", ks.alive("r2"), None))
    ops.append(("put", ks.events, m.MissionEvent(kind="lost", robot="r2", plan_seq=1, detail="liveliness token dropped")))
    drive("r1", 1, plan.tours[0], renumber_last=True)
    # revision: r1 takes every required edge not yet inspected
    left = [e for e in net.required if e not in set(done["r1"]) | set(done["r2"])]
    ops.append(("put", ks.events, m.MissionEvent(kind="replanned", plan_seq=2, robots=["r1"],
                                                 detail=f"{len(left)} edges left")))
    t2 = route(net, sp, left, graph.depot, graph.depot)
    tour_ops("r1", 2, t2, left)
    drive("r1", 2, t2)
    req = len(net.required)
    ops.append(("put", ks.status, m.MissionStatus(
        mission=mission.name, phase="finished", plan_seq=2, required=req, inspected=req, coverage=1.0,
        robots=[], dropped={"garbage": 1, "wrong_type": 1}, uninspected_objects=[], ignored=[], elapsed=12.5,
        graph_digest=digest)))
    ops.append(("put", ks.events, m.MissionEvent(kind="finished", plan_seq=2)))
    ops.append(("drop", ks.alive("r1"), None))
    return tr


def graph_queryable(session: zenoh.Session, mission: Mission, graph) -> Any:
    """Serve the mission's GraphMessage on bcov/M/supervisor/graph, like the supervisor."""
    ks = bus.KeySpace(mission.name)
    payload = m.encode(m.GraphMessage(mission=mission.name, digest=m.graph_digest(graph), speed=mission.team.speed,
                                      graph=graph))

    def on_query(query: zenoh.Query) -> None:
        query.reply(ks.graph, payload)

    return session.declare_queryable(ks.graph, on_query)


def publish(session: zenoh.Session, traffic: Traffic, pace: float = 0.0) -> int:
    """Publish ``traffic`` (reliable, BLOCK; waits for a subscriber on every key first).
    Returns the number of samples put."""
    pubs: dict[str, Any] = {}
    for _op, key, _v in traffic.ops:
        if _op in ("put", "raw") and key not in pubs:
            pubs[key] = bus.reliable_publisher(session, key)
    wait_until(lambda: all(p.matching_status.matching for p in pubs.values()), what="recorder subscription")
    tokens: dict[str, Any] = {}
    n = 0
    for op, key, val in traffic.ops:
        if op == "put":
            pubs[key].put(m.encode(val))
            n += 1
        elif op == "raw":
            pubs[key].put(val)
            n += 1
        elif op == "token":
            tokens[key] = session.liveliness().declare_token(key)
        elif op == "drop":
            tokens.pop(key).undeclare()
        if pace:
            time.sleep(pace)
    for t in tokens.values():
        t.undeclare()
    for p in pubs.values():
        p.undeclare()
    return n


def record_fixture(path: Path, *, with_mission: bool = True) -> Traffic:
    """Record the fixture mission to ``path`` through a real router and recorder."""
    traffic = mission_traffic()
    mission_file = path.with_suffix(".toml")
    mission_file.write_text(MISSION_TOML)
    with router() as ep:
        sup = zenoh.open(bus.client_config([ep]))
        try:
            q = graph_queryable(sup, traffic.mission, traffic.graph)
            kw = {"mission": str(mission_file)} if with_mission else {}
            with running_recorder(path, ep, **kw) as rec:
                wait_until(lambda: rec._digest != "", what="graph fetched")  # noqa: SLF001
                expected = rec.received + len(traffic.puts())
                publish(sup, traffic)
                wait_until(lambda: rec.received >= expected, what="every sample recorded")
                wait_until(lambda: rec.liveliness >= 6, what="liveliness changes")
            q.undeclare()
        finally:
            sup.close()
    return traffic


def rewrite_log(src: str | Path, dst: str | Path, *, drop_metadata: tuple[str, ...] = ()) -> None:
    """Copy a finished log without some metadata records (an older recorder's log)."""
    from mcap.writer import CompressionType, Writer

    from executive.log_tools import read_log

    log = read_log(str(src))
    with open(dst, "wb") as f:
        w = Writer(f, compression=CompressionType.NONE)
        w.start(profile="", library="test rewrite")
        sid = {s.id: w.register_schema(s.name, s.encoding, bytes(s.data)) for s in log.schemas}
        cid = {c.topic: w.register_channel(c.topic, c.message_encoding, sid.get(c.schema_id, 0))
               for c in log.channel_records}
        for md in log.metadata_records:
            if md.name not in drop_metadata:
                w.add_metadata(md.name, dict(md.metadata))
        for lm in log.messages:
            w.add_message(cid[lm.topic], log_time=lm.log_time, data=lm.data, publish_time=lm.publish_time)
        w.finish()
