"""Post-mission analysis of recorder logs (issue 6): read, summarise, reconstruct
the driven paths, replay on Zenoh, recover a crashed recording.

The log is the record of truth of a mission of Williams & Burdick (ICRA 2006):
assignments and revisions (Sections IV-V), progress and poses.  ``read_log``
reads a file as a plain record stream (so a crashed file can be recovered up to
its last complete chunk) and refuses a file that is not MCAP, corrupt, or cut
off, with a :class:`LogFileError` (the CLI's exit 2) that points at
``log recover``.
"""

from __future__ import annotations

import contextlib
import math
import os
import time
from collections import Counter, defaultdict
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Annotated, Any

import msgspec
from mcap.records import Attachment, Channel, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from executive import bus
from executive import messages as m
from planner.errors import PlannerError
from planner.graph import driven_waypoints

__all__ = [
    "LogFileError",
    "LogMessage",
    "Log",
    "read_log",
    "LogInfo",
    "log_info",
    "format_info",
    "RobotPath",
    "driven_paths",
    "paths_json",
    "RecoverResult",
    "recover",
    "replay",
    "log_mission",
    "log_graph",
    "site_objects",
    "typed_messages",
    "CheckResult",
    "check_log",
]

_MAGIC = b"\x89MCAP0\r\n"


class LogFileError(PlannerError):
    """The file is not a readable, complete MCAP log."""


@dataclass(frozen=True)
class LogMessage:
    """One recorded message: channel topic, schema name, times (ns) and the payload bytes."""

    topic: str
    schema: str
    log_time: int
    publish_time: int
    data: bytes


@dataclass
class Log:
    """Everything in a log, in file order."""

    path: str
    messages: list[LogMessage]
    metadata: dict[str, dict[str, str]]
    channels: dict[str, str]
    """topic -> schema name ("" for schemaless)."""
    complete: bool
    """A footer was read (the recording was finished)."""
    problem: str = ""
    """Why reading stopped early ("" when it did not)."""
    bytes_read: int = 0
    schemas: list[Schema] = field(default_factory=list)
    channel_records: list[Channel] = field(default_factory=list)
    attachments: list[Attachment] = field(default_factory=list)
    metadata_records: list[Metadata] = field(default_factory=list)
    header: Header | None = None


def _check_magic(path: str) -> int:
    if not os.path.isfile(path):
        raise LogFileError(f"{path}: no such file")
    size = os.path.getsize(path)
    with open(path, "rb") as f:
        head = f.read(len(_MAGIC))
    if head != _MAGIC:
        raise LogFileError(f"{path}: not an MCAP file (bad magic bytes)")
    return size


def read_log(path: str, *, allow_incomplete: bool = False) -> Log:
    """Read every record of ``path``.  Unless ``allow_incomplete``, a file that is cut off
    (no footer: the recorder was killed) or corrupt raises :class:`LogFileError`."""
    size = _check_magic(path)
    log = Log(path=path, messages=[], metadata={}, channels={}, complete=False)
    schemas: dict[int, Schema] = {}
    chans: dict[int, tuple[str, str]] = {}
    with open(path, "rb") as f:
        reader = StreamReader(f, skip_magic=False, validate_crcs=True)
        good = len(_MAGIC)
        try:
            for rec in reader.records:
                if isinstance(rec, Header):
                    log.header = rec
                elif isinstance(rec, Schema):
                    if rec.id not in schemas:
                        log.schemas.append(rec)
                    schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    if rec.id not in chans:
                        log.channel_records.append(rec)
                        name = schemas[rec.schema_id].name if rec.schema_id in schemas else ""
                        chans[rec.id] = (rec.topic, name)
                        log.channels[rec.topic] = name
                elif isinstance(rec, Message):
                    topic, name = chans.get(rec.channel_id, ("", ""))
                    if not topic:
                        raise ValueError(f"message for undefined channel {rec.channel_id}")
                    log.messages.append(LogMessage(topic, name, rec.log_time, rec.publish_time, bytes(rec.data)))
                elif isinstance(rec, Metadata):
                    log.metadata[rec.name] = dict(rec.metadata)
                    log.metadata_records.append(rec)
                elif isinstance(rec, Attachment):
                    log.attachments.append(rec)
                elif isinstance(rec, Footer):
                    log.complete = True
                good = f.tell()
        except Exception as exc:  # noqa: BLE001 - any reader failure is a damaged file
            pos = f.tell()
            why = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
            if pos >= size:
                log.problem = f"cut off in the middle of a record after byte {good} of {size}"
            else:
                log.problem = f"corrupt record near byte {pos} of {size} ({why})"
        log.bytes_read = good
    if not log.complete and not log.problem:
        log.problem = "no footer (the recording was not finished)"
    if not allow_incomplete and (log.problem or not log.complete):
        hint = f"; run `bcov-mission log recover {path}` to save every complete chunk"
        raise LogFileError(f"{path}: {log.problem}{hint}")
    return log


