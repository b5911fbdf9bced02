"""The recorder's ROS 2 channels: an MCAP file in the ``ros2`` profile next to the log.

Schema encoding ``ros2msg`` with the full definition (dependencies after ``=====``
separators, as rosbag2 writes it), message encoding ``cdr`` with the exact wire bytes
(the 4-byte encapsulation header included), one channel per ROS topic.  Samples
whose type is not one the mission publishes, or whose key, hash or attachment is
not rmw_zenoh's, are dropped and counted.

Why a second file (``LOG.ros2.mcap``): rosbags (and rosbag2) open only files whose
header profile is ``ros2`` and whose every schema is a ROS one (``jsonschema`` is
rejected), while the mission log is JSON channels.  Mixed json+cdr channels in one
file with an empty profile pass validate_mcap.py and Foxglove, but no ROS tool
reads them; so the ROS 2 file is pure ``ros2`` profile and the log stays as it is.
Both pass ``validate_mcap.py --strict``; Foxglove opens them together.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from mcap.writer import CompressionType, Writer

from executive.ros2 import types, wire

__all__ = ["Ros2Log", "ros2_log_path", "subscribe_keys", "parse_data_key"]


def ros2_log_path(log: str | Path) -> Path:
    """``run.mcap`` -> ``run.ros2.mcap``."""
    p = Path(log)
    return p.with_name(f"{p.name[:-5] if p.name.endswith('.mcap') else p.name}.ros2.mcap")


def subscribe_keys(domain: int, namespace: str | None) -> list[str]:
    """The keys the recorder subscribes to: the mission's namespace (None: every mission's) and ``/tf``."""
    return [f"{domain}/{(namespace or '/bcov').strip('/')}/**", f"{domain}/tf/**"]


def parse_data_key(key: str) -> tuple[int, str, str, str] | None:
    """``(domain, topic, ros type, hash)`` of a data key; None when it is not one."""
    parts = key.split("/")
    if len(parts) < 4 or not parts[0].isdigit() or not parts[-1].startswith("RIHS01_"):
        return None
    dds = parts[-2].split("::")
    if len(dds) != 4 or dds[2] != "dds_" or not dds[3].endswith("_") or dds[1] != "msg":
        return None
    return int(parts[0]), "/" + "/".join(parts[1:-2]), f"{dds[0]}/msg/{dds[3][:-1]}", parts[-1]


class Ros2Log:
    """The ``ros2``-profile MCAP file: ``ros2msg`` schemas, ``cdr`` channels, the wire bytes."""

    KNOWN = frozenset(types.MSG.values())

    def __init__(self, path: str | Path, library: str) -> None:
        self.path = Path(path)
        self._file = open(self.path, "wb")
        self._writer = Writer(self._file, compression=CompressionType.NONE)
        self._writer.start(profile="ros2", library=library)
        self._schemas: dict[str, int] = {}
        self._last: dict[int, int] = {}
        self.channels: dict[str, int] = {}
        self.dropped = 0
        self.written = 0

    def write(self, key: str, payload: bytes, attachment: bytes | None, log_ns: int) -> bool:
        """Write one sample (False: dropped and counted)."""
        got = self.accept(key, payload, attachment)
        if got is None:
            return False
        cid, publish_ns = got
        log_ns = self._last[cid] = max(log_ns, self._last.get(cid, 0))
        self._writer.add_message(cid, log_time=log_ns, data=payload, publish_time=publish_ns)
        return True

    def flush(self) -> None:
        self._writer.flush()

    def close(self) -> None:
        if self._file.closed:
            return
        self._writer.add_metadata("recorder_summary", {"written": str(self.written), "dropped": str(self.dropped)})
        self._writer.finish()
        self._file.close()

    def __enter__(self) -> "Ros2Log":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def channel(self, topic: str, ros_type: str) -> int:
        cid = self.channels.get(topic)
        if cid is None:
            sid = self._schemas.get(ros_type)
            if sid is None:
                sid = self._schemas[ros_type] = self._writer.register_schema(
                    ros_type, "ros2msg", types.msgdef(ros_type).encode())
            cid = self.channels[topic] = self._writer.register_channel(topic, "cdr", sid)
        return cid

    def accept(self, key: str, payload: bytes, attachment: bytes | None) -> tuple[int, int] | None:
        """``(channel id, source timestamp ns)`` for a valid sample of a known type, else None (counted)."""
        parsed = parse_data_key(key)
        try:
            att = wire.Attachment.decode(attachment or b"")
        except ValueError:
            att = None
        if parsed is None or att is None or parsed[2] not in self.KNOWN or parsed[3] != types.type_hash(parsed[2]) \
                or payload[:4] != wire.CDR_LE_HEADER:
            self.dropped += 1
            return None
        self.written += 1
        return self.channel(parsed[1], parsed[2]), att.timestamp_ns
