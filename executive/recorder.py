"""Flight recorder: every sample on ``bcov/**`` to a crash-safe MCAP file (issue 6).

The recorder is a Zenoh client that logs the mission bus of Williams & Burdick
(ICRA 2006, Sections IV-V: assignments, heartbeats, progress, revisions)
**verbatim**: one MCAP channel per key expression, ``message_encoding`` json,
``schema_encoding`` jsonschema with a self-contained schema generated from the
msgspec type of the key (:mod:`executive.mcap_schema`).  ``log_time`` is the
receive time, ``publish_time`` the sender's ``stamp``.

A sample that does not decode as its key's type is not written to that channel
(it would break the channel's schema); it goes to ``/recorder/malformed`` with
its key, the reason and the bytes (base64), and is counted.  Liveliness
changes go to ``/liveliness``.  Alongside, the recorder derives a Foxglove
scene in the official schemas (:mod:`executive.scene`): ``/scene/site``,
``/scene/plan``, ``/scene/robots``, ``/events`` (foxglove.Log) and ``/tf``.

The site needs the graph: the recorder queries the supervisor's graph queryable
(``bcov/*/supervisor/graph``, retried until it answers, and again when an
assignment names another digest) and records the reply on its key; the
mission file (``--mission``) adds the objects and the sensor band.  A robot
whose token appears before any assignment of it was recorded gets its current
assignment fetched from ``bcov/M/assign/R`` and its tour from the robot's
``bcov/M/robot/R/tour`` (a recorder started late still logs the plan in force,
and ``/scene/plan`` draws it: TourReports are published once per plan).

Crash safety: chunks are closed and flushed to the OS every
``flush_interval`` seconds (``mcap.writer.Writer.flush``), so after SIGKILL
every complete chunk is readable (``bcov-mission log recover``).  SIGINT and
SIGTERM end the recording with the summary and index.
"""

from __future__ import annotations

import base64
import contextlib
import json
import math
import os
import queue
import re
import sys
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import msgspec
from mcap.writer import CompressionType, Writer

from executive import bus, scene
from executive import messages as m
from executive.foxglove_schemas import foxglove_schema_bytes
from executive.mcap_schema import schema_bytes, schema_for
from executive.security.redact import redact
from executive.signals import stall_report, stop_on_signals

__all__ = [
    "RecorderConfig",
    "Recorder",
    "main",
    "LIVELINESS_TOPIC",
    "MALFORMED_TOPIC",
    "STATS_TOPIC",
    "SCENE_SITE",
    "SCENE_PLAN",
    "SCENE_ROBOTS",
    "EVENTS_TOPIC",
    "TF_TOPIC",
    "LIVELINESS_SCHEMA",
    "MALFORMED_SCHEMA",
    "STATS_SCHEMA",
    "package_version",
    "scene_period",
    "zenoh_config_metadata",
]

LIVELINESS_TOPIC = "/liveliness"
MALFORMED_TOPIC = "/recorder/malformed"
STATS_TOPIC = "/recorder/stats"
SCENE_SITE = "/scene/site"
SCENE_PLAN = "/scene/plan"
SCENE_ROBOTS = "/scene/robots"
EVENTS_TOPIC = "/events"
TF_TOPIC = "/tf"

