"""Live Foxglove view of a running mission, both ways (issue 13).

``bcov-mission view`` is a bus client like the recorder and serves, over the
Foxglove WebSocket protocol (the official ``foxglove-sdk``), exactly what the
recorder writes to its MCAP log: the raw ``bcov/**`` channels with their JSON
Schemas, ``/scene/site``, ``/scene/plan``, ``/scene/robots``, ``/events`` and
``/tf`` of Williams & Burdick's mission (ICRA 2006, Sections III-V: the site,
the tours, their revisions).  It does so by *being* the recorder with another
writer: :class:`LiveView` subclasses :class:`executive.recorder.Recorder` and
replaces its ``mcap.writer.Writer`` by :class:`FoxgloveWriter`, so the
per-sample logic (decoding, malformed samples, scene derivation) is one piece.

The operator commands are Foxglove services; each call goes through
:func:`executive.operator.send_command`, the path of the CLI, with the CLI's
Reply and, under ``--credentials``, the operator role's authorization.

Nothing here can slow the mission: Zenoh callbacks only ``put_nowait`` into a
bounded queue (a full queue drops and counts), and the SDK never blocks a
``log``: each client has a bounded backlog whose oldest data message is
dropped when it fills (``message_backlog_size``).  A late-joining client gets
the current site, plan and robots, and the latest message of every raw
channel, when it subscribes.

Known SDK limit (foxglove-sdk 0.30, ``ConnectedClient::advertise_channels``): a
new channel's advertisement is queued before the channel enters the client's
table, so a client that subscribes at once can be told "Unknown channel ID"
when the server thread is descheduled in between.  Nothing on this side can
close that window; a client that asks again gets the channel, and the latest
message with it (``subscribed``).
"""

from __future__ import annotations

import contextlib
import queue
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import msgspec

from executive import bus, scene
from executive import messages as m
from executive.mcap_schema import schema_bytes, schema_for
from executive.recorder import EVENTS_TOPIC, SCENE_PLAN, SCENE_ROBOTS, Recorder, RecorderConfig, subscribe_traffic
from executive.signals import stop_on_signals

__all__ = ["ViewConfig", "LiveView", "FoxgloveWriter", "SERVICES", "VIEW_READY", "parse_listen", "ws_url", "served_url", "main"]

VIEW_READY = "view: ready"
"""The line ``bcov-mission view`` prints once it serves and its subscribers are declared."""

SERVICES: dict[str, type] = {
    "status": m.Status,
    "pause": m.Pause,
    "resume": m.Resume,
    "replan": m.Replan,
    "ignore": m.Ignore,
    "robot_add": m.RobotAdd,
    "robot_remove": m.RobotRemove,
    "abort": m.Abort,
}
"""Foxglove service name -> operator command; the request is the command as JSON
(``{}`` for the ones without fields), the response the supervisor's Reply."""


def parse_listen(text: str, default_host: str = "127.0.0.1") -> tuple[str, int]:
    """``[HOST:]PORT`` -> (host, port); ValueError with the reason."""
    host, sep, port = text.rpartition(":")
    host = host.strip("[]") if sep else default_host
    try:
        p = int(port)
    except ValueError:
        raise ValueError(f"--foxglove {text!r}: expected [HOST:]PORT, e.g. 8765 or 127.0.0.1:8765") from None
    if not 0 <= p <= 65535 or not host:
        raise ValueError(f"--foxglove {text!r}: expected [HOST:]PORT with a port in 0..65535")
    return host, p


def ws_url(host: str, port: int) -> str:
    """The address a Foxglove client opens (IPv6 hosts in brackets)."""
    return f"ws://[{host}]:{port}" if ":" in host else f"ws://{host}:{port}"


def served_url(log_path: str) -> str:
    """The ``ws://`` address in the ready line of a view's output (the port actually bound)."""
    import re

    with open(log_path, "rb") as f:
        found = re.search(rb"serving (ws://\S+)", f.read())
    return found.group(1).decode() if found else "(address not printed)"


