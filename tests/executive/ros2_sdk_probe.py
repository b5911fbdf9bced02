"""Subscribe to ROS 2 topics with zenoh-ros2-sdk (an independent rmw_zenoh implementation)
and print one JSON line per decoded message.  Run as a subprocess: the SDK holds a
process-wide session.  Message definitions are given inline (written to a local
registry directory), so the SDK never fetches them from the network; the SDK computes
the RIHS01 hashes itself from these definitions.

usage: python ros2_sdk_probe.py HOST PORT DOMAIN SECONDS TOPIC=TYPE...
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import threading
import time
from pathlib import Path

DEFINITIONS = {
    "builtin_interfaces/msg/Time": "int32 sec\nuint32 nanosec\n",
    "std_msgs/msg/Header": "builtin_interfaces/Time stamp\nstring frame_id\n",
    "geometry_msgs/msg/Point": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/msg/Quaternion": "float64 x\nfloat64 y\nfloat64 z\nfloat64 w\n",
    "geometry_msgs/msg/Pose": "Point position\nQuaternion orientation\n",
    "geometry_msgs/msg/PoseStamped": "std_msgs/Header header\nPose pose\n",
    "nav_msgs/msg/Path": "std_msgs/Header header\ngeometry_msgs/PoseStamped[] poses\n",
}
ORDER = list(DEFINITIONS)  # dependencies first


def main(argv: list[str]) -> int:
    host, port, domain, seconds = argv[0], int(argv[1]), int(argv[2]), float(argv[3])
    topics = [a.split("=", 1) for a in argv[4:]]
    root = Path(tempfile.mkdtemp(prefix="sdk-msgs-"))
    for name, text in DEFINITIONS.items():
        pkg, kind, short = name.split("/")
        (root / pkg / kind).mkdir(parents=True, exist_ok=True)
        (root / pkg / kind / f"{short}.msg").write_text(text)
    conf = root / "session.json5"
    conf.write_text(json.dumps({"mode": "client", "connect": {"endpoints": [f"tcp/{host}:{port}"]},
                                "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}}}))
    os.environ["ZENOH_SESSION_CONFIG_URI"] = str(conf)

    from zenoh_ros2_sdk import ROS2Subscriber, ZenohSession
    from zenoh_ros2_sdk.message_registry import get_registry

    get_registry(str(root))  # the global registry reads our inline definitions, never git
    mgr = ZenohSession.get_instance(host, port)
    for name in ORDER:
        mgr.register_message_type(DEFINITIONS[name], name)

    lock = threading.Lock()  # callbacks run on several zenoh threads: one whole line each

    def printer(topic: str, typ: str):
        def cb(msg) -> None:
            out = {"topic": topic, "type": typ, "frame": msg.header.frame_id}
            if typ.endswith("PoseStamped"):
                out.update(x=msg.pose.position.x, y=msg.pose.position.y)
            else:
                out.update(poses=len(msg.poses))
            with lock:
                print(json.dumps(out), flush=True)
        return cb

    subs = [ROS2Subscriber(topic=t, msg_type=typ, callback=printer(t, typ), msg_definition=DEFINITIONS[typ],
                           domain_id=domain, router_ip=host, router_port=port) for t, typ in topics]
    print(json.dumps({"ready": [s.keyexpr for s in subs]}), flush=True)
    time.sleep(seconds)
    for s in subs:
        s.close()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
