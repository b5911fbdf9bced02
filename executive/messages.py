"""Every message on the mission bus (Williams & Burdick ICRA 2006, Sections IV-V).

All messages are msgspec Structs in one tagged union (tag field ``"type"``, the
tag is the class name), JSON on the wire.  Every message carries ``stamp``: the
sender's ``time.time()`` when it was made (the recorder's MCAP publish_time).

Schema evolution: a new field gets a default and goes last; a field's type never
changes.  Every plan-bearing message carries ``plan_seq``; anything older than
the plan a receiver holds is stale and is dropped.

Each channel has one decoder built once (:data:`DECODERS`); :func:`decode` turns
bytes into a message or a drop reason (``garbage``, ``wrong_type``), and
:class:`DropCounter` counts drops by reason so that bad traffic shows in status
and is never fatal.  :func:`message_type` gives the message type of a key
expression (the recorder uses it for its MCAP schemas).
"""

from __future__ import annotations

import time
from collections import Counter
from typing import Annotated, Any, Literal, Union

import msgspec

from planner.graph import InspectionGraph
from planner.mission import SiteObject
from planner.mission_core import CoreEvent
from planner.mission_core import graph_digest as graph_digest

__all__ = [
    "RobotState",
    "Message",
    "Assignment",
    "Heartbeat",
    "Pose",
    "Progress",
    "TourReport",
    "Detection",
    "CutReport",
    "GraphMessage",
    "AgentState",
    "Control",
    "Status",
    "RobotRemove",
    "RobotAdd",
    "Ignore",
    "AddObject",
    "Pause",
    "Resume",
    "Abort",
    "Replan",
    "Command",
    "COMMAND_TYPES",
    "Reply",
    "RobotStatus",
    "MissionStatus",
    "MissionEvent",
    "SupervisorRole",
    "CommandRecord",
    "CoreRecord",
    "DECODERS",
    "DropCounter",
    "DropReason",
    "decode",
    "encode",
    "message_type",
    "graph_digest",
    "assignment_message",
]

RobotState = Literal[
    "starting",  # connected, no assignment yet
    "planning",  # computing its tour
    "driving",
    "waiting",  # proximity: yielding to another robot (Section IV-B)
    "holding",  # operator pause
    "returning",  # stood down / aborted: driving home
    "home",  # tour finished, at its end vertex
]

DropReason = Literal["garbage", "wrong_type", "unknown_robot", "stale_plan_seq", "wrong_key", "bad_graph", "bad_assignment", "stale_epoch", "link_down"]
"""Why a bus message was dropped (``bad_assignment``: an agent could not route it; it keeps its plan)."""


def _now() -> float:
    return time.time()


class Message(msgspec.Struct, tag_field="type", tag=True, kw_only=True):
    """Base of every bus message (the tag is the class name)."""


# --- robot -> everyone -------------------------------------------------------


class Heartbeat(Message):
    """``bcov/M/robot/R/heartbeat`` at 10 Hz: the agent is alive and not hung."""

    robot: str
    seq: int
    state: RobotState
    plan_seq: int
    stamp: float = msgspec.field(default_factory=_now)
    dropped: int = 0
    """Bad messages this agent has dropped so far (garbage, wrong type, stale plan_seq, ...)."""
    session: str = ""
    """Zenoh session id of the agent process: one robot id is one live member."""


class Pose(Message):
    """``bcov/M/robot/R/pose`` at 10 Hz; also the input of proximity yielding."""

    robot: str
    x: float
    y: float
    heading: float
    plan_seq: int
    state: RobotState
    remaining: float
    """Distance left on the robot's current tour."""
    stamp: float = msgspec.field(default_factory=_now)


class Progress(Message):
    """``bcov/M/robot/R/progress``: an edge of the tour started or finished."""

    robot: str
    plan_seq: int
    tour_index: int
    """Index of the step in the robot's current tour (TourReport.edges)."""
    edge: int
    fraction: float
    x: float
    y: float
    event: Literal["start", "finish"]
    edges_done: list[int]
    """Every required edge this robot has inspected since it started (cumulative)."""
    stamp: float = msgspec.field(default_factory=_now)
    from_vertex: int = -1
    to_vertex: int = -1
    """The vertex the robot is driving to on ``edge`` (a revised tour starts there)."""


class TourReport(Message):
    """``bcov/M/robot/R/tour``: the route the agent computed for its assignment."""

    robot: str
    plan_seq: int
    start: int
    end: int
    edges: list[int]
    """Edge ids in driving order."""
    waypoints: list[tuple[float, float]]
    length: float
    stamp: float = msgspec.field(default_factory=_now)
    vertices: list[int] = []
    """Vertex sequence of the tour: vertices[i] -> vertices[i+1] drives edges[i]."""


