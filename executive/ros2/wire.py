"""The rmw_zenoh wire rules, in one place: key expressions, attachments, graph tokens, QoS.

Matches ``rmw_zenoh_cpp`` of ROS 2 Jazzy (>= 0.2.x), Kilted and Rolling (>= 0.6) as
described by its design document (https://github.com/ros2/rmw_zenoh/blob/rolling/docs/design.md,
sections "Graph Cache", "Publishers", "Service Servers", "Quality of Service") and
implemented in ``rmw_zenoh_cpp/src/detail/liveliness_utils.cpp`` (TopicInfo, Entity,
qos_to_keyexpr, mangle_name), ``attachment_helpers.cpp`` (AttachmentData) and
``rmw_publisher_data.cpp`` (sequence numbers from 1, advanced publisher for
TRANSIENT_LOCAL), ``qos.cpp`` (the defaults elided from tokens):

* data key ``<domain>/<topic without outer slashes>/<pkg>::msg::dds_::<Type>_/RIHS01_<hash>``
  (services: ``::srv::`` and the service type, no ``Request_``/``Response_`` suffix);
* attachment of every sample, request and reply: zenoh-ext serialization of
  (int64 sequence number, int64 source timestamp ns, uint8[16] GID), i.e. 8 + 8 bytes
  little-endian, the array length 16 as one LEB128 byte, the 16 GID bytes (33 bytes);
* payload: CDR with its 4-byte encapsulation header (``00 01 00 00``, little-endian);
* liveliness tokens ``@ros2_lv/<domain>/<zid>/<node id>/<entity id>/<kind>/<enclave>/
  <namespace>/<node name>[/<topic>/<type>/<hash>/<qos>]``, ``/`` inside a part as ``%``;
* QoS ``<rel>:<dur>:<hist>,<depth>:<deadline s>,<ns>:<lifespan s>,<ns>:<liv>,<s>,<ns>``
  with every value equal to rmw_zenoh's default (reliable, volatile, keep-last 42,
  infinite durations, automatic liveliness) left empty.

rmw_zenoh makes an entity's GID the XXH3-128 of its token key; any 16 bytes unique to
the entity do (subscribers only compare GIDs), so we use BLAKE2b-128 of the same key.
"""

from __future__ import annotations

import hashlib
import re
import struct
from dataclasses import dataclass

__all__ = [
    "ADMIN_SPACE",
    "CDR_LE_HEADER",
    "GID_SIZE",
    "ATTACHMENT_SIZE",
    "QoS",
    "Attachment",
    "dds_type_name",
    "data_key",
    "mangle",
    "node_token",
    "entity_token",
    "gid_of",
    "ros_name",
]

ADMIN_SPACE = "@ros2_lv"
CDR_LE_HEADER = b"\x00\x01\x00\x00"
GID_SIZE = 16
"""RMW_GID_STORAGE_SIZE since Jazzy (Humble's is 24: not matched here)."""
ATTACHMENT_SIZE = 8 + 8 + 1 + GID_SIZE
_ATT = struct.Struct(f"<qqB{GID_SIZE}s")

KINDS = ("NN", "MP", "MS", "SS", "SC")
"""Node, publisher, subscription, service server, service client."""

# rmw QoS enum values (rmw/types.h) and rmw_zenoh's defaults (qos.cpp).
RELIABLE, BEST_EFFORT = 1, 2
TRANSIENT_LOCAL, VOLATILE = 1, 2
KEEP_LAST, KEEP_ALL = 1, 2
_DEFAULT_DEPTH = 42