# --- decoding helpers ----------------------------------------------------------------

def _decode(msg: LogMessage) -> Any | None:
    d = bus.decoder(msg.topic)
    if d is None:
        return None
    try:
        return d.decode(msg.data)
    except (msgspec.DecodeError, UnicodeDecodeError, ValueError):
        return None


def typed_messages(log: Log, tp: type) -> list[tuple[LogMessage, Any]]:
    """The messages of ``log`` recorded with schema ``bcov.<tp>`` that decode as ``tp``."""
    out = []
    for lm in log.messages:
        if lm.schema == f"bcov.{tp.__name__}":
            obj = _decode(lm)
            if isinstance(obj, tp):
                out.append((lm, obj))
    return out


def log_mission(log: Log) -> Any | None:
    """The Mission recorded in the metadata (``--mission``), or None."""
    text = log.metadata.get("mission", {}).get("text")
    if not text:
        return None
    from planner.mission import loads

    try:
        return loads(text, source=log.metadata["mission"].get("path", "<log metadata>"))
    except PlannerError:
        return None


def log_graph(log: Log) -> Any | None:
    """The last GraphMessage recorded (the recorder queries the supervisor), or None."""
    graphs = typed_messages(log, m.GraphMessage)
    return graphs[-1][1] if graphs else None


# --- what the mission accepted ---------------------------------------------------------

PATH_GAP_S = 2.0
"""A robot's samples further apart than this (s) are a hole in the log: its path is split there,
never joined by a straight line (poses come at 10 Hz)."""


def _key_robot(topic: str) -> str | None:
    parsed = bus.parse_key(topic)
    return parsed[2] if parsed is not None and parsed[1] in ("robot", "assign") else None


def issued_orders(log: Log) -> dict[str, set[int]] | None:
    """robot -> the plan_seqs the mission issued to it: assignments on the robot's own key, under
    plan_seq >= 1, on a graph the supervisor served (a recorded GraphMessage whose digest verifies).
    Traffic from anyone else (fuzzing, a replay, a robot the mission never planned for) names
    other robots, plan_seqs or graphs, and is not the mission's.  None when the log holds no order
    at all (a recording of poses only): then nothing can be told apart and every sample is taken."""
    graphs = {g.digest for _, g in typed_messages(log, m.GraphMessage) if m.graph_digest(g.graph) == g.digest}
    out: dict[str, set[int]] = defaultdict(set)
    for lm, a in typed_messages(log, m.Assignment):
        if a.plan_seq >= 1 and a.graph_digest in graphs and _key_robot(lm.topic) == a.robot:
            out[a.robot].add(a.plan_seq)
    return dict(out) if out else None


def _accepted(issued: dict[str, set[int]] | None, lm: LogMessage, robot: str, plan_seq: int) -> bool:
    """A robot sample the mission accepts: on its own key, from a robot it planned for, under a
    plan_seq it issued to that robot (its poses before its first order, at the depot, are left out)."""
    if issued is None:
        return _key_robot(lm.topic) == robot
    seqs = issued.get(robot)
    return seqs is not None and _key_robot(lm.topic) == robot and plan_seq in seqs


def _site_box(log: Log) -> tuple[float, float, float, float] | None:
    """(xmin, ymin, xmax, ymax) of every recorded graph's waypoints, grown by half its size:
    a pose outside it is not a robot of this site."""
    pts = [p for _, g in typed_messages(log, m.GraphMessage) for e in g.graph.edges for p in e.waypoints]
    pts += [(v.x, v.y) for _, g in typed_messages(log, m.GraphMessage) for v in g.graph.vertices]
    if not pts:
        return None
    xs, ys = [p[0] for p in pts], [p[1] for p in pts]
    pad = 0.5 * max(max(xs) - min(xs), max(ys) - min(ys), 1.0)
    return min(xs) - pad, min(ys) - pad, max(xs) + pad, max(ys) + pad


# --- paths ---------------------------------------------------------------------------


@dataclass
class RobotPath:
    """One robot's driven path (``partial``: the robot was lost before it finished)."""

    robot: str
    partial: bool
    waypoints: list[tuple[float, float]]
    times: list[float]
    """log_time (seconds since the epoch) of each waypoint that came from a pose."""
    breaks: list[int] = field(default_factory=list)
    """Indices into ``waypoints`` where a new piece starts after a hole in the log (PATH_GAP_S)."""

    def pieces(self) -> list[list[tuple[float, float]]]:
        """The path split at its holes: each piece was driven; nothing is known between them."""
        cuts = [0, *self.breaks, len(self.waypoints)]
        return [self.waypoints[a:b] for a, b in zip(cuts, cuts[1:]) if b > a]


