"""The mission as ROS 2 topics and services: what each process shows (see README "ROS 2").

Each bridge listens, on the process's own mission session, to what the process
already publishes on the mission bus (``bcov/<mission>/...``) and republishes it in
the rmw_zenoh format: the hook in the process is only "open the bridge when
``--ros2``" (in its ExitStack), and without ``--ros2`` nothing at all changes.

Layout (``<m>`` = the mission slug as a ROS name, ``<r>`` = robot id):

==================================  ==============================  =================================
name                                type                            QoS
==================================  ==============================  =================================
``/bcov/<m>/<r>/pose``              geometry_msgs/msg/PoseStamped   reliable, volatile, keep last 10
``/bcov/<m>/<r>/path``              nav_msgs/msg/Path               reliable, transient local, last 1
``/tf``  (map -> ``<m>/<r>``)       tf2_msgs/msg/TFMessage          reliable, volatile, keep last 100
``/bcov/<m>/events``                bcov_msgs/msg/MissionEvent      reliable, volatile, keep last 100
``/bcov/<m>/status``                bcov_msgs/msg/MissionStatus     reliable, transient local, last 1
``/bcov/<m>/{pause,resume,          std_srvs/srv/Trigger            services (queryables)
replan,abort}``
``/bcov/<m>/ignore``                bcov_msgs/srv/Ignore
``/bcov/<m>/remove_robot``          bcov_msgs/srv/RemoveRobot
==================================  ==============================  =================================

Nodes: ``/bcov/<m>/<r>`` (each agent), ``/bcov/<m>/supervisor``.
"""

from __future__ import annotations

import contextlib
import math
from typing import Any, Callable

import zenoh

from executive import bus as busmod
from executive.messages import Abort, Ignore, Pause, Replan, Reply, Resume, RobotRemove, decode, encode
from executive.ros2 import Ros2Options, types, wire
from executive.ros2.node import Node

__all__ = ["FRAME", "QOS", "namespace", "child_frame", "open_ros_session", "AgentBridge", "SupervisorBridge"]

FRAME = "map"
QOS = {
    "pose": wire.QoS(depth=10),
    "path": wire.QoS(durability=wire.TRANSIENT_LOCAL, depth=1),
    "tf": wire.QoS(depth=100),
    "events": wire.QoS(depth=100),
    "status": wire.QoS(durability=wire.TRANSIENT_LOCAL, depth=1),
}
TRIGGERS: dict[str, type] = {"pause": Pause, "resume": Resume, "replan": Replan, "abort": Abort}


def namespace(ks: busmod.KeySpace) -> str:
    return f"/bcov/{wire.ros_name(ks.mission)}"


def child_frame(ks: busmod.KeySpace, robot: str) -> str:
    return f"{wire.ros_name(ks.mission)}/{wire.ros_name(robot)}"


def open_ros_session(stack: contextlib.ExitStack, opts: Ros2Options, mission_session: zenoh.Session) -> zenoh.Session:
    """The session ROS 2 entities live on: the mission's, or a client of the site's rmw_zenohd."""
    if opts.connect is None:
        return mission_session
    return stack.enter_context(zenoh.open(busmod.client_config([opts.connect])))


def _time(stamp: float) -> Any:
    sec = math.floor(stamp)
    return types.message("builtin_interfaces/msg/Time", sec=int(sec), nanosec=min(int((stamp - sec) * 1e9), 999_999_999))


def _header(stamp: float, frame: str = FRAME) -> Any:
    return types.message("std_msgs/msg/Header", stamp=_time(stamp), frame_id=frame)


def _quat(yaw: float) -> Any:
    return types.message("geometry_msgs/msg/Quaternion", x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))


def _pose(x: float, y: float, yaw: float) -> Any:
    return types.message("geometry_msgs/msg/Pose", position=types.message("geometry_msgs/msg/Point", x=x, y=y, z=0.0),
                         orientation=_quat(yaw))


def pose_stamped(x: float, y: float, yaw: float, stamp: float) -> Any:
    return types.message(types.MSG["pose"], header=_header(stamp), pose=_pose(x, y, yaw))


def path(waypoints: list[tuple[float, float]], stamp: float) -> Any:
    """nav_msgs/Path of the tour's waypoints, each pose facing the next waypoint."""
    poses = []
    yaw = 0.0
    for i, (x, y) in enumerate(waypoints):
        if i + 1 < len(waypoints):
            nx, ny = waypoints[i + 1]
            if (nx, ny) != (x, y):
                yaw = math.atan2(ny - y, nx - x)
        poses.append(types.message(types.MSG["pose"], header=_header(stamp), pose=_pose(x, y, yaw)))
    return types.message(types.MSG["path"], header=_header(stamp), poses=poses)


def tf(child: str, x: float, y: float, yaw: float, stamp: float) -> Any:
    t = types.message("geometry_msgs/msg/Transform",
                      translation=types.message("geometry_msgs/msg/Vector3", x=x, y=y, z=0.0), rotation=_quat(yaw))
    ts = types.message("geometry_msgs/msg/TransformStamped", header=_header(stamp), child_frame_id=child, transform=t)
    return types.message(types.MSG["tf"], transforms=[ts])