LIVELINESS_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "bcov.Liveliness",
    "description": "A liveliness token appeared (put) or was dropped (delete).",
    "type": "object",
    "properties": {
        "key": {"type": "string"},
        "kind": {"type": "string", "enum": ["put", "delete"]},
        "robot": {"type": "string", "description": "Robot id for bcov/M/robot/R/alive, else empty"},
    },
    "required": ["key", "kind", "robot"],
}
MALFORMED_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "bcov.Malformed",
    "description": "A sample the recorder could not decode as its key's message type (not written to that channel).",
    "type": "object",
    "properties": {
        "key": {"type": "string"},
        "reason": {"type": "string"},
        "size": {"type": "integer", "minimum": 0},
        "payload": {"type": "string", "contentEncoding": "base64",
                    "description": "The first bytes of the sample (at most 4096)"},
    },
    "required": ["key", "reason", "size", "payload"],
}
STATS_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "bcov.RecorderStats",
    "description": "The recorder's own counters, once a second.",
    "type": "object",
    "properties": {
        "received": {"type": "integer", "minimum": 0},
        "written": {"type": "integer", "minimum": 0},
        "malformed": {"type": "integer", "minimum": 0},
        "liveliness": {"type": "integer", "minimum": 0},
        "queue": {"type": "integer", "minimum": 0},
        "channels": {"type": "integer", "minimum": 0},
    },
    "required": ["received", "written", "malformed", "liveliness", "queue", "channels"],
}

_MAX_MALFORMED_BYTES = 4096


@dataclass
class RecorderConfig:
    """What ``bcov-mission record`` (or ``start --log``) asks of the recorder."""

    output: str
    connect: list[str] = field(default_factory=lambda: [bus.DEFAULT_ENDPOINT])
    zenoh_config: str | None = None
    """A Zenoh JSON5 config file; replaces the built-in loopback client config."""
    mission: str | None = None
    """Mission file: recorded in the metadata and used for the site (objects, S_min, S_max)."""
    command_line: list[str] = field(default_factory=list)
    key: str = "bcov/**"
    flush_interval: float = 0.5
    """Seconds between forced chunk ends; after SIGKILL at most this much (plus one write) is lost."""
    chunk_size: int = 1024 * 1024
    scene_rate: float = 10.0
    """Most ``/scene/robots`` updates per second (the agents' pose rate: smooth replay)."""
    scene_budget: float = 50.0
    """Most robot entities per second on ``/scene/robots``: with many robots the update
    rate drops (10 robots: 5 Hz, 50: 1 Hz) so the scene stays a bounded share of the log."""
    trail_points: int = 40
    trail_spacing: float = 0.5
    """Seconds between trail points (so the trail shows the last ~20 s)."""
    graph_retry: float = 1.0
    quiet: bool = False
    ros2: Any = None
    """An executive.ros2.Ros2Options: also record the ROS 2 topics, to LOG.ros2.mcap (executive/ros2/record.py)."""


def package_version() -> str:
    """The installed bcov-mission version ("unknown" when not installed)."""
    try:
        from importlib.metadata import version

        return version("bcov-mission")
    except Exception:  # noqa: BLE001 - not installed: still record something
        return "unknown"


def scene_period(rate: float, budget: float, robots: int) -> float:
    """Seconds between ``/scene/robots`` updates: at most ``rate`` per second, and at
    most ``budget`` robot entities per second in all, but the budget never slows the
    updates below 1 Hz."""
    per_second = min(max(rate, 0.01), max(budget / max(robots, 1), 1.0))
    return 1.0 / per_second


def zenoh_config_metadata(conf: Any, source: str | None) -> dict[str, str]:
    """The ``zenoh_config`` metadata record: where the config came from and the
    config as JSON with its secrets redacted (:func:`executive.security.redact.redact`)."""
    try:
        conf_json = redact(json.loads(str(conf)))
    except ValueError:
        conf_json = {"unreadable": True}
    return {"source": str(source) if source else "built-in client",
            "config": json.dumps(conf_json, sort_keys=True)}


def _stamp_ns(stamp: Any, fallback: int) -> int:
    try:
        f = float(stamp)
    except (TypeError, ValueError):
        return fallback
    if not math.isfinite(f) or f <= 0 or f > 9.2e9:
        return fallback
    return int(f * 1e9)


