"""Zenoh plumbing of the mission bus: configs, the key space, publishing helpers.

The supervisor (or ``start``) runs an embedded router; agents, the recorder and
operator commands are clients.  Built-in configs are loopback-only with
multicast scouting off; a ``--zenoh-config`` JSON5 file replaces them (TLS,
auth, other hosts).
"""

from __future__ import annotations

import json
import re
import socket
from pathlib import Path
from typing import Any

import zenoh


__all__ = [
    "DEFAULT_ENDPOINT",
    "router_config",
    "client_config",
    "load_config",
    "make_config",
    "mission_slug",
    "KeySpace",
    "free_port",
    "reliable_publisher",
    "lossy_publisher",
    "put",
    "query",
]

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"


def _base_config(mode: str) -> zenoh.Config:
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "false")
    return conf


def router_config(listen: list[str]) -> zenoh.Config:
    """Router on ``listen`` endpoints, multicast scouting off, no outgoing connections."""
    conf = _base_config("router")
    conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    conf.insert_json5("connect/endpoints", "[]")
    # The router keeps the endpoint: a restarted supervisor rebinds the same port.
    return conf


def client_config(connect: list[str]) -> zenoh.Config:
    """Client of the router at ``connect``; it keeps retrying when the router goes away."""
    conf = _base_config("client")
    conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
    conf.insert_json5("listen/endpoints", "[]")
    return conf


def load_config(path: str | Path) -> zenoh.Config:
    """A standard Zenoh JSON5 config file (replaces the built-in config)."""
    return zenoh.Config.from_file(str(path))


def make_config(*, mode: str, endpoints: list[str], config_file: str | Path | None = None) -> zenoh.Config:
    """``config_file`` if given, else the built-in router (listen) or client (connect) config."""
    if config_file is not None:
        return load_config(config_file)
    return router_config(endpoints) if mode == "router" else client_config(endpoints)


def mission_slug(name: str) -> str:
    """A key-expression-safe name: lowercase, runs of other characters become '-'."""
    slug = re.sub(r"[^a-z0-9_-]+", "-", name.lower()).strip("-")
    return slug or "mission"


class KeySpace:
    """Key expressions of one mission, ``bcov/<slug>/...`` (one subtree per robot)."""

    def __init__(self, mission: str) -> None:
        self.mission = mission_slug(mission)
        self.root = f"bcov/{self.mission}"

    # robot subtree
    def robot(self, robot: str, channel: str) -> str:
        return f"{self.root}/robot/{robot}/{channel}"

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
    def all(self) -> str:
        return f"{self.root}/**"

    def parse(self, key: str) -> tuple[str, str, str] | None:
        """``(area, robot_or_empty, channel)`` of a key in this mission, or None.

        ``robot/R/pose`` -> ("robot", "R", "pose"); ``assign/R`` -> ("assign", "R", "assign");
        ``supervisor/status`` -> ("supervisor", "", "status")."""
        prefix = self.root + "/"
        if not key.startswith(prefix):
            return None
        parts = key[len(prefix) :].split("/")
        if len(parts) == 3 and parts[0] == "robot":
            return ("robot", parts[1], parts[2])
        if len(parts) == 2 and parts[0] == "assign":
            return ("assign", parts[1], "assign")
        if len(parts) == 2 and parts[0] == "supervisor":
            return ("supervisor", "", parts[1])
        return None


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


def lossy_publisher(session: zenoh.Session, key: str) -> zenoh.Publisher:
    """Default (drop on congestion) publisher for periodic data: heartbeats, poses."""
    return session.declare_publisher(key)


def put(publisher: zenoh.Publisher, msg: Any) -> None:
    from executive.messages import encode  # lazy: `import executive.bus` stays light for the CLI

    publisher.put(encode(msg))


def query(session: zenoh.Session, key: str, payload: bytes | None = None, timeout: float = 2.0) -> list[bytes]:
    """Send a query and return the payloads of its OK replies (empty list if none came)."""
    out: list[bytes] = []
    kwargs: dict[str, Any] = {"timeout": timeout}
    if payload is not None:
        kwargs["payload"] = payload
    for reply in session.get(key, **kwargs):
        ok = reply.ok
        if ok is not None:
            out.append(ok.payload.to_bytes())
    return out