def _lost_robots(log: Log) -> set[str]:
    """Robots the supervisor declared lost while the mission was running and before they
    were home (agents leaving after the end, or after driving home, are not lost)."""
    end = next((lm.log_time for lm, ev in typed_messages(log, m.MissionEvent) if ev.kind in bus.TERMINAL_PHASES), None)
    states: dict[str, list[tuple[int, str]]] = defaultdict(list)
    for lm, p in typed_messages(log, m.Pose):
        states[p.robot].append((lm.log_time, p.state))
    lost = set()
    for lm, ev in typed_messages(log, m.MissionEvent):
        if ev.kind != "lost" or not ev.robot or (end is not None and lm.log_time >= end):
            continue
        before = [st for t, st in states.get(ev.robot, []) if t <= lm.log_time]
        if before and before[-1] == "home":
            continue
        lost.add(ev.robot)
    return lost


def _graphs_by_plan_seq(log: Log) -> Callable[[int], Any]:
    """``edges(plan_seq)``: the edges of the graph a plan was made on (Assignment.graph_digest ->
    the GraphMessage of that digest); () when that graph is not in the log."""
    graphs = {g.digest: g.graph.edges for _, g in typed_messages(log, m.GraphMessage)}
    last = typed_messages(log, m.GraphMessage)[-1][1].graph.edges if graphs else ()
    seqs: dict[int, str] = {}
    for _, a in typed_messages(log, m.Assignment):
        seqs.setdefault(a.plan_seq, a.graph_digest)
    order = sorted(seqs)

    def edges(plan_seq: int):
        if not order:
            return last  # no assignment recorded: one graph
        import bisect

        i = bisect.bisect_right(order, plan_seq) - 1
        return graphs.get(seqs[order[max(i, 0)]], ())

    return edges


def _at(p: tuple[float, float], q: tuple[float, float]) -> bool:
    """``q`` is the point ``p`` (a Progress position against a waypoint), to float round-off."""
    return math.dist(p, q) <= 1e-6 * max(1.0, abs(p[0]), abs(p[1]))


def _kept_across_graph_change(start: Any, finish: Any, edges_of: Callable[[int], Any]) -> list[tuple[float, float]] | None:
    """The waypoints of ``start``'s edge when the robot kept driving it through a graph change
    (add-object, a detection): the agent then finishes it as a leg of no edge (-1), at the
    edge's far end.  None when it did not end there (it turned back or stopped: poses tell)."""
    edges = edges_of(start.plan_seq)
    if finish.edge >= 0 or not 0 <= start.edge < len(edges):
        return None
    pts = driven_waypoints(edges[start.edge], start.from_vertex)
    if len(pts) < 2 or start.from_vertex < 0:
        return None
    return pts if _at(pts[-1], (finish.x, finish.y)) else None


def _from_where_it_started(pts: list[tuple[float, float]], at: tuple[float, float]) -> list[tuple[float, float]]:
    """The part of an edge's driven polyline ``pts`` from the point nearest ``at`` (the position of its
    ``start`` Progress) on.  A leg starts at its first vertex except a turn-back: the agent restarts the
    edge from the far vertex (``from_vertex``) where it turned, mid-edge, and drives back; the far
    part was never driven.  Unchanged when ``at`` is the first waypoint."""
    if len(pts) < 2 or _at(pts[0], at):
        return pts
    from shapely import LineString, Point
    from shapely.ops import substring

    line = LineString(pts)
    d = line.project(Point(at))
    if d >= line.length:
        return [pts[-1]]
    return [tuple(p) for p in substring(line, d, line.length).coords]


def _whole_edge(finish: Any, edges_of: Callable[[int], Any]) -> list[tuple[float, float]] | None:
    """The waypoints of a finished edge whose start nobody recorded, when the finish says the robot
    drove all of it: from a vertex of the edge (``from_vertex``) to its far end, where it is now.
    An agent cut from the router finishes the edge it was on after the link heals: its CutReport's
    trail stops where contact came back, the start was never heard, and the stretch from there to
    the edge's end is in no pose.  Returned as a piece of its own (no line from the poses to it).
    Only for a leg of the tour proper (``tour_index`` >= 0: a whole edge, vertex to vertex); None for
    the legs before it, which may begin mid-edge (a turn-back), and for a leg that ended elsewhere."""
    edges = edges_of(finish.plan_seq)
    if finish.tour_index < 0 or finish.from_vertex < 0 or not 0 <= finish.edge < len(edges):
        return None  # legs before the tour (a turn-back, the edge being finished) may begin mid-edge
    e = edges[finish.edge]
    if finish.from_vertex not in (e.u, e.v):
        return None
    pts = driven_waypoints(e, finish.from_vertex)
    if len(pts) < 2:
        return None
    return pts if _at(pts[-1], (finish.x, finish.y)) else None