def subscribe_traffic(stack: contextlib.ExitStack, make_conf: Callable[[], Any], key: str,
                      deliver: Callable[[tuple], None], name: str) -> Any:
    """Open two Zenoh sessions on ``stack`` and hand every sample on ``key`` and every liveliness
    token change under it to ``deliver``, as the recorder's queue items:
    ``("sample" | "delete", key, payload, t_ns)`` and ``("liveliness", key, "put" | "delete", t_ns)``.
    Returns the samples' session (queries go there); the recorder and the live view share this.

    Both subscribers queue in Zenoh's FIFO (:func:`executive.bus.queued_subscriber`).  The tokens
    have a session of their own: with a liveliness subscriber on the samples' session, 500 robots at
    10 Hz lost 0-35 % of their heartbeats and poses before they reached this process, run after run;
    with it on its own session none were lost (benchmarks/executive_fleet.py, 2026-12-22; a bare
    counting subscriber beside it on the same router always received everything)."""
    import zenoh

    session = stack.enter_context(bus.closing(zenoh.open(make_conf()), name))
    tokens = stack.enter_context(bus.closing(zenoh.open(make_conf()), f"{name}-liveliness"))

    def on_sample(sample: Any) -> None:
        kind = "sample" if sample.kind == zenoh.SampleKind.PUT else "delete"
        deliver((kind, str(sample.key_expr), sample.payload.to_bytes(), time.time_ns()))

    def on_token(sample: Any) -> None:
        kind = "put" if sample.kind == zenoh.SampleKind.PUT else "delete"
        deliver(("liveliness", str(sample.key_expr), kind, time.time_ns()))

    stack.enter_context(bus.queued_subscriber(session, key, on_sample, name=name))
    stack.enter_context(bus.queued_subscriber(tokens, key, on_token, liveliness=True, name=f"{name}-liveliness", history=True))
    return session


class _Robot:
    __slots__ = ("x", "y", "heading", "state", "trail", "last_trail", "lost", "seen")

    def __init__(self, trail_points: int) -> None:
        self.x = self.y = self.heading = 0.0
        self.state = ""
        self.trail: deque[tuple[float, float]] = deque(maxlen=trail_points)
        self.last_trail = -math.inf
        self.lost = False
        self.seen = False


