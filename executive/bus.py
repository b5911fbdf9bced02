"""The mission bus contract and its Zenoh plumbing.

The contract (Williams & Burdick, ICRA 2006, Sections IV-V: the supervisor
assigns, each robot reports heartbeats and progress) is one table,
:data:`CHANNELS`: every key of a mission ``bcov/<slug>/...``, the message type
published (or answered) on it, and who may read or query it.  From that table
come the key expressions (:class:`KeySpace`, built and parsed), the message type
of a key (:func:`message_type`), its decoder (:func:`decoder`, the channel's one
decoder in :data:`executive.messages.DECODERS`) and the router's ACL key lists
(:func:`acl_keys`, used by :mod:`executive.security.acl`).  The mission slug,
the default endpoint and the terminal mission phases are defined here once.

The supervisor (or ``start``) runs an embedded router; agents, the recorder and
operator commands are clients.  Built-in configs are loopback-only with
multicast scouting off; a ``--zenoh-config`` JSON5 file replaces them (TLS,
auth, other hosts).  ``import executive.bus`` stays light (messages are imported
on first use).
"""

from __future__ import annotations

import contextlib
import json
import re
import socket
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import zenoh

from planner.schema import TERMINAL_PHASES, robot_ids, robot_order  # the mission's names and phases (planner/ is pure)

__all__ = [
    "DEFAULT_HOST_PORT",
    "DEFAULT_ENDPOINT",
    "TERMINAL_PHASES",
    "Channel",
    "CHANNELS",
    "base_config_dict",
    "router_config",
    "client_config",
    "RETRY",
    "load_config",
    "make_config",
    "mission_slug",
    "robot_ids",
    "robot_order",
    "KeySpace",
    "ANY_MISSION",
    "parse_key",
    "channel_of",
    "message_type",
    "decoder",
    "acl_keys",
    "free_port",
    "reliable_publisher",
    "lossy_publisher",
    "put",
    "queued_subscriber",
    "closing",
    "QUEUED_CAPACITY",
    "query",
]

DEFAULT_HOST_PORT = "127.0.0.1:7447"
"""The router's default address; ``tcp/`` or ``tls/`` is prefixed by the command."""
DEFAULT_ENDPOINT = f"tcp/{DEFAULT_HOST_PORT}"

Area = Literal["robot", "assign", "supervisor"]
Role = Literal["robot", "supervisor", "operator", "recorder"]


@dataclass(frozen=True)
class Channel:
    """One key of the mission bus.

    ``area`` is the subtree: ``robot/R/<name>``, ``assign/R`` or
    ``supervisor/<name>``.  ``message`` names the type in
    :mod:`executive.messages` (None: a liveliness token, no payload).
    ``robots_read``: robots receive every robot's sample ("all") or only their
    own ("own"); ``queried_by``: roles that may query it (its queryable is held
    by the key's owner); ``discoverable``: also reachable across missions by
    ``bcov/*/...`` (a client that does not know the mission slug yet)."""

    name: str
    area: Area
    message: str | None
    robots_read: Literal["", "own", "all"] = ""
    queried_by: tuple[Role, ...] = ()
    discoverable: bool = False