def driven_paths(log: Log, *, use_progress: bool = True) -> list[RobotPath]:
    """Each robot's driven path, from its recorded poses in log_time order.

    With ``use_progress`` and a recorded graph, the poses between an edge's
    Progress ``start`` and ``finish`` are replaced by that edge's waypoints (in the
    driven direction), taken from the graph of the progress' plan_seq (after
    add-object edge ids name another graph): poses are samples, the edge
    polyline is what was driven.
    ``partial`` is True for a robot the supervisor declared lost."""
    lost = _lost_robots(log)
    issued = issued_orders(log)
    edges_of = _graphs_by_plan_seq(log) if use_progress else (lambda seq: ())
    poses: dict[str, list[tuple[int, float, float]]] = defaultdict(list)
    box = _site_box(log) or (-math.inf, -math.inf, math.inf, math.inf)
    for lm, p in typed_messages(log, m.Pose):
        if _accepted(issued, lm, p.robot, p.plan_seq) and box[0] <= p.x <= box[2] and box[1] <= p.y <= box[3]:
            poses[p.robot].append((lm.log_time, p.x, p.y))
    windows: dict[str, list[tuple[int, int, list[tuple[float, float]]]]] = defaultdict(list)
    unstarted: dict[str, list[list[tuple[float, float]]]] = defaultdict(list)
    if use_progress:
        open_: dict[str, tuple[int, Any]] = {}
        for lm, pr in typed_messages(log, m.Progress):
            if not _accepted(issued, lm, pr.robot, pr.plan_seq):
                continue
            if pr.event == "start":
                open_[pr.robot] = (lm.log_time, pr)
            elif pr.event == "finish":
                st = open_.pop(pr.robot, None)
                if st is not None and st[1].edge != pr.edge:  # a revision may renumber the tour mid-edge
                    pts = _kept_across_graph_change(st[1], pr, edges_of)
                    if pts:
                        windows[pr.robot].append((st[0], lm.log_time, pts))
                        continue
                    st = None  # the start heard was an earlier edge's
                if st is None:  # its start went unheard (a partition, a late recorder): see _whole_edge
                    if pts := _whole_edge(pr, edges_of):
                        unstarted[pr.robot].append(pts)
                    continue
                edges = edges_of(pr.plan_seq)  # the graph of that plan (add-object renumbers the edges)
                if not 0 <= pr.edge < len(edges) or edges is not edges_of(st[1].plan_seq):
                    continue
                e = edges[pr.edge]
                frm = st[1].from_vertex if st[1].from_vertex >= 0 else pr.from_vertex
                pts = driven_waypoints(e, frm)
                if frm < 0 and st[1].x is not None and pts:
                    d0 = math.dist((st[1].x, st[1].y), pts[0])
                    d1 = math.dist((st[1].x, st[1].y), pts[-1])
                    if d1 < d0:
                        pts.reverse()
                windows[pr.robot].append((st[0], lm.log_time, _from_where_it_started(pts, (st[1].x, st[1].y))))
    cut_pieces = _cut_pieces(log, issued, edges_of, box) if use_progress else {}
    for robot, pieces in unstarted.items():
        cut_pieces.setdefault(robot, []).extend(pieces)
    out = []
    for robot in sorted(set(poses) | set(windows) | set(cut_pieces), key=bus.robot_order):
        seq: list[tuple[int, list[tuple[float, float]], bool]] = []
        for t, x, y in poses.get(robot, []):
            seq.append((t, [(x, y)], True))
        wins = sorted(windows.get(robot, []))
        # drop poses inside a finished edge's window, insert the edge polyline instead
        kept = [s for s in seq if not any(a <= s[0] <= b for a, b, _ in wins)]
        kept = [(t, t, pts, True) for t, pts, _ in kept] + [(a, b, pts, False) for a, b, pts in wins]
        kept.sort(key=lambda s: s[0])
        wps: list[tuple[float, float]] = []
        times: list[float] = []
        breaks: list[int] = []
        last_t: int | None = None
        for t, t_end, pts, from_pose in kept:
            if last_t is not None and (t - last_t) / 1e9 > PATH_GAP_S and wps:
                breaks.append(len(wps))  # a hole: the next piece starts here, no line across it
            last_t = max(t_end, last_t or t_end)
            for p in pts:
                if not wps or math.dist(wps[-1], p) > 1e-9 or (breaks and breaks[-1] == len(wps)):
                    wps.append(p)
                    if from_pose:
                        times.append(t / 1e9)
        for piece in cut_pieces.get(robot, []):
            breaks.append(len(wps))  # driven while nobody heard it: a piece of its own
            wps.extend(piece)
        out.append(RobotPath(robot, robot in lost, wps, times, breaks))
    return out