class Recorder:
    """The recorder's lifecycle: ``setup()`` opens the file and the session,
    ``run(stop)`` writes until ``stop`` is set, ``shutdown()`` finishes the file."""

    def __init__(self, config: RecorderConfig) -> None:
        self.config = config
        self.ready = threading.Event()
        self.received = 0
        self.written = 0
        self.malformed = 0
        self.liveliness = 0
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._stack = contextlib.ExitStack()
        """The file, the session and its subscribers; closed in reverse by ``shutdown``."""
        self._session: Any = None
        self._file: Any = None
        self._writer: Writer | None = None
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._channel_type: dict[str, Any] = {}
        self._key_types: dict[str, tuple[Any, Any]] = {}
        """Each key's message type and decoder (bus.message_type, bus.decoder), parsed once."""
        self._last_log: dict[int, int] = {}
        self._stop_graph = threading.Event()
        self._want_graph = threading.Event()
        self._query_keys: queue.SimpleQueue = queue.SimpleQueue()
        self._asked: set[str] = set()
        self._graph_thread: threading.Thread | None = None
        # scene state
        self._mission: Any = None
        self._objects: list[Any] = []
        self._graph: Any = None
        self._digest = ""
        self._scale = 1.0
        self._robots: dict[str, _Robot] = {}
        self._tours: dict[str, tuple[int, list, float]] = {}
        self._robots_dirty = False
        self._ros2: Any = None

    # --- lifecycle ---------------------------------------------------------------

    def setup(self) -> None:
        """Load the mission, open the file (header, metadata, first scene), then the
        Zenoh session and its subscribers; a bad mission fails before anything is opened."""
        cfg = self.config
        if not hasattr(Writer, "flush"):  # mcap < 1.5 cannot close a chunk on demand: no crash safety
            raise RuntimeError("the recorder needs mcap >= 1.5 (mcap.writer.Writer.flush); pip install -U mcap")
        mission_text = None
        if cfg.mission is not None:
            from planner.mission import load

            self._mission = load(cfg.mission)  # bad file: MissionError before anything is opened
            self._objects = list(self._mission.objects)
            mission_text = Path(cfg.mission).read_text(encoding="utf-8")

        def make_conf() -> Any:  # a config per session (subscribe_traffic opens two)
            return bus.make_config(mode="client", endpoints=list(cfg.connect), config_file=cfg.zenoh_config)

        conf = make_conf()
        Path(cfg.output).parent.mkdir(parents=True, exist_ok=True)
        stack = self._stack
        self._file = stack.enter_context(open(cfg.output, "wb"))
        if cfg.ros2 is not None:  # the ROS 2 channels go to LOG.ros2.mcap (executive/ros2/record.py says why)
            from executive.ros2.record import Ros2Log, ros2_log_path

            self._ros2 = stack.enter_context(Ros2Log(ros2_log_path(cfg.output), f"bcov-mission {package_version()} recorder"))
        stack.callback(self._finish_file)  # after the session is closed: write what arrived, then the summary
        compression = CompressionType.NONE
        try:
            import zstandard  # noqa: F401

            compression = CompressionType.ZSTD
        except ImportError:
            pass
        self._writer = Writer(self._file, chunk_size=cfg.chunk_size, compression=compression)
        self._writer.start(profile="", library=f"bcov-mission {package_version()} recorder")
        now = time.time_ns()
        self._writer.add_metadata("recorder", {
            "command_line": json.dumps(cfg.command_line or sys.argv),
            "version": package_version(),
            "started": datetime.now(timezone.utc).isoformat(),
            "connect": json.dumps(list(cfg.connect)),
            "key": cfg.key,
        })
        if mission_text is not None:
            self._writer.add_metadata("mission", {"path": str(cfg.mission), "text": mission_text,
                                                  "name": self._mission.name})
        self._writer.add_metadata("zenoh_config", zenoh_config_metadata(conf, cfg.zenoh_config))
        self._write_json(TF_TOPIC, "foxglove.FrameTransform", None, scene.frame_transform(now), now)
        if self._mission is not None:
            self._emit_site(now)
        self._writer.flush()
        self._file.flush()
        stack.callback(self._join_graph_thread)  # once the session is closed (a pending query ends)
        self._session = subscribe_traffic(stack, make_conf, cfg.key, self._queue.put, "recorder")
        if cfg.ros2 is not None:
            self._subscribe_ros2(stack)
        self._graph_thread = threading.Thread(target=self._graph_loop, name="recorder-graph", daemon=True)
        self._graph_thread.start()
        stack.callback(self._stop_graph_thread)  # first thing on shutdown
        self.ready.set()

    def _subscribe_ros2(self, stack: contextlib.ExitStack) -> None:
        from executive.ros2.bridge import namespace, open_ros_session
        from executive.ros2.record import subscribe_keys

        ros = open_ros_session(stack, self.config.ros2, self._session)
        q = self._queue

        def on_ros2(sample: Any) -> None:
            att = sample.attachment.to_bytes() if sample.attachment is not None else None
            q.put(("ros2", str(sample.key_expr), (sample.payload.to_bytes(), att), time.time_ns()))

        ns = namespace(bus.KeySpace(self._mission.name)) if self._mission is not None else None
        for key in subscribe_keys(self.config.ros2.domain, ns):
            stack.enter_context(ros.declare_subscriber(key, on_ros2))

    def run(self, stop: threading.Event) -> None:
        """Write samples until ``stop`` is set (then drain what has arrived)."""
        cfg = self.config
        next_flush = time.monotonic() + cfg.flush_interval
        next_scene = time.monotonic()
        next_stats = time.monotonic() + 1.0
        while not stop.is_set():
            timeout = max(0.0, min(next_flush, next_scene, next_stats) - time.monotonic())
            try:
                item = self._queue.get(timeout=min(timeout, 0.2))
                self._handle(item)
                # drain a burst without re-checking the clocks each time
                for _ in range(2000):
                    self._handle(self._queue.get_nowait())
            except queue.Empty:
                pass
            now = time.monotonic()
            if now >= next_scene:
                next_scene = now + scene_period(cfg.scene_rate, cfg.scene_budget,
                                                sum(1 for r in self._robots.values() if r.seen))
                self._emit_robots(time.time_ns())
            if now >= next_stats:
                next_stats = now + 1.0
                self._emit_stats(time.time_ns())
            if now >= next_flush:
                next_flush = now + cfg.flush_interval
                assert self._writer is not None
                self._writer.flush()
                if self._ros2 is not None:
                    self._ros2.flush()

    def shutdown(self) -> None:
        """Stop receiving, write everything received, and finish the file (summary + index).
        Idempotent; also finishes what a failed ``setup`` had opened."""
        self._stack.close()

    def _stop_graph_thread(self) -> None:
        self._stop_graph.set()
        self._query_keys.put(None)

    def _join_graph_thread(self) -> None:
        if self._graph_thread is not None:
            self._graph_thread.join(timeout=5.0)

    def _finish_file(self) -> None:
        if self._writer is not None:
            while True:
                try:
                    self._handle(self._queue.get_nowait())
                except queue.Empty:
                    break
            t = time.time_ns()
            self._emit_robots(t)
            self._emit_stats(t)
            self._writer.add_metadata("recorder_summary", {
                "received": str(self.received), "written": str(self.written),
                "malformed": str(self.malformed), "liveliness": str(self.liveliness),
                "channels": str(len(self._channels)),
                "ended": datetime.now(timezone.utc).isoformat()})
            self._writer.finish()
        assert self._file is not None
        self._file.flush()
        os.fsync(self._file.fileno())

    # --- writing -------------------------------------------------------------------

    def _schema_id(self, name: str, data: bytes) -> int:
        sid = self._schemas.get(name)
        if sid is None:
            assert self._writer is not None
            sid = self._schemas[name] = self._writer.register_schema(name, "jsonschema", data)
        return sid

    def _channel_id(self, topic: str, schema_name: str | None, schema: bytes | None) -> int:
        cid = self._channels.get(topic)
        if cid is None:
            assert self._writer is not None
            sid = 0 if schema_name is None else self._schema_id(schema_name, schema or b"")
            cid = self._channels[topic] = self._writer.register_channel(topic, "json", sid)
        return cid

    def _write(self, cid: int, data: bytes, log_ns: int, publish_ns: int) -> None:
        assert self._writer is not None
        last = self._last_log.get(cid, 0)
        log_ns = max(log_ns, last)  # log_time never goes backwards within a channel
        self._last_log[cid] = log_ns
        self._writer.add_message(cid, log_time=log_ns, data=data, publish_time=publish_ns)
        self.written += 1

    def _write_json(self, topic: str, schema_name: str | None, schema: dict | None, obj: Any, t_ns: int) -> None:
        if schema_name is not None and schema_name.startswith("foxglove."):
            data = foxglove_schema_bytes(schema_name)
        else:
            data = schema_bytes(schema) if schema is not None else None
        cid = self._channel_id(topic, schema_name, data)
        self._write(cid, json.dumps(obj, separators=(",", ":"), allow_nan=False).encode(), t_ns, t_ns)

    def _type_channel(self, key: str, tp: Any) -> int:
        cid = self._channels.get(key)
        if cid is None:
            name = "bcov." + (tp.__name__ if isinstance(tp, type) else "Command")
            cid = self._channel_id(key, name, schema_bytes(schema_for(tp)))
            self._channel_type[key] = tp
        return cid

    def _handle(self, item: tuple) -> None:
        kind, key, payload, t = item
        if kind == "liveliness":
            self._handle_liveliness(key, payload, t)
            return
        if kind == "ros2":
            self._ros2.write(key, *payload, t)
            return
        self.received += 1
        if kind == "delete":
            self._malformed(key, "zenoh delete sample", b"", t)
            return
        if _LONG_DIGITS.search(payload) and _has_big_int(payload):
            self._malformed(key, "integer beyond 2**53 (JavaScript readers lose precision)", payload, t)
            return
        known = self._key_types.get(key)
        if known is None:  # one parse per key, not per sample (hundreds of robots at 10 Hz)
            known = self._key_types[key] = (bus.message_type(key), bus.decoder(key))
        tp, dec = known
        if tp is None:
            try:
                obj = json.loads(payload.decode("utf-8"), parse_constant=_reject)
            except (ValueError, UnicodeDecodeError):
                self._malformed(key, "unknown key and not JSON", payload, t)
                return
            if not isinstance(obj, dict):
                self._malformed(key, "unknown key and not a JSON object", payload, t)
                return
            self._write(self._channel_id(key, None, None), payload, t, _stamp_ns(obj.get("stamp"), t))
            return
        try:
            msg = dec.decode(payload)
        except (msgspec.DecodeError, UnicodeDecodeError, ValueError) as exc:
            self._malformed(key, f"not a valid {getattr(tp, '__name__', 'Command')}: {exc}", payload, t)
            return
        self._write(self._type_channel(key, tp), payload, t, _stamp_ns(getattr(msg, "stamp", None), t))
        self._derive(key, msg, t)

    def _malformed(self, key: str, reason: str, payload: bytes, t: int) -> None:
        self.malformed += 1
        self._write_json(MALFORMED_TOPIC, "bcov.Malformed", MALFORMED_SCHEMA, {
            "key": key, "reason": reason[:500], "size": len(payload),
            "payload": base64.b64encode(payload[:_MAX_MALFORMED_BYTES]).decode("ascii")}, t)

    def _handle_liveliness(self, key: str, kind: str, t: int) -> None:
        self.liveliness += 1
        parsed = bus.parse_key(key)
        robot = parsed[2] if parsed is not None and parsed[1:4:2] == ("robot", "alive") else ""
        self._write_json(LIVELINESS_TOPIC, "bcov.Liveliness", LIVELINESS_SCHEMA,
                         {"key": key, "kind": kind, "robot": robot}, t)
        if kind == "put" and robot:
            # the robot's order and the tour it drives, each published once per plan: a recorder
            # or view started after them asks (the supervisor answers the first, the robot the second)
            for key in (parsed[0].assign(robot), parsed[0].tour(robot)):
                if key not in self._channels and key not in self._asked:
                    self._asked.add(key)
                    self._query_keys.put(key)
        who = f"robot {robot}" if robot else key
        text = f"{who} is alive (token declared)" if kind == "put" else f"{who} token dropped"
        self._write_json(EVENTS_TOPIC, "foxglove.Log", None,
                         scene.log_message(t, scene.LOG_DEBUG, text, "liveliness"), t)

    # --- scene ---------------------------------------------------------------------

    def _robot(self, robot: str) -> _Robot:
        r = self._robots.get(robot)
        if r is None:
            r = self._robots[robot] = _Robot(self.config.trail_points)
        return r

    def _derive(self, key: str, msg: Any, t: int) -> None:
        match msg:
            case m.Pose():
                r = self._robot(msg.robot)
                r.x, r.y, r.heading, r.state, r.seen = msg.x, msg.y, msg.heading, msg.state, True
                if t / 1e9 - r.last_trail >= self.config.trail_spacing:
                    r.trail.append((msg.x, msg.y))
                    r.last_trail = t / 1e9
                self._robots_dirty = True
            case m.TourReport():
                old = self._tours.get(msg.robot)
                if old is None or msg.plan_seq >= old[0]:
                    self._tours[msg.robot] = (msg.plan_seq, [tuple(p) for p in msg.waypoints], msg.length)
                    self._emit_plan(t, {msg.robot: self._tours[msg.robot]}, ())
            case m.Assignment():
                if msg.graph_digest and self._digest and msg.graph_digest != self._digest:
                    self._want_graph.set()
                old = self._tours.get(msg.robot)
                if not msg.active and old is not None and msg.plan_seq > old[0]:
                    del self._tours[msg.robot]
                    self._emit_plan(t, {}, (msg.robot,))
            case m.MissionEvent():
                level = {"lost": scene.LOG_WARNING, "failed": scene.LOG_ERROR,
                         "aborted": scene.LOG_WARNING}.get(msg.kind, scene.LOG_INFO)
                who = msg.robot or ", ".join(msg.robots)
                text = f"{msg.kind}{' ' + who if who else ''} (plan {msg.plan_seq})" + (f": {msg.detail}" if msg.detail else "")
                self._write_json(EVENTS_TOPIC, "foxglove.Log", None, scene.log_message(t, level, text, "supervisor"), t)
                if msg.kind == "lost" and msg.robot:
                    self._robot(msg.robot).lost = True
                    self._robots_dirty = True
                    if msg.robot in self._tours:
                        del self._tours[msg.robot]
                        self._emit_plan(t, {}, (msg.robot,))
                elif msg.kind == "joined" and msg.robot:
                    self._robot(msg.robot).lost = False
                    self._robots_dirty = True
            case m.CommandRecord():
                cmd = type(msg.command).__name__
                fields = {f: getattr(msg.command, f) for f in msg.command.__struct_fields__ if f != "stamp"}
                args = " ".join(f"{k}={v}" for k, v in fields.items())
                text = f"command {cmd}{' ' + args if args else ''}: {'ok' if msg.reply.ok else 'FAILED'}" + \
                    (f" - {msg.reply.message}" if msg.reply.message else "")
                level = scene.LOG_INFO if msg.reply.ok else scene.LOG_WARNING
                self._write_json(EVENTS_TOPIC, "foxglove.Log", None, scene.log_message(t, level, text, "operator"), t)
                if isinstance(msg.command, m.AddObject) and msg.reply.ok:
                    known = {o.id for o in self._objects}
                    self._objects += [o for o in msg.command.objects if o.id not in known]
                    self._emit_site(t)
            case m.GraphMessage():
                if msg.digest != self._digest:
                    self._graph, self._digest = msg.graph, msg.digest
                    self._emit_site(t)
            case _:
                pass

    def _emit_site(self, t: int) -> None:
        sensor = self._mission.sensor if self._mission is not None else None
        depot = tuple(self._mission.depot.position) if self._mission is not None else None
        self._scale = scene.site_scale(self._objects, self._graph)
        upd = scene.site_update(t, self._objects, sensor.r_min if sensor else None,
                                sensor.r_max if sensor else None, self._graph, depot)
        self._write_json(SCENE_SITE, "foxglove.SceneUpdate", None, upd, t)
        self._write_json(TF_TOPIC, "foxglove.FrameTransform", None, scene.frame_transform(t), t)

    def _emit_plan(self, t: int, tours: dict, removed: tuple) -> None:
        self._write_json(SCENE_PLAN, "foxglove.SceneUpdate", None,
                         scene.plan_update(t, tours, removed, self._scale), t)

    def _emit_robots(self, t: int) -> None:
        if not self._robots_dirty:
            return
        self._robots_dirty = False
        views = [scene.RobotView(name, r.x, r.y, r.heading, r.state, tuple(r.trail), r.lost)
                 for name, r in sorted(self._robots.items(), key=lambda kv: bus.robot_order(kv[0])) if r.seen]
        if views:
            self._write_json(SCENE_ROBOTS, "foxglove.SceneUpdate", None, scene.robots_update(t, views, self._scale), t)

    def _emit_stats(self, t: int) -> None:
        self._write_json(STATS_TOPIC, "bcov.RecorderStats", STATS_SCHEMA, {
            "received": self.received, "written": self.written, "malformed": self.malformed,
            "liveliness": self.liveliness, "queue": self._queue.qsize(), "channels": len(self._channels)}, t)

    # --- graph ---------------------------------------------------------------------

    def _graph_loop(self) -> None:
        """Fetch the graph from the supervisor's queryable (retried until one answers, and
        again whenever an assignment names a graph digest we do not have), and fetch the
        current assignment and tour of each robot whose token appears before any of them
        was recorded (a recorder started late still logs the plan in force, and a view
        started late draws it on ``/scene/plan``)."""
        graph_pending = True
        asking: dict[str, tuple[int, float]] = {}  # key -> (times asked, when next)
        while not self._stop_graph.is_set():
            if self._want_graph.is_set():
                self._want_graph.clear()
                graph_pending = True
            if graph_pending and self._fetch(bus.ANY_MISSION.graph):
                graph_pending = False
            try:
                key = self._query_keys.get(timeout=self.config.graph_retry if graph_pending else 0.2)
            except queue.Empty:
                key = ""
            if key is None:
                continue  # the stop sentinel
            now = time.monotonic()
            if key:
                asking.setdefault(key, (0, now))
            # a token can come before the robot's first order exists (the plan is being made), and
            # that order can be published before our subscriber reached the router: ask again
            for k, (n, at) in list(asking.items()):
                if k in self._channels or n >= self._ASK_AGAIN:
                    del asking[k]
                elif now >= at:
                    if self._fetch(k):
                        del asking[k]
                    else:
                        asking[k] = (n + 1, now + self.config.graph_retry)

    _ASK_AGAIN = 10
    """Times a robot's assignment is asked for when nobody answered (once a ``graph_retry``)."""

    def _fetch(self, key: str) -> bool:
        got = False
        try:
            for reply in self._session.get(key, timeout=2.0):
                ok = reply.ok
                if ok is not None:
                    self._queue.put(("sample", str(ok.key_expr), ok.payload.to_bytes(), time.time_ns()))
                    got = True
        except Exception:  # noqa: BLE001 - session closing, router away: retry later
            pass
        return got


