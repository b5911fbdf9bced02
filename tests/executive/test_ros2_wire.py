"""The rmw_zenoh wire rules and the ROS 2 types (issue 14), against published values."""

from __future__ import annotations

import pytest
import zenoh.ext

from executive.ros2 import types, wire
from executive.ros2.record import parse_data_key, ros2_log_path

# RIHS01 hashes shipped in the type description files of ROS 2 Jazzy/Kilted (rosidl).
KNOWN = {
    "geometry_msgs/msg/PoseStamped": "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8",
    "nav_msgs/msg/Path": "RIHS01_1957a5bb3cee5da65c4e52e52b65a93df227efce4c20f8458b36e73066ca334b",
    "tf2_msgs/msg/TFMessage": "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087",
    "std_srvs/srv/Trigger": "RIHS01_eeff2cd6fa5ad9d27cdf4dec64818317839b62f212a91e6b5304b634b2062c5f",
    "std_srvs/srv/Trigger_Request": "RIHS01_d010825374ce8918e72bfd826c82603e60f45419e932ea976f807b74a863a199",
    "std_srvs/srv/Trigger_Event": "RIHS01_ec4a1d26b0575e61906890342aba9523a2360e9845857c5590fa6e23bc39e1c2",
}


@pytest.mark.parametrize("name", sorted(KNOWN))
def test_type_hashes_match_rosidl(name):
    assert types.type_hash(name) == KNOWN[name]


def test_bcov_msgs_hash_and_round_trip():
    for t in (types.MSG["event"], types.MSG["status"], types.SRV["ignore"], types.SRV["remove_robot"]):
        assert types.type_hash(t).startswith("RIHS01_") and len(types.type_hash(t)) == 7 + 64
    msg = types.message(types.MSG["event"], stamp=types.message("builtin_interfaces/msg/Time", sec=1, nanosec=2),
                        kind="lost", robot="r2", detail="heartbeat", plan_seq=3, robots=["r2"])
    data = types.serialize(msg, types.MSG["event"])
    assert data[:4] == wire.CDR_LE_HEADER
    back = types.deserialize(data, types.MSG["event"])
    assert (back.kind, back.robot, back.plan_seq, back.robots) == ("lost", "r2", 3, ["r2"])
    # the ros2msg definition carries every dependency
    assert "MSG: bcov_msgs/RobotStatus" in types.msgdef(types.MSG["status"])
    assert "MSG: builtin_interfaces/Time" in types.msgdef(types.MSG["status"])


def test_attachment_is_zenoh_ext_serialization_of_seq_ts_gid():
    gid = bytes(range(16))
    att = wire.Attachment(7, 1_700_000_000_123_456_789, gid).encode()
    assert len(att) == wire.ATTACHMENT_SIZE == 33
    ref = zenoh.ext.z_serialize((zenoh.ext.Int64(7), zenoh.ext.Int64(1_700_000_000_123_456_789), gid)).to_bytes()
    assert att == ref  # what rmw_zenoh's AttachmentData::serialize_to_zbytes writes
    assert att[16] == 16
    assert wire.Attachment.decode(att) == wire.Attachment(7, 1_700_000_000_123_456_789, gid)
    with pytest.raises(ValueError, match="expected 33"):
        wire.Attachment.decode(att[:-1])
    with pytest.raises(ValueError, match="GID length byte"):
        wire.Attachment.decode(att[:16] + b"\x18" + att[17:])


def test_keys_tokens_and_qos():
    h = KNOWN["geometry_msgs/msg/PoseStamped"]
    assert wire.data_key(0, "/r1/pose", "geometry_msgs/msg/PoseStamped", h) == \
        f"0/r1/pose/geometry_msgs::msg::dds_::PoseStamped_/{h}"
    assert wire.QoS().token() == "::,10:,:,:,,"  # reliable, volatile, keep last 10
    assert wire.QoS(durability=wire.TRANSIENT_LOCAL, depth=1).token() == ":1:,1:,:,:,,"
    assert wire.QoS(reliability=wire.BEST_EFFORT, depth=42).token() == "2::,:,:,:,,"  # 42 is rmw_zenoh's default depth
    assert wire.node_token(3, "abc", 0, "/bcov/m", "r1") == "@ros2_lv/3/abc/0/0/NN/%/%bcov%m/r1"
    tok = wire.entity_token(3, "abc", 0, 4, "MP", "/", "sup", "/bcov/m/status", "geometry_msgs/msg/PoseStamped", h,
                            wire.QoS())
    assert tok == f"@ros2_lv/3/abc/0/4/MP/%/%/sup/%bcov%m%status/geometry_msgs::msg::dds_::PoseStamped_/{h}/::,10:,:,:,,"
    assert "//" not in tok and len(tok.split("/")) == 13
    with pytest.raises(ValueError, match="entity kind"):
        wire.entity_token(0, "z", 0, 1, "NN", "/", "n", "/t", "std_srvs/srv/Trigger", "RIHS01_x", wire.QoS())
    assert wire.ros_name("tank-farm 2") == "tank_farm_2" and wire.ros_name("3d") == "_3d"
    assert len({wire.gid_of("a"), wire.gid_of("b")}) == 2 and len(wire.gid_of("a")) == 16