def _cut_pieces(log: Log, issued: dict[str, set[int]] | None, edges_of: Callable[[int], Any],
                box: tuple[float, float, float, float]) -> dict[str, list[list[tuple[float, float]]]]:
    """robot -> what it drove while cut from the supervisor, from its CutReports (accepted as its
    poses are: its own key, a plan_seq the mission issued it): the polylines of the edges it
    finished, one piece per run of consecutive steps (a re-sent report counts once), and its
    trail, the positions nobody received (on the site), as a piece of its own: the edge it was
    half-way along when the link healed has no recorded start, and only its trail shows that half."""
    out: dict[str, list[list[tuple[float, float]]]] = defaultdict(list)
    seen: set[tuple[str, str, int]] = set()
    for lm, rep in typed_messages(log, m.CutReport):
        if not _accepted(issued, lm, rep.robot, rep.plan_seq) or (rep.robot, rep.session, rep.seq) in seen:
            continue
        seen.add((rep.robot, rep.session, rep.seq))
        edges = edges_of(rep.plan_seq)
        piece: list[tuple[float, float]] = []
        prev = None
        for e, a, b in rep.steps:
            if not 0 <= e < len(edges) or a not in (edges[e].u, edges[e].v):
                continue
            if prev is not None and a != prev and piece:
                out[rep.robot].append(piece)
                piece = []
            piece.extend(driven_waypoints(edges[e], a))
            prev = b
        if piece:
            out[rep.robot].append(piece)
        trail = [(x, y) for x, y in rep.trail if box[0] <= x <= box[2] and box[1] <= y <= box[3]]
        if len(trail) >= 2:
            out[rep.robot].append(trail)
    return out


def paths_json(paths: list[RobotPath]) -> dict[str, Any]:
    """The simulator's JSON shape: ``{"tours": [{"robot", "partial", "waypoints"}]}``."""
    return {"tours": [{"robot": p.robot, "partial": p.partial, "waypoints": [[x, y] for x, y in piece],
                       **({"piece": i} if len(p.breaks) else {})}
                      for p in paths for i, piece in enumerate(p.pieces() or [[]])]}


# --- info ----------------------------------------------------------------------------


@dataclass
class LogInfo:
    """What ``log info`` reports (``log info --json``; ``schema --log-info`` gives each field's unit)."""

    path: Annotated[str, msgspec.Meta(description="The log file [path]")]
    mission: Annotated[str, msgspec.Meta(description="Mission name [name]")]
    start: Annotated[float, msgspec.Meta(description="First message's log time [Unix time, s]")]
    end: Annotated[float, msgspec.Meta(description="Last message's log time [Unix time, s]")]
    duration: Annotated[float, msgspec.Meta(description="end - start [s]")]
    robots: Annotated[list[str], msgspec.Meta(description="Robots seen on the bus [robot ids]")]
    lost: Annotated[list[str], msgspec.Meta(description="Robots the supervisor declared lost [robot ids]")]
    plan_seqs: Annotated[list[int], msgspec.Meta(description="plan_seq of every recorded assignment [sequence numbers]")]
    revisions: Annotated[int, msgspec.Meta(description="Plan revisions [count]")]
    events: Annotated[dict[str, int], msgspec.Meta(description="Mission events by kind [count]")]
    commands: Annotated[list[str], msgspec.Meta(description="Operator commands handled, in order [command names]")]
    channels: Annotated[dict[str, int], msgspec.Meta(description="Messages per channel [count]")]
    total_messages: Annotated[int, msgspec.Meta(description="Messages in the log [count]")]
    malformed: Annotated[int, msgspec.Meta(description="Samples the recorder could not decode [count]")]
    dropped: Annotated[dict[str, int], msgspec.Meta(description="Bad messages the supervisor dropped, by reason, at the last status [count]")]
    phase: Annotated[str, msgspec.Meta(description="Mission phase at the last status [enum]")]
    coverage_status: Annotated[float | None, msgspec.Meta(description="Required edges inspected, from the last MissionStatus [fraction in 0..1]")]
    coverage_recomputed: Annotated[float | None, msgspec.Meta(
        description="Boundary coverage of the driven paths by planner.coverage, when the mission is known [fraction in 0..1]")]
    complete: Annotated[bool, msgspec.Meta(description="The log has its footer (closed cleanly) [bool]")]


def site_objects(log: Log, mission: Any) -> tuple[list[Any], set[str]]:
    """The mission's objects plus those added by successful AddObject commands, and the
    ids ignored by successful Ignore commands."""
    objects = list(mission.objects) if mission is not None else []
    ignored: set[str] = set()
    for _lm, rec in typed_messages(log, m.CommandRecord):
        if not rec.reply.ok:
            continue
        if isinstance(rec.command, m.AddObject):
            known = {o.id for o in objects}
            objects += [o for o in rec.command.objects if o.id not in known]
        elif isinstance(rec.command, m.Ignore):
            ignored |= set(rec.command.ids)
    return objects, ignored


def _coverage_fraction(log: Log, mission: Any, paths: list[RobotPath]) -> float | None:
    """planner.coverage of the driven paths over the objects still required (a fraction in [0, 1])."""
    from planner.coverage import coverage

    objects, ignored = site_objects(log, mission)
    try:
        return float(coverage([o for o in objects if o.id not in ignored], mission.sensor,
                              [piece for p in paths for piece in p.pieces()]).overall_pct) / 100.0
    except PlannerError:
        return None