class AgentState(Message):
    """Reply of the agent's ``bcov/M/robot/R/state`` queryable (used by ``supervisor --resume``)."""

    robot: str
    plan_seq: int
    state: RobotState
    assigned: list[int]
    """Required edge ids of the assignment the agent holds."""
    edges_done: list[int]
    tour_index: int
    edge: int
    to_vertex: int
    x: float
    y: float
    graph_digest: str
    stamp: float = msgspec.field(default_factory=_now)
    active: bool = True
    steps: list[tuple[int, int, int]] = []
    """The rest of the walk being driven: (edge, from_vertex, to_vertex), the current edge first."""
    on_edge: bool = False
    """True when the robot is driving ``steps[0]`` (committed to it); False: at ``to_vertex``."""
    end_vertex: int = -1
    objects: list[SiteObject] = []
    """The site objects of the graph the agent holds (from its GraphMessage): ``--resume`` rebuilds an edited graph from them."""
    ignored: list[str] = []
    """Object ids ignored by the operator, from the newest assignment the agent holds."""
    inspected: list[int] = []
    """Edges of the held graph already inspected when it replaced the previous one (Assignment.inspected)."""
    epoch: int = 0
    """The highest supervisor epoch the agent obeys (a resumed supervisor starts above it)."""


class Detection(Message):
    """``bcov/M/robot/R/detection``: the robot's sensor saw an object its graph does not hold
    (``planner.discovery``); the supervisor adds it as ``add-object`` would, once."""

    robot: str
    object_id: str
    """The perception track id (the simulation uses the world file's object id)."""
    outline: list[tuple[float, float]]
    """The object's convex outline as observed: polygon vertices, counter-clockwise."""
    x: float
    y: float
    """Where the robot was when it first saw the object."""
    stamp: float = msgspec.field(default_factory=_now)


class CutReport(Message):
    """``bcov/M/robot/R/cut``: the robot is back in contact after a partition (no supervisor status
    heard for ``AgentConfig.contact_timeout``) and tells what it did meanwhile
    (``planner.mission_core.CutReported``: the supervisor credits what it genuinely held).
    Progress and Heartbeat do not carry it: they say what a robot holds now, not what it drove
    under the plan it had when it lost contact, nor where it drove while nobody heard its poses."""

    robot: str
    epoch: int
    """The supervisor epoch of the plan it was following when it lost contact."""
    plan_seq: int
    """The plan it was following when it lost contact."""
    steps: list[tuple[int, int, int]]
    """(edge, from_vertex, to_vertex) of every edge it finished since, in driving order."""
    trail: list[tuple[float, float]]
    """Its positions since it lost contact (decimated): the poses nobody received."""
    vertex: int
    """Where it is free now: the end of the leg it drives, or the vertex it is at."""
    on: tuple[int, int, int] = (-1, -1, -1)
    """The leg it is driving now (edge, from, to); (-1, -1, -1) at a vertex."""
    cut_for: float = 0.0
    """Seconds it was out of contact."""
    session: str = ""
    """Zenoh session id of the agent process (one robot id, one live member)."""
    seq: int = 0
    """The agent's count of partitions so far (a re-sent report repeats it)."""
    stamp: float = msgspec.field(default_factory=_now)


# --- supervisor -> robots ----------------------------------------------------


class Assignment(Message):
    """``bcov/M/assign/R``: the required edges robot R must inspect under plan ``plan_seq``.

    ``active=False`` (always with no edges) tells the robot to stand down: it
    drives to ``end_vertex`` and takes no further part in the plan."""

    plan_seq: int
    robot: str
    edges: list[int]
    start_vertex: int
    end_vertex: int
    graph_digest: str
    stamp: float = msgspec.field(default_factory=_now)
    active: bool = True
    reason: str = ""
    ignored: list[str] = []
    """Object ids the operator has ignored so far (kept by agents for ``supervisor --resume``)."""
    inspected: list[int] = []
    """With a new graph (add-object): its edges already inspected (remapped from the driven paths),
    kept by agents for ``supervisor --resume``."""
    polish: bool = True
    """Route with ``polish`` (the routing contract, ``planner.mission_core.assigned_tour``): False under ``--method paper``."""
    finishing: int = -1
    """The edge the supervisor believes the robot is on (-1: at a vertex); the tour starts where it leaves it."""
    turn_back: bool = False
    """Drive back along ``finishing`` to ``start_vertex`` instead of finishing it."""
    given: list[tuple[int, int, int]] | None = None
    """The walk itself, (edge, from, to) steps, when it is not a routing result (keep-or-revise)."""
    length: float = 0.0
    """Length of the tour the supervisor predicts; the agent's TourReport must match it exactly."""
    epoch: int = 0
    """The supervisor epoch (term) that issued it: receivers order by (epoch, plan_seq) and ignore older epochs."""


