"""One ROS 2 node over Zenoh, in the rmw_zenoh wire format (:mod:`executive.ros2.wire`).

A :class:`Node` declares its ``NN`` liveliness token, and for each publisher or
service its ``MP``/``SS`` token next to the Zenoh publisher or queryable.  Every
declaration is entered in the node's ExitStack, so ``close()`` (or leaving the
``with``) undeclares them in reverse order.  Service requests are answered on a
worker thread: a handler may block (it sends a command on the mission bus).
"""

from __future__ import annotations

import contextlib
import itertools
import queue
import threading
import time
from typing import Any, Callable

import zenoh
import zenoh.ext

from executive.ros2 import types, wire

__all__ = ["Node", "Publisher"]

_HEARTBEAT_S = 0.5
"""SAMPLE_MISS_DETECTION_HEARTBEAT_PERIOD of rmw_publisher_data.cpp (ms there)."""


def _undeclare(decl: Any, tries: int = 100) -> None:
    """``decl.undeclare()``, retried while zenoh-python reports the object busy.

    zenoh-python 1.10 raises ``RuntimeError('Already borrowed')`` when a declaration is
    undeclared while another thread still holds it (seen for publishers put from
    subscriber callbacks, about one close in four); the borrow ends within milliseconds.
    """
    for _ in range(tries - 1):
        try:
            decl.undeclare()
            return
        except RuntimeError as exc:
            if "borrowed" not in str(exc):
                raise
            time.sleep(0.01)
    decl.undeclare()


class Publisher:
    """A ROS 2 publisher: CDR payload, the 33-byte attachment, sequence numbers from 1."""

    def __init__(self, pub: Any, ros_type: str, token_key: str) -> None:
        self.ros_type = ros_type
        self.key = str(pub.key_expr)
        self.token_key = token_key
        self.gid = wire.gid_of(token_key)
        self._pub = pub
        self._seq = itertools.count(1)
        self._lock = threading.Lock()
        self.published = 0

    def publish(self, msg: Any) -> bytes:
        """Serialize and put ``msg``; returns the payload bytes."""
        return self.publish_cdr(types.serialize(msg, self.ros_type))

    def publish_cdr(self, payload: bytes) -> bytes:
        with self._lock:
            att = wire.Attachment(next(self._seq), time.time_ns(), self.gid).encode()
            self._pub.put(payload, attachment=att)
            self.published += 1
        return payload


class Node:
    """A ROS 2 node named ``/<namespace>/<name>`` on ``session`` in ``domain``."""

    def __init__(self, session: zenoh.Session, domain: int, namespace: str, name: str) -> None:
        self.session = session
        self.domain = domain
        self.namespace = namespace
        self.name = name
        self.zid = str(session.info.zid())
        self._ids = itertools.count(0)
        self.node_id = next(self._ids)
        self.stack = contextlib.ExitStack()
        self.tokens: list[str] = []
        self._work: queue.SimpleQueue = queue.SimpleQueue()
        self._worker: threading.Thread | None = None
        self.dropped_requests = 0
        """Service requests without a valid attachment or payload (dropped, no reply)."""
        self._token(wire.node_token(domain, self.zid, self.node_id, namespace, name))

    def _token(self, key: str) -> None:
        self.stack.callback(_undeclare, self.session.liveliness().declare_token(key))
        self.tokens.append(key)

    def topic(self, name: str) -> str:
        """The fully qualified name of a relative topic or service ``name``."""
        return name if name.startswith("/") else f"{self.namespace.rstrip('/')}/{name}"

    def publisher(self, name: str, ros_type: str, qos: wire.QoS) -> Publisher:
        topic = self.topic(name)
        h = types.type_hash(ros_type)
        key = wire.data_key(self.domain, topic, ros_type, h)
        token = wire.entity_token(self.domain, self.zid, self.node_id, next(self._ids), "MP",
                                  self.namespace, self.name, topic, ros_type, h, qos)
        reliability = zenoh.Reliability.RELIABLE if qos.reliability == wire.RELIABLE else zenoh.Reliability.BEST_EFFORT
        # As rmw_zenoh: drop on congestion unless reliable keep-all.
        cc = zenoh.CongestionControl.BLOCK if (qos.reliability == wire.RELIABLE and qos.history == wire.KEEP_ALL) \
            else zenoh.CongestionControl.DROP
        if qos.transient_local:
            miss = zenoh.ext.MissDetectionConfig(sporadic_heartbeat=_HEARTBEAT_S) if qos.reliability == wire.RELIABLE else None
            pub = zenoh.ext.declare_advanced_publisher(
                self.session, key, cache=zenoh.ext.CacheConfig(max_samples=qos.depth), publisher_detection=True,
                sample_miss_detection=miss, reliability=reliability, congestion_control=cc)
        else:
            pub = self.session.declare_publisher(key, reliability=reliability, congestion_control=cc)
        self.stack.callback(_undeclare, pub)
        self._token(token)
        return Publisher(pub, ros_type, token)

    def service(self, name: str, srv: str, handler: Callable[[Any], Any], qos: wire.QoS = wire.QoS()) -> str:
        """Serve ``srv`` on ``name``: ``handler(request) -> response`` (rosbags messages). Returns the key."""
        topic = self.topic(name)
        spec = types.service(srv)
        key = wire.data_key(self.domain, topic, srv, spec.hash)
        token = wire.entity_token(self.domain, self.zid, self.node_id, next(self._ids), "SS",
                                  self.namespace, self.name, topic, srv, spec.hash, qos)
        self._start_worker()

        def on_query(query: Any) -> None:
            self._work.put((query, spec, handler, key))

        self.stack.enter_context(self.session.declare_queryable(key, on_query, complete=True))
        self._token(token)
        return key

    def _start_worker(self) -> None:
        if self._worker is None:
            self._worker = threading.Thread(target=self._serve, name=f"ros2-{self.name}-services", daemon=True)
            self._worker.start()
            self.stack.callback(self._stop_worker)

    def _stop_worker(self) -> None:
        self._work.put(None)
        if self._worker is not None:
            self._worker.join(timeout=10.0)

    def _serve(self) -> None:
        while (item := self._work.get()) is not None:
            query, spec, handler, key = item
            with query:  # the final reply is sent when the query is dropped
                try:
                    att = wire.Attachment.decode(query.attachment.to_bytes() if query.attachment is not None else b"")
                    req = types.deserialize(query.payload.to_bytes() if query.payload is not None else b"", spec.request)
                except Exception as exc:  # noqa: BLE001 - a malformed request gets no reply, as rmw_zenoh
                    self.dropped_requests += 1
                    self.last_drop = f"{key}: {exc}"
                    continue
                try:
                    resp = types.serialize(handler(req), spec.response)
                except Exception as exc:  # noqa: BLE001 - keep serving; the caller sees no reply
                    self.dropped_requests += 1
                    self.last_drop = f"{key}: handler failed: {exc}"
                    continue
                reply_att = wire.Attachment(att.seq, time.time_ns(), att.gid).encode()
                query.reply(key, resp, attachment=reply_att)

    def close(self) -> None:
        self.stack.close()

    def __enter__(self) -> "Node":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