@dataclass
class ViewConfig:
    """What ``bcov-mission view`` (or ``start --foxglove``) asks of the view."""

    connect: list[str] = field(default_factory=lambda: [bus.DEFAULT_ENDPOINT])
    host: str = "127.0.0.1"
    port: int = 8765
    zenoh_config: str | None = None
    """Zenoh JSON5 config (the operator role's under ``--credentials``): the view's
    session and the service calls' sessions."""
    mission: str | None = None
    """Mission file: the objects and the sensor band of the site, and the mission's name."""
    key: str = "bcov/**"
    queue_size: int = 20000
    """Most bus samples waiting to be served; beyond that, samples are dropped and counted."""
    backlog: int = 256
    """Most messages buffered per Foxglove client; the SDK drops the oldest beyond (a live
    view wants fresh data: at 10 robots, ~300 messages/s, 256 is under a second of lag)."""
    command_timeout: float = 5.0
    quiet: bool = False


class FoxgloveWriter:
    """The part of ``mcap.writer.Writer`` the recorder uses, publishing to the
    channels of a Foxglove SDK context instead of a file.  Keeps each channel's
    latest message so that a late subscriber can be given it (:meth:`relog`)."""

    def __init__(self, context: Any) -> None:
        self._context = context
        self._schemas: list[Any] = [None]  # schema id 0: no schema, as in MCAP
        self._channels: list[Any] = []
        self._by_topic: dict[str, int] = {}
        self._latest: dict[int, bytes] = {}

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        import foxglove

        self._schemas.append(foxglove.Schema(name=name, encoding=encoding, data=data))
        return len(self._schemas) - 1

    def register_channel(self, topic: str, message_encoding: str, schema_id: int) -> int:
        import foxglove

        ch = foxglove.Channel(topic, message_encoding=message_encoding, schema=self._schemas[schema_id],
                              context=self._context)
        self._channels.append(ch)
        self._by_topic[topic] = len(self._channels) - 1
        return len(self._channels) - 1

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int) -> None:  # noqa: ARG002
        self._latest[channel_id] = data
        self._channels[channel_id].log(data, log_time=log_time)

    def relog(self, topic: str, log_time: int) -> None:
        """Log ``topic``'s latest message again (for a client that just subscribed)."""
        cid = self._by_topic.get(topic)
        if cid is not None and cid in self._latest:
            self._channels[cid].log(self._latest[cid], log_time=log_time)

    def flush(self) -> None:
        """Nothing to flush: every message went out when logged."""

    def close(self) -> None:
        for ch in self._channels:
            ch.close()


class _Listener:
    """SDK callbacks (on the server's threads): only enqueue, never block."""

    def __init__(self, view: "LiveView") -> None:
        self._view = view

    def on_subscribe(self, client: Any, channel: Any) -> None:  # noqa: ARG002
        self._view.subscribed(channel.topic)


