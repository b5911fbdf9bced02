"""--secure with --ros2: the router's ACL for the mission's ROS 2 namespace (executive/ros2/acl.py).

The router is the supervisor's in-process session with the generated config; robots,
operator and recorder are clients with their generated role configs (as in
tests/executive/test_security.py)."""

from __future__ import annotations

import contextlib

import pytest

from executive import bus as busmod
from executive.messages import Pose, encode
from executive.ros2 import Ros2Options, types, wire
from executive.ros2.bridge import AgentBridge, SupervisorBridge
from tests.executive.test_security import ABSENT, Bus, Collector, creds  # noqa: F401 - creds is a fixture

KS = busmod.KeySpace("Demo")
POSE = {r: wire.data_key(0, f"/bcov/demo/{r}/pose", types.MSG["pose"], types.type_hash(types.MSG["pose"])) for r in ("r1", "r2")}
TRIGGER = "std_srvs/srv/Trigger"


@pytest.fixture(scope="module")
def ros(creds):  # noqa: F811
    b = Bus(creds)
    with contextlib.ExitStack() as stack:
        stack.callback(b.close)
        stack.enter_context(SupervisorBridge(b.router, KS, Ros2Options(0), command_timeout=2.0))
        r1 = b.client("r1")
        stack.enter_context(AgentBridge(r1, KS, "r1", Ros2Options(0)))
        b.r1_pose = stack.enter_context(r1.declare_publisher(KS.pose("r1")))
        yield b


def _put_pose(pub) -> None:
    pub.put(encode(Pose(robot="r1", x=1.0, y=2.0, heading=0.0, plan_seq=1, state="driving", remaining=1.0)))


def _call(session, name: str) -> list:
    srv = types.service(TRIGGER)
    key = wire.data_key(0, name, TRIGGER, srv.hash)
    req = types.serialize(types.message(f"{TRIGGER}_Request", structure_needs_at_least_one_member=0), srv.request)
    att = wire.Attachment(1, 0, wire.gid_of(name)).encode()
    return [r.ok for r in session.get(key, payload=req, attachment=att, timeout=3.0) if r.ok is not None]


def test_operator_and_recorder_see_the_robots_ros2_topics(ros):
    for role in ("operator", "recorder"):
        seen = Collector()
        sub = ros.client(role).declare_subscriber("0/bcov/demo/**", seen)
        seen.until(lambda: _put_pose(ros.r1_pose), POSE["r1"])
        sub.undeclare()


def test_only_the_operator_calls_the_services(ros):
    replies = _call(ros.client("operator"), "/bcov/demo/pause")
    assert len(replies) == 1 and wire.Attachment.decode(replies[0].attachment.to_bytes()).seq == 1
    # The Bus's command queryable answers raw bytes, not a Reply: the service says so.
    resp = types.deserialize(replies[0].payload.to_bytes(), f"{TRIGGER}_Response")
    assert resp.success is False and "no reply" in resp.message
    for role in ("r1", "r2", "recorder"):
        assert _call(ros.client(role), "/bcov/demo/pause") == [], role


def test_a_robot_cannot_publish_or_declare_as_another_robot(ros):
    r2 = ros.client("r2")
    seen = Collector()
    ros.client("operator").declare_subscriber("0/bcov/demo/**", seen)
    seen.until(lambda: _put_pose(ros.r1_pose), POSE["r1"])  # positive control
    r2.put(POSE["r1"], b"spoofed")
    r2.put(POSE["r2"], b"own")
    r2.put("0/tf/tf2_msgs::msg::dds_::TFMessage_/x", b"tf")
    got = [k for k, _, p in seen.drain(ABSENT) if p in (b"spoofed", b"own")]
    assert got == [POSE["r2"]]
    tok = r2.liveliness().declare_token("@ros2_lv/0/zid/0/0/NN/%/%bcov%demo/r1")
    mine = r2.liveliness().declare_token("@ros2_lv/0/zid/0/0/NN/%/%bcov%demo/r2")
    operator = ros.client("operator")
    names = {str(r.ok.key_expr).split("/")[8] for r in operator.liveliness().get("@ros2_lv/0/**", timeout=2.0)
             if r.ok and "/NN/" in str(r.ok.key_expr) and "/zid/" in str(r.ok.key_expr)}
    assert names == {"r2"}
    tok.undeclare()
    mine.undeclare()


def test_graph_tokens_reach_the_operator(ros):
    toks = [str(r.ok.key_expr) for r in ros.client("operator").liveliness().get("@ros2_lv/0/**", timeout=2.0) if r.ok]
    nodes = {t.split("/")[8] for t in toks if "/NN/" in t}
    assert {"r1", "supervisor"} <= nodes, toks