def log_info(log: Log) -> LogInfo:
    """Summarise a log: duration, robots (lost ones), revisions, events, commands,
    messages per channel, drops, and coverage (last status and recomputed)."""
    times = [lm.log_time for lm in log.messages]
    start = min(times) / 1e9 if times else 0.0
    end = max(times) / 1e9 if times else 0.0
    missions: set[str] = set()
    for topic in log.channels:
        parts = topic.split("/")
        if parts[0] == "bcov" and len(parts) >= 3:
            missions.add(parts[1])
    issued = issued_orders(log) or {}  # robots and plans the mission issued; other traffic is not the mission
    robots = set(issued)
    plan_seqs = sorted(set().union(*issued.values())) if issued else []
    events = Counter(ev.kind for _lm, ev in typed_messages(log, m.MissionEvent))
    commands = [type(c.command).__name__ for _lm, c in typed_messages(log, m.CommandRecord)]
    counts = Counter(lm.topic for lm in log.messages)
    statuses = typed_messages(log, m.MissionStatus)
    last = statuses[-1][1] if statuses else None
    mission = log_mission(log)
    cov = _coverage_fraction(log, mission, driven_paths(log)) if mission is not None else None
    name = mission.name if mission is not None else (last.mission if last is not None else ", ".join(sorted(missions)))
    revisions = max(len(plan_seqs) - 1, events.get("replanned", 0), 0)
    return LogInfo(
        path=log.path, mission=name, start=start, end=end,
        duration=(max(times) - min(times)) / 1e9 if times else 0.0,  # from ns: no float cancellation
        robots=sorted(robots, key=bus.robot_order), lost=sorted(_lost_robots(log), key=bus.robot_order), plan_seqs=plan_seqs, revisions=revisions,
        events=dict(sorted(events.items())), commands=commands, channels=dict(sorted(counts.items())),
        total_messages=len(log.messages), malformed=counts.get("/recorder/malformed", 0),
        dropped=dict(last.dropped) if last is not None else {}, phase=last.phase if last is not None else "",
        coverage_status=last.coverage if last is not None else None, coverage_recomputed=cov,
        complete=log.complete)


def format_info(info: LogInfo) -> str:
    """The human-readable ``log info`` text."""
    lines = [
        f"log:        {info.path}",
        f"mission:    {info.mission or '-'}",
        f"duration:   {info.duration:.1f} s ({time.strftime('%Y-%m-%d %H:%M:%S', time.gmtime(info.start))} UTC"
        f" .. {time.strftime('%H:%M:%S', time.gmtime(info.end))})",
        f"robots:     {len(info.robots)} ({', '.join(info.robots) or '-'}); lost: {', '.join(info.lost) or 'none'}",
        f"revisions:  {info.revisions} (plan_seq {', '.join(map(str, info.plan_seqs)) or '-'})",
        f"events:     {', '.join(f'{k} {v}' for k, v in info.events.items()) or 'none'}",
        f"commands:   {len(info.commands)}" + (f" ({', '.join(info.commands)})" if info.commands else ""),
        f"dropped:    {sum(info.dropped.values())} by the supervisor"
        + (f" ({', '.join(f'{k} {v}' for k, v in sorted(info.dropped.items()))})" if info.dropped else "")
        + f"; malformed samples seen by the recorder: {info.malformed}",
    ]
    cov = []
    if info.coverage_status is not None:
        cov.append(f"{100.0 * info.coverage_status:.1f}% of required edges inspected (last status, phase {info.phase})")
    if info.coverage_recomputed is not None:
        cov.append(f"{100.0 * info.coverage_recomputed:.1f}% of the boundary by planner.coverage of the driven paths")
    lines.append(f"coverage:   {'; '.join(cov) if cov else 'unknown (no MissionStatus and no mission file in the log)'}")
    lines.append(f"messages:   {info.total_messages} in {len(info.channels)} channels")
    width = max((len(t) for t in info.channels), default=0)
    for topic, n in info.channels.items():
        lines.append(f"  {topic:<{width}}  {n:>8}")
    return "\n".join(lines)


# --- recover -------------------------------------------------------------------------


@dataclass
class RecoverResult:
    """What ``log recover`` saved (``complete``: the input had a footer already)."""

    output: str
    messages: int
    channels: int
    complete: bool
    problem: str
    bytes_kept: int
    bytes_total: int