CHANNELS: tuple[Channel, ...] = (
    Channel("heartbeat", "robot", "Heartbeat"),
    Channel("pose", "robot", "Pose", robots_read="all"),  # proximity (Section IV-B)
    Channel("progress", "robot", "Progress"),
    # a recorder or view started late asks each robot for the tour it drives (its last report)
    Channel("tour", "robot", "TourReport", queried_by=("recorder", "operator")),
    Channel("detection", "robot", "Detection"),  # an object the plan does not know (issue 13, discovery)
    Channel("cut", "robot", "CutReport"),  # back from a partition: what it inspected meanwhile (issue 12 pt 3)
    Channel("state", "robot", "AgentState", queried_by=("supervisor",)),
    Channel("alive", "robot", None),
    # a robot fetches its own; a recorder or view started late, every robot's plan in force
    Channel("assign", "assign", "Assignment", robots_read="own", queried_by=("robot", "recorder", "operator")),
    Channel("graph", "supervisor", "GraphMessage", queried_by=("robot", "operator", "recorder"), discoverable=True),
    Channel("command", "supervisor", "Command", queried_by=("operator",)),  # replies are Reply
    # robots confirm a final status with its sender (anyone may put on the key without the ACL):
    # a query on the key itself, not a Status command (commands are the operator's alone)
    Channel("status", "supervisor", "MissionStatus", robots_read="all", queried_by=("robot",)),
    Channel("events", "supervisor", "MissionEvent"),
    Channel("commands", "supervisor", "CommandRecord"),
    Channel("control", "supervisor", "Control", robots_read="all"),
    Channel("core", "supervisor", "CoreRecord"),  # the mission core's event log (log check, a standby)
    Channel("alive", "supervisor", None, discoverable=True),  # held by the active supervisor only
    Channel("standby", "supervisor", None),  # held by each standby: the active's quorum watch (partitions)
    Channel("role", "supervisor", "SupervisorRole", queried_by=("operator",)),  # every supervisor answers (failover)
)
_BY_AREA: dict[tuple[str, str], Channel] = {(c.area, c.name): c for c in CHANNELS}


_BASE_SETTINGS: tuple[tuple[str, Any], ...] = (
    ("scouting/multicast/enabled", False),
    ("scouting/gossip/enabled", False),
)
"""What every config of the project sets besides its mode: no scouting (peers come from endpoints)."""


def base_config_dict(mode: str) -> dict:
    """The settings of every built-in or generated config as a plain dict (credential files)."""
    out: dict[str, Any] = {"mode": mode}
    for path, value in _BASE_SETTINGS:
        node = out
        *parents, leaf = path.split("/")
        for k in parents:
            node = node.setdefault(k, {})
        node[leaf] = value
    return out


def _base_config(mode: str) -> zenoh.Config:
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    for path, value in _BASE_SETTINGS:
        conf.insert_json5(path, json.dumps(value))
    return conf


RETRY = {"period_init_ms": 100, "period_max_ms": 500, "period_increase_factor": 2}
"""Reconnection back-off of every built-in config.  Zenoh's default (1 s doubling to 4 s) left a
client that lost its router for 2.5 s unconnected for up to 4 s more after the router was back:
a ``--resume`` found no agent in its wait window."""


WIDE_TX_QUEUE = 16
"""Batches per priority (the most Zenoh allows) in the transmit queue of a router's links and of a fleet's session (Zenoh's
default: 2).  Heartbeats are express (one batch each): with two slots a link to a subscriber that
lags for a moment (a Python callback waiting for its interpreter) fills at once, the router waits
``wait_before_drop`` per message and then drops, and the sender backs up too.  Measured with 500
robots at 10 Hz (benchmarks/executive_fleet.py): 30-40% of the heartbeats lost."""


def widen_tx_queue(conf: zenoh.Config, batches: int = WIDE_TX_QUEUE) -> zenoh.Config:
    """Give every priority of ``conf``'s transmit queue ``batches`` batches."""
    prios = ("control", "real_time", "interactive_high", "interactive_low", "data_high", "data", "data_low", "background")
    conf.insert_json5("transport/link/tx/queue/size", json.dumps({p: batches for p in prios}))
    return conf


def router_config(listen: list[str], connect: list[str] | None = None) -> zenoh.Config:
    """Router on ``listen`` endpoints, multicast scouting off; ``connect``: other routers of a mesh
    (retried for ever, so the routers of a mesh may start in any order)."""
    conf = _base_config("router")
    conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    conf.insert_json5("connect/endpoints", json.dumps(list(connect or [])))
    conf.insert_json5("connect/retry", json.dumps(RETRY))
    conf.insert_json5("connect/exit_on_failure", json.dumps({"router": False, "peer": False, "client": False}))
    # The router keeps the endpoint: a restarted supervisor rebinds the same port.
    return widen_tx_queue(conf)


def client_config(connect: list[str]) -> zenoh.Config:
    """Client of the first router of ``connect`` that answers.  When it loses that router it
    reconnects to any of them (Zenoh's client reconnection, back-off :data:`RETRY`)."""
    conf = _base_config("client")
    conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
    conf.insert_json5("connect/retry", json.dumps(RETRY))
    conf.insert_json5("listen/endpoints", "[]")
    return conf