class GraphMessage(Message):
    """Reply of ``bcov/M/supervisor/graph``: the inspection graph and its digest."""

    mission: str
    digest: str
    speed: float
    """team.speed (distance units per second, before the time scale)."""
    graph: InspectionGraph
    stamp: float = msgspec.field(default_factory=_now)
    proximity: float = 0.0
    """Suggested proximity radius (Section IV-B), from the sensor band."""
    objects: list[SiteObject] = []
    """The site objects the graph was built from (mission file plus operator add-object):
    agents use them to keep clear of new objects, ``--resume`` to rebuild the same graph."""
    r_max: float = 0.0
    """The sensor range (Section II): simulated agents detect unknown objects within it (``--world``)."""


class Control(Message):
    """``bcov/M/supervisor/control``: fleet-wide hold (operator pause/resume)."""

    seq: int
    paused: bool
    stamp: float = msgspec.field(default_factory=_now)
    epoch: int = 0
    """The supervisor epoch (term) that issued it: receivers order by (epoch, plan_seq) and ignore older epochs."""


# --- operator commands (queries on bcov/M/supervisor/command) ------------------


class Status(Message):
    stamp: float = msgspec.field(default_factory=_now)


class RobotRemove(Message):
    robot: str
    stamp: float = msgspec.field(default_factory=_now)


class RobotAdd(Message):
    count: int = 1
    stamp: float = msgspec.field(default_factory=_now)


class Ignore(Message):
    """Stop requiring the inspection of these objects."""

    ids: list[str]
    stamp: float = msgspec.field(default_factory=_now)


class AddObject(Message):
    objects: list[SiteObject]
    stamp: float = msgspec.field(default_factory=_now)


class Pause(Message):
    stamp: float = msgspec.field(default_factory=_now)


class Resume(Message):
    stamp: float = msgspec.field(default_factory=_now)


class Abort(Message):
    stamp: float = msgspec.field(default_factory=_now)


class Replan(Message):
    stamp: float = msgspec.field(default_factory=_now)


Command = Union[Status, RobotRemove, RobotAdd, Ignore, AddObject, Pause, Resume, Abort, Replan]
COMMAND_TYPES: tuple[type, ...] = (Status, RobotRemove, RobotAdd, Ignore, AddObject, Pause, Resume, Abort, Replan)


# --- supervisor -> operators / recorder ----------------------------------------


def _unit(description: str) -> msgspec.Meta:
    """A field's JSON Schema description, ending in its unit in brackets (``schema --status``)."""
    return msgspec.Meta(description=description)


_LENGTH = "[length unit of the mission frame: m for GeoJSON sites]"


class RobotStatus(msgspec.Struct, kw_only=True):
    robot: Annotated[str, _unit("Robot id [id]")]
    state: Annotated[str, _unit('An agent state, or "lost" / "removed" / "stood_down" / "left" [enum]')]
    alive: Annotated[bool, _unit("Heard within the heartbeat timeout [bool]")]
    plan_seq: Annotated[int, _unit("plan_seq of the robot's last heartbeat [sequence number]")]
    edge: Annotated[int, _unit("Edge the robot is driving, -1 at a vertex [edge id]")]
    remaining: Annotated[float, _unit(f"Length of its tour still to drive {_LENGTH}")]
    assigned: Annotated[int, _unit("Required edges assigned and not yet inspected [count]")]
    done: Annotated[int, _unit("Required edges this robot has inspected [count]")]
    x: Annotated[float, _unit(f"Position, east {_LENGTH}")]
    y: Annotated[float, _unit(f"Position, north {_LENGTH}")]
    dropped: Annotated[int, _unit("Bad messages the robot's agent reports having dropped [count]")] = 0


class MissionStatus(Message):
    """``bcov/M/supervisor/status`` at 2 Hz."""

    mission: Annotated[str, _unit("Mission name [name]")]
    phase: Annotated[Literal["running", "paused", "aborting", "finished", "aborted", "failed"], _unit("Mission phase [enum]")]
    plan_seq: Annotated[int, _unit("Sequence number of the current plan [sequence number]")]
    required: Annotated[int, _unit("Required edges of the mission [count]")]
    inspected: Annotated[int, _unit("Required edges inspected [count]")]
    coverage: Annotated[float, _unit("Required edges inspected over required edges [fraction in 0..1]")]
    robots: Annotated[list[RobotStatus], _unit("One row per robot [list]")]
    dropped: Annotated[dict[str, int], _unit("Bad bus messages the supervisor dropped, by reason [count]")]
    uninspected_objects: Annotated[list[str], _unit("Objects with a required edge not inspected [object ids]")]
    ignored: Annotated[list[str], _unit("Objects the operator ignored [object ids]")]
    elapsed: Annotated[float, _unit("Mission time: wall time since the supervisor started [s]")]
    graph_digest: Annotated[str, _unit("sha256 of the graph's canonical JSON [hex]")]
    stamp: Annotated[float, _unit("When it was published [Unix time, s]")] = msgspec.field(default_factory=_now)
    message: Annotated[str, _unit("Why the mission ended or failed, when it did [text]")] = ""
    epoch: Annotated[int, _unit("The supervisor epoch (term) that issued it: receivers order by (epoch, plan_seq) and ignore older epochs [sequence number]")] = 0