_LONG_DIGITS = re.compile(rb"(?<![\d.])\d{16,}(?![\d.eE])")  # an integer token of 16+ digits


def _has_big_int(payload: bytes) -> bool:
    try:
        obj = json.loads(payload.decode("utf-8"), parse_constant=_reject)
    except (ValueError, UnicodeDecodeError):
        return False  # not JSON: the decoders below reject it with a better reason
    stack = [obj]
    while stack:
        node = stack.pop()
        if isinstance(node, bool):
            continue
        if isinstance(node, int) and abs(node) > 2**53:
            return True
        if isinstance(node, dict):
            stack.extend(node.values())
        elif isinstance(node, list):
            stack.extend(node)
    return False


def _reject(name: str) -> Any:
    raise ValueError(f"non-standard JSON constant {name}")


def main(config: RecorderConfig, stop: threading.Event | None = None) -> int:
    """Run the recorder until SIGINT/SIGTERM (or ``stop``); the file is always finished."""
    stop = stop_on_signals(stop)
    rec = Recorder(config)
    try:
        rec.setup()
        if not config.quiet:
            print(f"recorder: ready, recording {config.key} to {config.output}", file=sys.stderr, flush=True)
        rec.run(stop)
    finally:
        with stall_report("recorder: shutdown"):
            rec.shutdown()
    if not config.quiet:
        print(f"recorder: wrote {rec.written} messages ({rec.received} samples, {rec.malformed} malformed, "
              f"{rec.liveliness} liveliness changes) to {config.output}", file=sys.stderr, flush=True)
    return 0