def recover(path: str, output: str, parts: Sequence[str] = ()) -> RecoverResult:
    """Copy every complete record of ``path`` (every complete chunk of a crashed
    recording) into a finished, indexed MCAP file ``output``; with ``parts`` (the files
    of a recorder restarted by ``start``), their records too: one file, messages in
    log_time order, the holes between the parts left as holes."""
    paths = [path, *parts]
    if any(os.path.abspath(p) == os.path.abspath(output) for p in paths):
        raise LogFileError(f"{output}: the output must differ from the input")
    logs = [read_log(p, allow_incomplete=True) for p in paths]
    for p, log in zip(paths, logs):
        if log.problem.startswith("corrupt") and not log.messages:
            raise LogFileError(f"{p}: {log.problem}; nothing to recover")
    first = logs[0]
    with open(output, "wb") as f:
        w = Writer(f, compression=CompressionType.NONE)
        h = first.header
        w.start(profile=h.profile if h else "", library=h.library if h else "bcov-mission recover")
        sid: dict[str, int] = {}
        cid: dict[str, int] = {}
        for log in logs:
            for s in log.schemas:
                if s.name not in sid:
                    sid[s.name] = w.register_schema(s.name, s.encoding, bytes(s.data))
            for c in log.channel_records:
                if c.topic in cid:
                    continue
                schema_name = next((s.name for s in log.schemas if s.id == c.schema_id), None)
                cid[c.topic] = w.register_channel(c.topic, c.message_encoding,
                                                  sid[schema_name] if schema_name else 0, dict(c.metadata))
        names: set[str] = set()
        for log in logs:
            for md in log.metadata_records:
                if md.name not in names:
                    names.add(md.name)
                    w.add_metadata(md.name, dict(md.metadata))
            for a in log.attachments:
                w.add_attachment(a.create_time, a.log_time, a.name, a.media_type, bytes(a.data))
        messages = sorted((lm for log in logs for lm in log.messages), key=lambda lm: lm.log_time)
        for lm in messages:
            w.add_message(cid[lm.topic], log_time=lm.log_time, data=lm.data, publish_time=lm.publish_time)
        w.add_metadata("recovered", {"source": ", ".join(paths), "problem": "; ".join(lg.problem for lg in logs if lg.problem) or "none",
                                     "bytes_kept": str(sum(lg.bytes_read for lg in logs)),
                                     "bytes_total": str(sum(os.path.getsize(p) for p in paths))})
        w.finish()
    return RecoverResult(output, len(messages), len(cid), all(lg.complete for lg in logs),
                         "; ".join(lg.problem for lg in logs if lg.problem), sum(lg.bytes_read for lg in logs),
                         sum(os.path.getsize(p) for p in paths))


# --- replay --------------------------------------------------------------------------


REPLAY_PREFIX = "replay"
"""Key prefix a replay publishes under by default: ``replay/bcov/M/...`` reaches no live mission."""


def replay(log: Log, session: Any, *, speed: float = 1.0, wait: float = 0.0,
           clock: Callable[[], float] = time.monotonic, sleep: Callable[[float], None] = time.sleep,
           on_message: Callable[[LogMessage], None] | None = None, linger: float = 1.0,
           prefix: str = REPLAY_PREFIX) -> int:
    """Re-publish the recorded bus traffic (``bcov/...`` channels, and liveliness tokens
    from ``/liveliness``) on ``session`` at ``speed`` times real time, under ``prefix/``
    (``""``: the original key expressions, into a live mission), reliable with congestion
    control BLOCK.  ``wait``: seconds to wait for a subscriber to match the first key before
    starting; ``linger``: seconds to keep going after the last sample so the transmit queue
    empties.  Returns the samples published."""
    import json

    import zenoh

    if not speed > 0 or not math.isfinite(speed):
        raise LogFileError(f"--speed must be a positive number, got {speed}")
    traffic = [lm for lm in log.messages if lm.topic.startswith("bcov/") or lm.topic == "/liveliness"]
    traffic.sort(key=lambda lm: lm.log_time)
    with contextlib.ExitStack() as stack:
        pubs: dict[str, Any] = {}
        tokens: dict[str, Any] = {}

        def keyed(key: str) -> str:
            return f"{prefix}/{key}" if prefix else key

        def publisher(key: str) -> Any:
            key = keyed(key)
            p = pubs.get(key)
            if p is None:
                p = pubs[key] = stack.enter_context(session.declare_publisher(
                    key, congestion_control=zenoh.CongestionControl.BLOCK, reliability=zenoh.Reliability.RELIABLE))
            return p

        def linger_then_close() -> None:
            # Zenoh has no flush: samples still in the transmit queue are lost if the session
            # closes at once, so give them time to leave (BLOCK keeps that queue short).
            if linger > 0:
                sleep(linger)

        def undeclare_tokens() -> None:  # the tokens a recorded delete has not undeclared yet
            for tok in tokens.values():
                tok.undeclare()

        # Callbacks run last-in first-out: publishers, then tokens, then the linger.
        stack.callback(linger_then_close)
        stack.callback(undeclare_tokens)
        sent = 0
        if traffic and wait > 0:
            first = next((lm.topic for lm in traffic if lm.topic.startswith("bcov/")), None)
            if first is not None:
                p = publisher(first)
                deadline = clock() + wait
                while not p.matching_status.matching and clock() < deadline:
                    sleep(0.01)
        t0_log = traffic[0].log_time if traffic else 0
        t0 = clock()
        for lm in traffic:
            due = t0 + (lm.log_time - t0_log) / 1e9 / speed
            delay = due - clock()
            if delay > 0:
                sleep(delay)
            if lm.topic == "/liveliness":
                try:
                    ev = json.loads(lm.data)
                except ValueError:
                    continue
                key, kind = ev.get("key"), ev.get("kind")
                if not isinstance(key, str):
                    continue
                if kind == "put" and key not in tokens:
                    tokens[key] = session.liveliness().declare_token(keyed(key))
                elif kind == "delete" and key in tokens:
                    tokens.pop(key).undeclare()
            else:
                publisher(lm.topic).put(lm.data)
            sent += 1
            if on_message is not None:
                on_message(lm)
    return sent