class MissionEvent(Message):
    """``bcov/M/supervisor/events``: lost, replanned, joined, command, finished, aborted, failed, spawn, ..."""

    kind: str
    robot: str = ""
    detail: str = ""
    plan_seq: int = 0
    stamp: float = msgspec.field(default_factory=_now)
    robots: list[str] = []
    """Robot ids the event concerns (``spawn``: the agents ``start`` must launch)."""


class Reply(Message):
    """The supervisor's answer to a Command."""

    ok: bool
    command: str
    message: str
    status: MissionStatus | None = None
    stamp: float = msgspec.field(default_factory=_now)
    epoch: int = 0
    """The supervisor epoch (term) that issued it: receivers order by (epoch, plan_seq) and ignore older epochs."""


class SupervisorRole(Message):
    """Reply of ``bcov/M/supervisor/role``: every supervisor of the mission (active or standby) answers it."""

    pid: int
    role: Literal["active", "standby", "stepped_down"]
    epoch: int
    stamp: float = msgspec.field(default_factory=_now)


class CommandRecord(Message):
    """``bcov/M/supervisor/commands``: every handled command and its reply."""

    command: Command
    reply: Reply
    stamp: float = msgspec.field(default_factory=_now)


class CoreRecord(Message):
    """``bcov/M/supervisor/core``: each event the mission core applied, in order (event sourcing:
    ``bcov-mission log check`` replays them through ``planner.mission_core.step``)."""

    seq: int
    event: CoreEvent
    stamp: float = msgspec.field(default_factory=_now)
    epoch: int = 0
    """The supervisor epoch (term) that issued it: receivers order by (epoch, plan_seq) and ignore older epochs."""


# --- channels ------------------------------------------------------------------

def _channel_types() -> dict[str, Any]:
    """Channel name -> message type, from the bus contract (``executive.bus.CHANNELS``), plus the
    command replies (``Reply``, answered on the command key)."""
    from executive.bus import CHANNELS

    types = {c.name: globals()[c.message] for c in CHANNELS if c.message is not None}
    types["reply"] = Reply
    return types


_CHANNEL_TYPES: dict[str, Any] = _channel_types()

DECODERS: dict[str, msgspec.json.Decoder] = {name: msgspec.json.Decoder(tp) for name, tp in _CHANNEL_TYPES.items()}
"""One decoder per channel, built once."""

_ENCODER = msgspec.json.Encoder()


def encode(msg: Any) -> bytes:
    """JSON bytes of a message."""
    return _ENCODER.encode(msg)


def decode(channel: str, payload: bytes) -> tuple[Any, DropReason | None]:
    """Decode ``payload`` of ``channel``: ``(message, None)`` or ``(None, reason)``."""
    try:
        return DECODERS[channel].decode(payload), None
    except msgspec.ValidationError:
        return None, "wrong_type"
    except (msgspec.DecodeError, UnicodeDecodeError, ValueError, TypeError):
        return None, "garbage"


def message_type(key: str) -> Any | None:
    """The message type published (or answered) on key expression ``key``, or None:
    :func:`executive.bus.message_type`, where the bus contract's table lives."""
    from executive.bus import message_type as of_key

    return of_key(key)


def assignment_message(o, epoch: int = 0) -> Assignment:
    """The wire form of a ``planner.mission_core.Order`` issued under supervisor epoch ``epoch``."""
    return Assignment(
        plan_seq=o.plan_seq, robot=o.robot, edges=list(o.edges), start_vertex=o.start_vertex, end_vertex=o.end_vertex,
        graph_digest=o.graph_digest, active=o.active, reason=o.reason, ignored=list(o.ignored), inspected=list(o.inspected),
        polish=o.polish, finishing=o.finishing, turn_back=o.turn_back,
        given=[tuple(x) for x in o.given] if o.given is not None else None, length=o.length, epoch=epoch,
    )


class DropCounter:
    """Counts dropped bus messages by reason (shown in MissionStatus.dropped)."""

    def __init__(self) -> None:
        self.counts: Counter[str] = Counter()

    def drop(self, reason: str) -> None:
        self.counts[reason] += 1

    def as_dict(self) -> dict[str, int]:
        return dict(self.counts)

    def total(self) -> int:
        return sum(self.counts.values())