class _Bridge:
    def __init__(self, mission_session: zenoh.Session, ks: busmod.KeySpace, opts: Ros2Options, node_name: str) -> None:
        self.ks = ks
        self.opts = opts
        self.stack = contextlib.ExitStack()
        self.dropped = 0
        """Mission-bus samples that did not decode (not republished)."""
        self._mission = mission_session
        try:
            ros = open_ros_session(self.stack, opts, mission_session)
            self.node = self.stack.enter_context(Node(ros, opts.domain, namespace(ks), node_name))
        except BaseException:
            self.stack.close()
            raise

    def _listen(self, key: str, channel: str, fn: Callable[[Any], None]) -> None:
        def cb(sample: Any) -> None:
            msg, _ = decode(channel, sample.payload.to_bytes())
            if msg is None:
                self.dropped += 1
                return
            fn(msg)

        self.stack.enter_context(self._mission.declare_subscriber(key, cb))

    def close(self) -> None:
        self.stack.close()

    undeclare = close
    """So a process can keep the bridge with its other declarations."""

    def __enter__(self):
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


class AgentBridge(_Bridge):
    """Robot ``robot``: its pose, its current tour and its tf, from its own pose/tour samples."""

    def __init__(self, mission_session: zenoh.Session, ks: busmod.KeySpace, robot: str, opts: Ros2Options) -> None:
        super().__init__(mission_session, ks, opts, wire.ros_name(robot))
        try:
            r = wire.ros_name(robot)
            self.frame = child_frame(ks, robot)
            self.pose = self.node.publisher(f"{r}/pose", types.MSG["pose"], QOS["pose"])
            self.path = self.node.publisher(f"{r}/path", types.MSG["path"], QOS["path"])
            self.tf = self.node.publisher("/tf", types.MSG["tf"], QOS["tf"])
            self._listen(ks.pose(robot), "pose", self.on_pose)
            self._listen(ks.tour(robot), "tour", self.on_tour)
        except BaseException:
            self.close()
            raise

    def on_pose(self, msg: Any) -> None:
        self.pose.publish(pose_stamped(msg.x, msg.y, msg.heading, msg.stamp))
        self.tf.publish(tf(self.frame, msg.x, msg.y, msg.heading, msg.stamp))

    def on_tour(self, msg: Any) -> None:
        self.path.publish(path([tuple(p) for p in msg.waypoints], msg.stamp))


class SupervisorBridge(_Bridge):
    """The supervisor: events and status as bcov_msgs, operator commands as services."""

    def __init__(self, mission_session: zenoh.Session, ks: busmod.KeySpace, opts: Ros2Options,
                 command_timeout: float = 10.0) -> None:
        super().__init__(mission_session, ks, opts, "supervisor")
        self.command_timeout = command_timeout
        try:
            self.events = self.node.publisher("events", types.MSG["event"], QOS["events"])
            self.status = self.node.publisher("status", types.MSG["status"], QOS["status"])
            for name, cmd in TRIGGERS.items():
                self.node.service(name, types.SRV["trigger"], self._trigger(cmd))
            self.node.service("ignore", types.SRV["ignore"], lambda req: self._answer(types.SRV["ignore"], Ignore(ids=list(req.object_ids))))
            self.node.service("remove_robot", types.SRV["remove_robot"],
                              lambda req: self._answer(types.SRV["remove_robot"], RobotRemove(robot=req.robot)))
            self._listen(ks.events, "events", self.on_event)
            self._listen(ks.status, "status", self.on_status)
        except BaseException:
            self.close()
            raise

    def on_event(self, ev: Any) -> None:
        self.events.publish(types.message(types.MSG["event"], stamp=_time(ev.stamp), kind=ev.kind, robot=ev.robot,
                                          detail=ev.detail, plan_seq=ev.plan_seq, robots=list(ev.robots)))

    def on_status(self, st: Any) -> None:
        robots = [types.message("bcov_msgs/msg/RobotStatus", robot=r.robot, state=r.state, alive=r.alive,
                                plan_seq=r.plan_seq, edge=r.edge, remaining=r.remaining, assigned=r.assigned,
                                done=r.done, x=r.x, y=r.y) for r in st.robots]
        self.status.publish(types.message(
            types.MSG["status"], stamp=_time(st.stamp), mission=st.mission, phase=st.phase, plan_seq=st.plan_seq,
            required=st.required, inspected=st.inspected, coverage=st.coverage, robots=robots,
            uninspected_objects=list(st.uninspected_objects), ignored=list(st.ignored), elapsed=st.elapsed,
            message=st.message))

    def command(self, cmd: Any) -> Reply:
        """The CLI's command path: a query on ``bcov/<m>/supervisor/command``, the supervisor's Reply."""
        for payload in busmod.query(self._mission, self.ks.command, encode(cmd), timeout=self.command_timeout):
            reply, _ = decode("reply", payload)
            if reply is not None:
                return reply
        return Reply(ok=False, command=type(cmd).__name__, message=f"no reply on {self.ks.command}")

    def _trigger(self, cmd: type) -> Callable[[Any], Any]:
        return lambda _req: self._answer(types.SRV["trigger"], cmd())

    def _answer(self, srv: str, cmd: Any) -> Any:
        reply = self.command(cmd)
        return types.message(f"{srv}_Response", success=bool(reply.ok), message=reply.message)