@dataclass(frozen=True)
class QoS:
    """The QoS of one endpoint, as far as it is on the wire (token) and in the Zenoh declaration."""

    reliability: int = RELIABLE
    durability: int = VOLATILE
    history: int = KEEP_LAST
    depth: int = 10

    def token(self) -> str:
        """The ``<qos>`` part of a liveliness token (defaults elided, as qos_to_keyexpr)."""
        rel = "" if self.reliability == RELIABLE else str(self.reliability)
        dur = "" if self.durability == VOLATILE else str(self.durability)
        hist = "" if self.history == KEEP_LAST else str(self.history)
        depth = "" if self.depth == _DEFAULT_DEPTH else str(self.depth)
        return f"{rel}:{dur}:{hist},{depth}:,:,:,,"

    @property
    def transient_local(self) -> bool:
        return self.durability == TRANSIENT_LOCAL

    def describe(self) -> str:
        return (f"{'reliable' if self.reliability == RELIABLE else 'best effort'}, "
                f"{'transient local' if self.transient_local else 'volatile'}, "
                f"{'keep last ' + str(self.depth) if self.history == KEEP_LAST else 'keep all'}")


@dataclass(frozen=True)
class Attachment:
    """The attachment of every rmw_zenoh sample, request and reply."""

    seq: int
    timestamp_ns: int
    gid: bytes

    def encode(self) -> bytes:
        if len(self.gid) != GID_SIZE:
            raise ValueError(f"GID must be {GID_SIZE} bytes, got {len(self.gid)}")
        return _ATT.pack(self.seq, self.timestamp_ns, GID_SIZE, self.gid)

    @classmethod
    def decode(cls, data: bytes) -> "Attachment":
        """The attachment in ``data``; ValueError when it is not the 33-byte layout."""
        if len(data) != ATTACHMENT_SIZE:
            raise ValueError(f"attachment is {len(data)} bytes, expected {ATTACHMENT_SIZE}")
        seq, ts, n, gid = _ATT.unpack(data)
        if n != GID_SIZE:
            raise ValueError(f"attachment GID length byte is {n}, expected {GID_SIZE}")
        return cls(seq, ts, gid)


def dds_type_name(ros_type: str) -> str:
    """``geometry_msgs/msg/PoseStamped`` -> ``geometry_msgs::msg::dds_::PoseStamped_``."""
    pkg, kind, name = ros_type.split("/")
    return f"{pkg}::{kind}::dds_::{name}_"


def data_key(domain: int, name: str, ros_type: str, type_hash: str) -> str:
    """The key expression samples (or service queries) of ``name`` travel on."""
    return f"{domain}/{name.strip('/')}/{dds_type_name(ros_type)}/{type_hash}"


def mangle(part: str) -> str:
    """A token part: ``/`` becomes ``%`` and an empty part is ``%``."""
    return part.replace("/", "%") or "%"


def node_token(domain: int, zid: str, node_id: int, namespace: str, name: str, enclave: str = "/") -> str:
    return "/".join([ADMIN_SPACE, str(domain), zid, str(node_id), str(node_id), "NN",
                     mangle(enclave), mangle(namespace), mangle(name)])


def entity_token(domain: int, zid: str, node_id: int, entity_id: int, kind: str, namespace: str, name: str,
                 topic: str, ros_type: str, type_hash: str, qos: QoS, enclave: str = "/") -> str:
    """The token of a publisher (MP), subscription (MS), service (SS) or client (SC)."""
    if kind not in KINDS[1:]:
        raise ValueError(f"entity kind must be one of {KINDS[1:]}, got {kind!r}")
    return "/".join([ADMIN_SPACE, str(domain), zid, str(node_id), str(entity_id), kind,
                     mangle(enclave), mangle(namespace), mangle(name),
                     mangle(topic), dds_type_name(ros_type), type_hash, qos.token()])


def gid_of(token: str) -> bytes:
    """A GID unique to the entity of ``token`` (see the module docstring)."""
    return hashlib.blake2b(token.encode(), digest_size=GID_SIZE).digest()


_BAD = re.compile(r"[^A-Za-z0-9_]")


def ros_name(text: str) -> str:
    """A valid ROS 2 name token (letters, digits, ``_``; not starting with a digit)."""
    out = _BAD.sub("_", text) or "_"
    return f"_{out}" if out[0].isdigit() else out
