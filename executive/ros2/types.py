"""ROS 2 message types: CDR serialization, RIHS01 type hashes and message definitions (rosbags).

The standard types (geometry_msgs, nav_msgs, tf2_msgs, std_srvs) come from rosbags'
Jazzy type store; ``bcov_msgs`` is read from the ``.msg``/``.srv`` files next to this
module.  rosbags hashes messages by REP-2011 (RIHS01); a service's hash is the hash
of the service description rosidl synthesizes (``request_message``,
``response_message``, ``event_message`` of ``<Srv>_Event``, which holds
``service_msgs/msg/ServiceEventInfo info`` and the request and response as
``[<=1]`` sequences).  rosidl parses ``.msg`` ``char`` as ``uint8``, so
ServiceEventInfo's ``client_gid`` is re-declared ``uint8[16]`` (rosbags keeps
``char``); with that, std_srvs/srv/Trigger hashes to rosidl's value (tests).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

from rosbags.typesys import Stores, get_types_from_msg, get_typestore

__all__ = ["BCOV_MSGS_DIR", "MSG", "SRV", "Service", "typestore", "type_hash", "service", "serialize",
           "deserialize", "msgdef"]

BCOV_MSGS_DIR = Path(__file__).with_name("bcov_msgs")

# The message types the mission publishes (ROS 2 name -> short name used in code).
MSG = {
    "pose": "geometry_msgs/msg/PoseStamped",
    "path": "nav_msgs/msg/Path",
    "tf": "tf2_msgs/msg/TFMessage",
    "event": "bcov_msgs/msg/MissionEvent",
    "status": "bcov_msgs/msg/MissionStatus",
}
SRV = {
    "trigger": "std_srvs/srv/Trigger",
    "ignore": "bcov_msgs/srv/Ignore",
    "remove_robot": "bcov_msgs/srv/RemoveRobot",
}
_STD_SRVS = {"std_srvs/srv/Trigger": ("", "bool success\nstring message")}
_EVENT_INFO = "uint8 event_type\nbuiltin_interfaces/Time stamp\nuint8[16] client_gid\nint64 sequence_number"


@dataclass(frozen=True)
class Service:
    name: str
    request: str
    response: str
    hash: str


def _srv_types(srv: str, request: str, response: str) -> dict:
    short = srv.rsplit("/", 1)[1]
    out: dict = {}
    out.update(get_types_from_msg(request, f"{srv}_Request"))
    out.update(get_types_from_msg(response, f"{srv}_Response"))
    out.update(get_types_from_msg(
        f"service_msgs/msg/ServiceEventInfo info\n{short}_Request[<=1] request\n{short}_Response[<=1] response",
        f"{srv}_Event"))
    out.update(get_types_from_msg(
        f"{short}_Request request_message\n{short}_Response response_message\n{short}_Event event_message", srv))
    # rosbags files every type under <pkg>/msg/; services live under <pkg>/srv/.
    return {_srv_name(k): _srv_name(v) for k, v in out.items()}


def _srv_name(obj: Any) -> Any:
    if isinstance(obj, str):
        return obj.replace("/srv/msg/", "/srv/")
    if isinstance(obj, (list, tuple)):
        return type(obj)(_srv_name(x) for x in obj)
    return obj


def _srv_files() -> dict[str, tuple[str, str]]:
    out = dict(_STD_SRVS)
    for f in sorted((BCOV_MSGS_DIR / "srv").glob("*.srv")):
        req, _, resp = f.read_text(encoding="utf-8").partition("\n---\n")
        out[f"bcov_msgs/srv/{f.stem}"] = (req, resp)
    return out


@lru_cache(maxsize=1)
def typestore():
    """Jazzy's standard types, the corrected ServiceEventInfo, bcov_msgs and the services."""
    jazzy = get_typestore(Stores.ROS2_JAZZY)
    store = get_typestore(Stores.EMPTY)
    store.register({k: v for k, v in jazzy.fielddefs.items() if k != "service_msgs/msg/ServiceEventInfo"})
    types = dict(get_types_from_msg(_EVENT_INFO, "service_msgs/msg/ServiceEventInfo"))
    for f in sorted((BCOV_MSGS_DIR / "msg").glob("*.msg")):
        types.update(get_types_from_msg(f.read_text(encoding="utf-8"), f"bcov_msgs/msg/{f.stem}"))
    for srv, (req, resp) in _srv_files().items():
        types.update(_srv_types(srv, req, resp))
    store.register(types)
    return store


@lru_cache(maxsize=None)
def type_hash(ros_type: str) -> str:
    """``RIHS01_<sha256>`` of a message or service type."""
    return typestore().hash_rihs01(ros_type)


def service(srv: str) -> Service:
    return Service(srv, f"{srv}_Request", f"{srv}_Response", type_hash(srv))


def message(ros_type: str, **fields: Any) -> Any:
    """An instance of ``ros_type`` (nested values already built)."""
    return typestore().types[ros_type](**fields)


def serialize(msg: Any, ros_type: str) -> bytes:
    """CDR little-endian, with the 4-byte encapsulation header: the bytes rmw_zenoh sends."""
    return bytes(typestore().serialize_cdr(msg, ros_type))


def deserialize(data: bytes, ros_type: str) -> Any:
    return typestore().deserialize_cdr(data, ros_type)


@lru_cache(maxsize=None)
def msgdef(ros_type: str) -> str:
    """The full ``ros2msg`` definition (dependencies after ``=====`` lines), as rosbag2 stores it."""
    text, _ = typestore().generate_msgdef(ros_type, ros_version=2)
    return text