def test_recorder_key_parsing():
    h = KNOWN["nav_msgs/msg/Path"]
    assert parse_data_key(f"7/bcov/m/r1/path/nav_msgs::msg::dds_::Path_/{h}") == (7, "/bcov/m/r1/path", "nav_msgs/msg/Path", h)
    assert parse_data_key("bcov/m/robot/r1/pose") is None
    assert parse_data_key(f"0/x/std_srvs::srv::dds_::Trigger_/{h}") is None  # services are not recorded
    assert ros2_log_path("/tmp/run.mcap").name == "run.ros2.mcap"


def test_ros2_flags_are_checked_before_anything_starts(monkeypatch):
    from typer.testing import CliRunner

    from executive.cli import app

    runner = CliRunner()
    res = runner.invoke(app, ["agent", "r1", "--ros-domain", "3"])
    assert res.exit_code == 2 and "--ros-domain and --ros2-connect need --ros2" in res.output
    res = runner.invoke(app, ["agent", "r1", "--ros2", "--ros-domain", "300"])
    assert res.exit_code == 2 and "--ros-domain must be 0..232 (got 300)" in res.output
    monkeypatch.setenv("ROS_DOMAIN_ID", "7")
    from executive.ros2.cli import child_args, options

    assert options(True, None, None).domain == 7
    assert child_args(options(True, None, "tcp/10.0.0.2:7447")) == ["--ros2", "--ros-domain", "7", "--ros2-connect", "tcp/10.0.0.2:7447"]
    assert options(False, None, None) is None and child_args(None) == []


def test_bcov_msgs_hashes_agree_with_zenoh_ros2_sdk():
    """The SDK computes RIHS01 on its own (no rosbags): our custom types hash the same."""
    from zenoh_ros2_sdk.utils import compute_service_type_hash, get_type_hash

    from executive.ros2.types import BCOV_MSGS_DIR

    text = {f.stem: f.read_text() for f in (BCOV_MSGS_DIR / "msg").glob("*.msg")}
    time_def = {"builtin_interfaces/msg/Time": "int32 sec\nuint32 nanosec\n"}
    assert get_type_hash("bcov_msgs/msg/MissionEvent", text["MissionEvent"], time_def) == types.type_hash(types.MSG["event"])
    deps = {**time_def, "bcov_msgs/msg/RobotStatus": text["RobotStatus"]}
    assert get_type_hash("bcov_msgs/msg/MissionStatus", text["MissionStatus"], deps) == types.type_hash(types.MSG["status"])
    for srv in (types.SRV["ignore"], types.SRV["remove_robot"]):
        req, _, resp = (BCOV_MSGS_DIR / "srv" / f"{srv.rsplit('/', 1)[1]}.srv").read_text().partition("\n---\n")
        assert compute_service_type_hash(srv, req, resp) == types.type_hash(srv), srv


def test_ros2_log_writes_wire_bytes_and_drops_what_is_not_rmw_zenoh(tmp_path):
    from rosbags.highlevel import AnyReader

    from executive.ros2.record import Ros2Log

    h = KNOWN["geometry_msgs/msg/PoseStamped"]
    key = f"0/bcov/m/r1/pose/geometry_msgs::msg::dds_::PoseStamped_/{h}"
    stamp = types.message("builtin_interfaces/msg/Time", sec=5, nanosec=6)
    pose = types.message("geometry_msgs/msg/Pose", position=types.message("geometry_msgs/msg/Point", x=1.0, y=2.0, z=0.0),
                         orientation=types.message("geometry_msgs/msg/Quaternion", x=0.0, y=0.0, z=0.0, w=1.0))
    data = types.serialize(types.message(types.MSG["pose"], header=types.message("std_msgs/msg/Header", stamp=stamp,
                                         frame_id="map"), pose=pose), types.MSG["pose"])
    att = wire.Attachment(1, 123, bytes(16)).encode()
    path = tmp_path / "x.ros2.mcap"
    with Ros2Log(path, "test") as log:
        assert log.write(key, data, att, 1000)
        assert not log.write(key, data, None, 1001)  # no attachment: rmw_zenoh drops it too
        assert not log.write(key.replace(h, "RIHS01_" + "0" * 64), data, att, 1002)  # wrong type hash
        assert not log.write(key, data[4:], att, 1003)  # no CDR header
        assert not log.write("0/bcov/m/r1/odd/pkg::msg::dds_::Unknown_/" + h, data, att, 1004)  # not our type
        assert (log.written, log.dropped) == (1, 4)
    with AnyReader([path]) as reader:
        got = [(c.topic, t, raw) for c, t, raw in reader.messages()]
    assert [(tp, t) for tp, t, _ in got] == [("/bcov/m/r1/pose", 1000)]
    assert bytes(got[0][2]) == data