def load_config(path: str | Path) -> zenoh.Config:
    """A standard Zenoh JSON5 config file (replaces the built-in config)."""
    return zenoh.Config.from_file(str(path))


def make_config(*, mode: str, endpoints: list[str], config_file: str | Path | None = None,
                connect: list[str] | None = None) -> zenoh.Config:
    """``config_file`` if given, else the built-in router (listen ``endpoints``, mesh ``connect``) or
    client (connect ``endpoints``) config."""
    if config_file is not None:
        return load_config(config_file)
    return router_config(endpoints, connect) if mode == "router" else client_config(endpoints)


def mission_slug(name: str) -> str:
    """A key-expression-safe name: lowercase, runs of other characters become '-'
    (``"mission"`` when nothing is left)."""
    slug = re.sub(r"[^a-z0-9_-]+", "-", name.strip().lower()).strip("-")
    return slug or "mission"


class KeySpace:
    """Key expressions of one mission, ``bcov/<slug>/...`` (one subtree per robot)."""

    def __init__(self, mission: str) -> None:
        self.mission = mission_slug(mission)
        self.root = f"bcov/{self.mission}"

    @classmethod
    def from_root(cls, root: str) -> "KeySpace":
        """The key space under ``root`` as given: ``bcov/<slug>``, or ``bcov/*`` for every mission."""
        ks = cls.__new__(cls)
        ks.root = root
        ks.mission = root.split("/", 1)[1] if "/" in root else root
        return ks

    def key(self, channel: Channel, robot: str = "*") -> str:
        """The key of ``channel`` (of robot ``robot``; ``*`` for every robot)."""
        if channel.area == "robot":
            return self.robot(robot, channel.name)
        if channel.area == "assign":
            return self.assign(robot)
        return self.supervisor(channel.name)

    # robot subtree
    def robot(self, robot: str, channel: str) -> str:
        return f"{self.root}/robot/{robot}/{channel}"

    def robot_tree(self, robot: str) -> str:
        """Everything robot ``robot`` owns: ``bcov/M/robot/R/**``."""
        return f"{self.root}/robot/{robot}/**"

    def heartbeat(self, robot: str) -> str:
        return self.robot(robot, "heartbeat")

    def pose(self, robot: str) -> str:
        return self.robot(robot, "pose")

    def progress(self, robot: str) -> str:
        return self.robot(robot, "progress")

    def tour(self, robot: str) -> str:
        return self.robot(robot, "tour")

    def state(self, robot: str) -> str:
        return self.robot(robot, "state")

    def alive(self, robot: str) -> str:
        return self.robot(robot, "alive")

    def robots(self, channel: str) -> str:
        """Every robot's ``channel``: ``bcov/M/robot/*/channel``."""
        return f"{self.root}/robot/*/{channel}"

    def assign(self, robot: str) -> str:
        return f"{self.root}/assign/{robot}"

    def supervisor(self, channel: str) -> str:
        return f"{self.root}/supervisor/{channel}"

    @property
    def graph(self) -> str:
        return self.supervisor("graph")

    @property
    def command(self) -> str:
        return self.supervisor("command")

    @property
    def status(self) -> str:
        return self.supervisor("status")

    @property
    def events(self) -> str:
        return self.supervisor("events")

    @property
    def commands(self) -> str:
        return self.supervisor("commands")

    @property
    def control(self) -> str:
        return self.supervisor("control")

    @property
    def supervisor_alive(self) -> str:
        return self.supervisor("alive")

    @property
    def supervisor_standby(self) -> str:
        return self.supervisor("standby")

    @property
    def all(self) -> str:
        return f"{self.root}/**"

    def parse(self, key: str) -> tuple[str, str, str] | None:
        """``(area, robot_or_empty, channel)`` of a key in this mission, or None.

        ``robot/R/pose`` -> ("robot", "R", "pose"); ``assign/R`` -> ("assign", "R", "assign");
        ``supervisor/status`` -> ("supervisor", "", "status")."""
        prefix = self.root + "/"
        if not key.startswith(prefix):
            return None
        return _parse_rest(key[len(prefix) :].split("/"))