# --- log check: replay the event log through the mission core ------------------------


@dataclass(frozen=True)
class CheckResult:
    """What ``log check`` found: ``difference`` is "" when every recorded assignment was re-derived."""

    events: int
    assignments: int
    revisions: int
    difference: str = ""

    @property
    def ok(self) -> bool:
        return not self.difference


def _fenced(records) -> list:
    """The one event stream of a mission across failovers, in seq order: a record of epoch e stands
    unless a higher epoch took over at or before its seq (a deposed supervisor that went on for a
    moment after a partition healed forked the stream; its records, like its orders, are ignored)."""
    recs = list(records)
    first: dict[int, int] = {}
    for r in recs:
        first[r.epoch] = min(first.get(r.epoch, r.seq), r.seq)
    by_seq: dict[int, Any] = {}
    for r in recs:
        if any(e > r.epoch and q <= r.seq for e, q in first.items()):
            continue
        if r.seq not in by_seq or r.epoch > by_seq[r.seq].epoch:
            by_seq[r.seq] = r
    return [by_seq[q] for q in sorted(by_seq)]


def check_log(log: Log) -> CheckResult:
    """Re-derive every order of a recorded mission from its event log (``bcov/M/supervisor/core``)
    through ``planner.mission_core`` and confirm each recorded Assignment; stop at the first difference."""
    from planner import mission_core as core

    recs = _fenced(r for _, r in typed_messages(log, m.CoreRecord))
    if not recs:
        return CheckResult(0, 0, 0, "the log holds no mission core events (bcov/M/supervisor/core)")
    for i, r in enumerate(recs):
        if r.seq != i + 1:
            return CheckResult(i, 0, 0, f"core event {i + 1} is missing from the log (the next recorded is {r.seq})")
    if not isinstance(recs[0].event, core.Started):
        return CheckResult(0, 0, 0, f"the event log starts with {type(recs[0].event).__name__}, not Started (recorder started late?)")
    recorded: dict[tuple[str, int], Any] = {}
    for _, a in typed_messages(log, m.Assignment):
        recorded.setdefault((a.robot, a.plan_seq), a)
    fields = [f for f in m.Assignment.__struct_fields__ if f != "stamp"]
    derived: set[tuple[str, int]] = set()
    confirmed = revisions = 0
    n = 0
    state = None
    for rec, (ev, state, actions) in zip(recs, core.replay([r.event for r in recs])):
        n += 1
        for act in actions:
            if isinstance(act, core.Emit) and act.kind == "replanned":
                revisions += 1
            if not isinstance(act, core.Publish):
                continue
            want = m.assignment_message(act.order, rec.epoch)  # under the epoch of the supervisor that applied it (failover)
            key = (want.robot, want.plan_seq)
            derived.add(key)
            got = recorded.get(key)
            where = f"event {n} ({type(ev).__name__} at t = {ev.t:.3f} s)"
            if got is None:
                return CheckResult(n, confirmed, revisions, f"{where}: the core derives an assignment for {key[0]} plan_seq {key[1]} that the log does not hold")
            for f in fields:
                if getattr(got, f) != getattr(want, f):
                    return CheckResult(n, confirmed, revisions, f"{where}: {key[0]} plan_seq {key[1]}: {f} recorded {getattr(got, f)!r}, re-derived {getattr(want, f)!r}")
            confirmed += 1
    extra = sorted(set(recorded) - derived, key=lambda k: (k[1], bus.robot_order(k[0])))
    if extra:
        robot, seq = extra[0]
        return CheckResult(n, confirmed, revisions, f"the log holds an assignment for {robot} plan_seq {seq} that the core does not derive")
    statuses = typed_messages(log, m.MissionStatus)
    if statuses and state is not None:
        # the replayed state is the state the supervisor reported last (a standby following the stream holds it)
        last = statuses[-1][1]
        mine = (state.phase, state.plan_seq, len(state.required), len(state.inspected & state.required), state.digest)
        theirs = (last.phase, last.plan_seq, last.required, last.inspected, last.graph_digest)
        if last.phase in core.TERMINAL_PHASES and mine != theirs:
            return CheckResult(n, confirmed, revisions, f"replayed to (phase, plan_seq, required, inspected, digest) = {mine[:4]}, "
                                                        f"the supervisor's final status says {theirs[:4]}"
                                                        + (" (another graph)" if mine[4] != theirs[4] else ""))
    return CheckResult(n, confirmed, revisions)