class LiveView(Recorder):
    """The recorder's per-sample logic served live: ``setup()`` starts the server and
    the Zenoh session, ``run(stop)`` (the recorder's loop) serves until ``stop``,
    ``shutdown()`` closes everything."""

    def __init__(self, config: ViewConfig) -> None:
        super().__init__(RecorderConfig(output="", connect=list(config.connect), zenoh_config=config.zenoh_config,
                                        mission=config.mission, key=config.key, quiet=config.quiet))
        self.view = config
        self.dropped = 0
        self.server: Any = None
        self._queue = queue.Queue(maxsize=config.queue_size)
        self._scopes = contextlib.ExitStack()
        self._slug: str | None = None

    # --- lifecycle ---------------------------------------------------------------

    def setup(self) -> None:
        """Load the mission, start the WebSocket server with the services, publish the
        site, then open the Zenoh session and its subscribers."""
        import foxglove
        from foxglove.websocket import Capability

        cfg = self.view
        if cfg.mission is not None:
            from planner.mission import load

            self._mission = load(cfg.mission)  # bad file: MissionError before anything is opened
            self._objects = list(self._mission.objects)
            self._slug = bus.mission_slug(self._mission.name)

        def make_conf() -> Any:  # a config per session (subscribe_traffic opens two)
            return bus.make_config(mode="client", endpoints=list(cfg.connect), config_file=cfg.zenoh_config)

        make_conf()  # a bad --zenoh-config fails here, before the server starts
        stack = self._scopes
        context = foxglove.Context()
        self._writer = FoxgloveWriter(context)  # type: ignore[assignment]
        stack.callback(self._writer.close)  # type: ignore[union-attr]
        self.server = foxglove.start_server(
            name=f"bcov-mission {self._mission.name if self._mission is not None else 'view'}",
            host=cfg.host, port=cfg.port, capabilities=[Capability.Services], supported_encodings=["json"],
            services=self._services(), server_listener=_Listener(self), context=context,
            message_backlog_size=cfg.backlog)
        stack.callback(self.server.stop)
        now = time.time_ns()
        self._write_json("/tf", "foxglove.FrameTransform", None, scene.frame_transform(now), now)
        if self._mission is not None:
            self._emit_site(now)
        stack.callback(self._stop_graph_loop)  # runs after the session is closed (a pending query ends)
        q = self._queue

        def offer(item: tuple) -> None:  # never waits: a full queue drops (counted)
            try:
                q.put_nowait(item)
            except queue.Full:
                self.dropped += 1

        self._session = subscribe_traffic(stack, make_conf, cfg.key, offer, "view")
        self._graph_thread = threading.Thread(target=self._graph_loop, name="view-graph", daemon=True)
        self._graph_thread.start()
        self.ready.set()

    def shutdown(self) -> None:
        """Close the subscribers, the session, the channels and the server (idempotent)."""
        self._scopes.close()

    def _stop_graph_loop(self) -> None:
        self._stop_graph.set()
        self._query_keys.put(None)
        if self._graph_thread is not None:
            self._graph_thread.join(timeout=5.0)

    # --- late subscribers ------------------------------------------------------------

    def subscribed(self, topic: str) -> None:
        """A client subscribed to ``topic``: give it the current state (from the serving thread)."""
        try:
            self._queue.put_nowait(("resend", topic, None, 0))
        except queue.Full:
            self.dropped += 1

    def _handle(self, item: tuple) -> None:
        if item[0] != "resend":
            super()._handle(item)
            return
        topic, t = item[1], time.time_ns()
        if topic == SCENE_PLAN:
            if self._tours:
                self._emit_plan(t, dict(self._tours), ())
        elif topic == SCENE_ROBOTS:
            self._robots_dirty = True  # the next scene tick sends every robot
        elif topic != EVENTS_TOPIC:  # /scene/site, /tf, raw channels: the latest message is the state
            self._writer.relog(topic, t)  # type: ignore[union-attr]

    # --- services ----------------------------------------------------------------------

    def _services(self) -> list[Any]:
        from foxglove import MessageSchema, Schema, Service, ServiceSchema

        reply_schema = MessageSchema(encoding="json", schema=Schema(
            name="bcov.Reply", encoding="jsonschema", data=schema_bytes(schema_for(m.Reply))))
        out = []
        for name, tp in SERVICES.items():
            request = MessageSchema(encoding="json", schema=Schema(
                name=f"bcov.{tp.__name__}", encoding="jsonschema", data=schema_bytes(schema_for(tp))))
            out.append(Service(name=name, schema=ServiceSchema(name=f"bcov.{tp.__name__}", request=request,
                                                                response=reply_schema),
                               handler=self._handler(name, tp)))
        return out

    def _handler(self, name: str, tp: type) -> Any:
        def handle(request: Any) -> bytes:
            return self.call(name, tp, request.payload)

        return handle

    def call(self, name: str, tp: type, payload: bytes) -> bytes:
        """One service call: decode the command, send it the CLI's way, return the Reply
        as JSON.  A bad request or no supervisor raises (the client gets a call failure)."""
        from executive.operator import OperatorError, send_command

        try:
            cmd = msgspec.json.decode(payload.strip() or b"{}", type=tp)
        except (msgspec.DecodeError, msgspec.ValidationError) as exc:
            raise ValueError(f"{name}: bad request: {exc}") from None
        try:
            reply = send_command(cmd, connect=list(self.view.connect), mission=self._slug,
                                 zenoh_config=self.view.zenoh_config, timeout=self.view.command_timeout)
        except OperatorError as exc:
            raise RuntimeError(f"{name}: {exc}") from None
        return msgspec.json.encode(reply)


def main(config: ViewConfig, stop: threading.Event | None = None) -> int:
    """Serve until SIGINT/SIGTERM (or ``stop``)."""
    stop = stop_on_signals(stop)
    view = LiveView(config)
    try:
        view.setup()
        if not config.quiet:
            print(f"{VIEW_READY}, serving {ws_url(config.host, view.server.port)} (Foxglove: Open connection, "
                  f"Foxglove WebSocket) for {config.key} from {', '.join(config.connect)}", file=sys.stderr, flush=True)
        view.run(stop)
    finally:
        view.shutdown()
    if not config.quiet:
        print(f"view: served {view.written} messages ({view.received} samples, {view.malformed} malformed, "
              f"{view.dropped} dropped)", file=sys.stderr, flush=True)
    return 0