ANY_MISSION = KeySpace.from_root("bcov/*")
"""``bcov/*/...``: keys of every mission (discovery by a client that does not know the slug)."""


def _parse_rest(parts: list[str]) -> tuple[str, str, str] | None:
    if len(parts) == 3 and parts[0] == "robot":
        return ("robot", parts[1], parts[2])
    if len(parts) == 2 and parts[0] == "assign":
        return ("assign", parts[1], "assign")
    if len(parts) == 2 and parts[0] == "supervisor":
        return ("supervisor", "", parts[1])
    return None


def parse_key(key: str) -> tuple[KeySpace, str, str, str] | None:
    """``(key space, area, robot_or_empty, channel)`` of a key of any mission
    (``bcov/<slug>/...``, see :meth:`KeySpace.parse`), or None."""
    parts = key.split("/")
    if len(parts) < 3 or parts[0] != "bcov":
        return None
    parsed = _parse_rest(parts[2:])
    return None if parsed is None else (KeySpace.from_root(f"bcov/{parts[1]}"), *parsed)


def channel_of(key: str) -> Channel | None:
    """The :class:`Channel` of a key ``bcov/<any mission>/...``, or None for a key outside the contract."""
    parsed = parse_key(key)
    return None if parsed is None else _BY_AREA.get((parsed[1], parsed[3]))


def message_type(key: str) -> Any | None:
    """The message type published (or answered) on ``key``, or None (unknown key, liveliness token).

    The command queryable gives the ``Command`` union (its replies are ``Reply``)."""
    ch = channel_of(key)
    if ch is None or ch.message is None:
        return None
    from executive import messages  # lazy: keeps `import executive.bus` light for the CLI

    return getattr(messages, ch.message)


def decoder(key: str) -> Any | None:
    """The one msgspec decoder of ``key``'s channel (``executive.messages.DECODERS``), or None."""
    ch = channel_of(key)
    if ch is None or ch.message is None:
        return None
    from executive.messages import DECODERS

    return DECODERS[ch.name]


def acl_keys(ks: KeySpace, robot: str) -> dict[str, list[str]]:
    """The key lists of the router's ACL for ``ks``, from :data:`CHANNELS`.

    ``robot_reads``/``robot_queries`` are robot ``robot``'s; ``supervisor_queries``,
    ``operator_queries``, ``recorder_queries`` the other roles'; ``discover_*`` are
    the cross-mission keys (``bcov/*/supervisor/...``)."""
    anyk = ANY_MISSION

    def who(ch: Channel) -> str:
        return robot if ch.robots_read == "own" or ch.area == "assign" else "*"

    def queries(role: Role) -> list[str]:
        out = [ks.key(c, who(c) if role == "robot" else "*") for c in CHANNELS if role in c.queried_by]
        return out + [anyk.key(c) for c in CHANNELS if role in c.queried_by and c.discoverable and role != "robot"]

    return {
        "robot_reads": [ks.key(c, who(c)) for c in CHANNELS if c.robots_read],
        "robot_queries": queries("robot"),
        "supervisor_queries": queries("supervisor"),
        "operator_queries": queries("operator"),
        "recorder_queries": queries("recorder"),
        "discover_alive": [anyk.key(c) for c in CHANNELS if c.discoverable and c.message is None],
        "discover_graph": [anyk.key(c) for c in CHANNELS if c.discoverable and c.message is not None],
    }


def free_port() -> int:
    """A TCP port free on 127.0.0.1 right now (for tests)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def reliable_publisher(session: zenoh.Session, key: str) -> zenoh.Publisher:
    """Reliable publisher that blocks instead of dropping (assignments, events, commands)."""
    return session.declare_publisher(
        key, congestion_control=zenoh.CongestionControl.BLOCK, reliability=zenoh.Reliability.RELIABLE
    )


def lossy_publisher(session: zenoh.Session, key: str, *, urgent: bool = False, express: bool = True) -> zenoh.Publisher:
    """Default (drop on congestion) publisher for periodic data: heartbeats, poses.

    ``urgent``: sent ahead of bulk data (Zenoh priority INTERACTIVE_HIGH, and ``express``: not
    batched), for heartbeats, whose lateness the supervisor reads as a hung robot.  A fleet's
    session batches them (``express=False``): hundreds of express messages a tick, a batch each,
    overflow the link's queue (``widen_tx_queue``)."""
    if urgent:
        return session.declare_publisher(key, priority=zenoh.Priority.INTERACTIVE_HIGH, express=express)
    return session.declare_publisher(key)


QUEUED_CAPACITY = 1_000_000
"""Samples a :func:`queued_subscriber`'s FIFO holds while its thread catches up (about 10 s of
500 robots at 10 Hz heartbeat and pose)."""


@contextlib.contextmanager
def queued_subscriber(session: zenoh.Session, key: str, on_sample: Callable[[Any], None], *,
                      liveliness: bool = False, name: str = "subscriber", capacity: int = QUEUED_CAPACITY,
                      **kwargs: Any) -> Iterator[Any]:
    """A subscriber (or liveliness subscriber) whose samples wait in Zenoh's own FIFO and are
    handed to ``on_sample`` by a thread of ours, in order.

    A Python callback runs on Zenoh's receive thread and needs the interpreter lock for every
    sample: while another thread of the process holds the lock (a busy writer, a revision), the
    receive thread waits, the link backs up, and the router drops what lossy publishers sent to
    this session (heartbeats and poses).  A FIFO subscriber's receive thread does not wait for the
    lock: a process with a thread spinning on the lock still received every one of 500 robots'
    10 Hz heartbeats and poses (benchmarks/executive_fleet.py with a counting subscriber beside
    the recorder).  On exit the subscriber is undeclared, then the thread hands over what is left
    and ends."""
    if liveliness:
        sub = session.liveliness().declare_subscriber(key, zenoh.handlers.FifoChannel(capacity), **kwargs)
    else:
        sub = session.declare_subscriber(key, zenoh.handlers.FifoChannel(capacity), **kwargs)

    def pump() -> None:
        for sample in sub.handler:
            on_sample(sample)

    thread = threading.Thread(target=pump, name=f"{name}-pump", daemon=True)

    def join() -> None:  # after the undeclare: the FIFO ends once drained
        if thread.ident is not None:
            thread.join(5.0)

    with contextlib.ExitStack() as stack:
        stack.callback(join)
        stack.enter_context(sub)
        thread.start()
        yield sub


@contextlib.contextmanager
def closing(session: zenoh.Session, name: str = "session") -> Iterator[zenoh.Session]:
    """``session``, closed on exit; a close that Zenoh gives up on is reported, not raised.

    ``Session.close`` can wait about 10 s and then raise ``ZError("close operation timed out")``
    (eclipse-zenoh/zenoh#2675, #2012: a link that stalls or a client in the middle of
    reconnecting).  A process that closes its session is leaving: what it wrote is already
    finished or is finished after this, so the error is one line on stderr, not a traceback
    and a failed exit code."""
    import sys

    try:
        yield session
    finally:
        try:
            session.close()
        except zenoh.ZError as exc:
            print(f"{name}: zenoh could not close the session cleanly: {exc}", file=sys.stderr, flush=True)


def put(publisher: zenoh.Publisher, msg: Any) -> None:
    from executive.messages import encode  # lazy: `import executive.bus` stays light for the CLI

    publisher.put(encode(msg))


def query(session: zenoh.Session, key: str, payload: bytes | None = None, timeout: float = 2.0,
          every: bool = False) -> list[bytes]:
    """Send a query and return the payloads of its OK replies (empty list if none came).
    ``every``: ask every matching queryable and keep every reply (Zenoh's defaults ask the
    best-matching one, which may be this session's own, and keep the latest reply per key: the
    supervisors' ``role`` and ``core`` queries need them all)."""
    out: list[bytes] = []
    kwargs: dict[str, Any] = {"timeout": timeout}
    if every:
        kwargs["target"] = zenoh.QueryTarget.ALL
        kwargs["consolidation"] = zenoh.ConsolidationMode.NONE
    if payload is not None:
        kwargs["payload"] = payload
    for reply in session.get(key, **kwargs):
        ok = reply.ok
        if ok is not None:
            out.append(ok.payload.to_bytes())
    return out
