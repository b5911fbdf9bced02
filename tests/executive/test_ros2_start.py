"""`start --ros2` (issue 14): ROS 2 topics, graph, services and log in the rmw_zenoh format.

One real run of a shipped mission is checked four ways: zenoh-ros2-sdk (an independent
implementation, in a subprocess, definitions inline) decodes PoseStamped and Path per
robot; a hand-written subscriber checks every attachment, the sequence numbers and the
type hashes; a liveliness query lists the graph; a client written from the wire format
pauses and resumes the mission.  Then the ros2-profile log reads back with rosbags.
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from collections import defaultdict
from pathlib import Path

import zenoh
import zenoh.ext

from executive import bus
from executive.ros2 import types, wire
from tests.common import shared_path
from tests.executive.procs import MISSIONS, ROOT, Observer, cli, kill_all
from tests.executive.test_ros2_wire import KNOWN

PROBE = Path(__file__).with_name("ros2_sdk_probe.py")
NS = "/bcov/sparse"
ROBOTS = ("r1", "r2")


class Raw:
    """A hand-written rmw_zenoh subscriber: every sample of the mission's ROS 2 keys, as received."""

    def __init__(self, session: zenoh.Session, domain: int) -> None:
        self.cond = threading.Condition()
        self.samples: list[tuple[str, bytes, bytes | None]] = []
        self.subs = [session.declare_subscriber(f"{domain}/bcov/sparse/**", self._cb),
                     session.declare_subscriber(f"{domain}/tf/**", self._cb)]

    def _cb(self, s) -> None:
        with self.cond:
            self.samples.append((str(s.key_expr), s.payload.to_bytes(), s.attachment.to_bytes() if s.attachment else None))
            self.cond.notify_all()

    def of(self, topic: str) -> list[tuple[str, bytes, bytes | None]]:
        prefix = "0/" + topic.strip("/") + "/"
        with self.cond:
            return [x for x in self.samples if x[0].startswith(prefix)]

    def wait(self, pred, timeout: float, what: str):
        deadline = time.monotonic() + timeout
        with self.cond:
            while not (v := pred()):
                left = deadline - time.monotonic()
                assert left > 0, f"timed out after {timeout:.0f} s waiting for {what}"
                self.cond.wait(min(left, 0.2))
            return v


def _xy(sample) -> tuple[float, float]:
    p = types.deserialize(sample[1], types.MSG["pose"]).pose.position
    return (round(p.x, 9), round(p.y, 9))


def _call(session: zenoh.Session, name: str, srv: str, request, seq: int, gid: bytes):
    """A ROS 2 service call written from the wire format: get with ALL_COMPLETE, CDR request, attachment."""
    key = wire.data_key(0, name, srv, types.type_hash(srv))
    att = wire.Attachment(seq, time.time_ns(), gid).encode()
    replies = [r for r in session.get(key, payload=types.serialize(request, f"{srv}_Request"), attachment=att,
                                      target=zenoh.QueryTarget.ALL_COMPLETE, timeout=15.0) if r.ok is not None]
    assert len(replies) == 1, f"{name}: {len(replies)} replies"
    ok = replies[0].ok
    back = wire.Attachment.decode(ok.attachment.to_bytes())
    assert (back.seq, back.gid) == (seq, gid)  # the reply echoes the request's sequence number and client GID
    return types.deserialize(ok.payload.to_bytes(), f"{srv}_Response")


def test_start_ros2_topics_graph_services_and_log(tmp_path):
    port = bus.free_port()
    ep = f"tcp/127.0.0.1:{port}"
    log = tmp_path / "run.mcap"
    p = subprocess.Popen(cli("start", str(MISSIONS / "sparse.toml"), "--robots", "2", "--time-scale", "25", "--listen", ep,
                             "--log", str(log), "--plain", "--ros2", "--ros-domain", "0"),
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT, start_new_session=True)
    probe = None
    obs = None
    try:
        obs = Observer(ep, "sparse")
        raw = Raw(obs.session, 0)
        topics = [f"{NS}/{r}/{t}={types.MSG[t]}" for r in ROBOTS for t in ("pose", "path")]
        probe = subprocess.Popen([sys.executable, str(PROBE), "127.0.0.1", str(port), "0", "120", *topics],
                                 stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT, start_new_session=True)
        # --- topics flow (hand-written subscriber) ---
        raw.wait(lambda: all(len(raw.of(f"{NS}/{r}/pose")) >= 5 for r in ROBOTS) and all(raw.of(f"{NS}/{r}/path") for r in ROBOTS),
                 90, "5 PoseStamped and a Path per robot")
        # --- graph ---
        tokens = [str(r.ok.key_expr) for r in obs.session.liveliness().get("@ros2_lv/0/**", timeout=5.0) if r.ok]
        _check_graph(tokens)
        # --- transient local: a late joiner gets the current tour from the publisher's cache ---
        late: list = []
        got = threading.Event()
        key = raw.of(f"{NS}/r1/path")[0][0]
        adv = zenoh.ext.declare_advanced_subscriber(
            obs.session, key, lambda s: (late.append(s.payload.to_bytes()), got.set()),
            history=zenoh.ext.HistoryConfig(detect_late_publishers=True))
        assert got.wait(10), "no Path from the advanced publisher's cache"
        assert late[0] == raw.of(f"{NS}/r1/path")[-1][1] and len(types.deserialize(late[0], types.MSG["path"]).poses) > 1
        adv.undeclare()
        # --- services: pause, robots hold; resume, they move on ---
        gid = wire.gid_of("test-client")
        resp = _call(obs.session, f"{NS}/pause", types.SRV["trigger"], types.message("std_srvs/srv/Trigger_Request",
                     structure_needs_at_least_one_member=0), 1, gid)
        assert resp.success and "paused" in resp.message, resp
        obs.wait_for(lambda: obs.phase("paused"), 10, "phase paused")
        for r in ROBOTS:
            n0 = len(raw.of(f"{NS}/{r}/pose"))
            held = raw.wait(lambda r=r, n0=n0: len(raw.of(f"{NS}/{r}/pose")) >= n0 + 8 and raw.of(f"{NS}/{r}/pose")[n0 + 3:],
                            20, f"poses of {r} while paused")
            assert len({_xy(s) for s in held}) == 1, f"{r} moved while paused"
        held_at = {r: _xy(raw.of(f"{NS}/{r}/pose")[-1]) for r in ROBOTS}
        resp = _call(obs.session, f"{NS}/resume", types.SRV["trigger"], types.message("std_srvs/srv/Trigger_Request",
                     structure_needs_at_least_one_member=0), 2, gid)
        assert resp.success and resp.message == "resumed", resp
        for r in ROBOTS:
            raw.wait(lambda r=r: _xy(raw.of(f"{NS}/{r}/pose")[-1]) != held_at[r], 20, f"{r} moving after resume")
        # the bcov_msgs service: the CLI's reply for a robot not in the plan
        resp = _call(obs.session, f"{NS}/remove_robot", types.SRV["remove_robot"],
                     types.message("bcov_msgs/srv/RemoveRobot_Request", robot="r9"), 3, gid)
        assert not resp.success and "'r9' is not in the plan" in resp.message, resp
        out, _ = p.communicate(timeout=150)
        assert p.returncode == 0, out
        assert "coverage 100.0%" in out
        probe_out, _ = probe.communicate(timeout=10) if probe.poll() is not None else _stop(probe)
    finally:
        kill_all([x for x in (p, probe) if x is not None], interrupt=30)
        if obs is not None:
            obs.close()
    _check_sdk(probe_out)
    _check_wire(raw)
    _check_logs(log)


def _stop(proc: subprocess.Popen):
    proc.terminate()
    return proc.communicate(timeout=10)


def _check_sdk(out: str) -> None:
    seen: dict[str, int] = defaultdict(int)
    for line in out.splitlines():
        if line.startswith("{") and '"topic"' in line:
            d = json.loads(line)
            assert d["frame"] == "map"
            seen[d["topic"]] += 1
    for r in ROBOTS:
        assert seen[f"{NS}/{r}/pose"] >= 1 and seen[f"{NS}/{r}/path"] >= 1, (dict(seen), out[-2000:])


def _check_wire(raw: Raw) -> None:
    by_gid: dict[bytes, list[int]] = defaultdict(list)
    keys: dict[bytes, str] = {}
    for key, payload, att in raw.samples:
        assert att is not None and len(att) == 33, key
        a = wire.Attachment.decode(att)
        assert abs(a.timestamp_ns - time.time_ns()) < 600e9
        assert payload[:4] == wire.CDR_LE_HEADER, key
        by_gid[a.gid].append(a.seq)
        assert keys.setdefault(a.gid, key) == key, "one GID, one publisher key"
    for t in ("pose", "path"):
        for r in ROBOTS:
            key = f"0/bcov/sparse/{r}/{t}/{wire.dds_type_name(types.MSG[t])}/{KNOWN[types.MSG[t]]}"
            gids = [g for g, k in keys.items() if k == key]
            assert len(gids) == 1, (key, sorted(set(keys.values())))
            seqs = by_gid[gids[0]]
            assert seqs[0] == 1 and seqs == list(range(1, len(seqs) + 1)), (key, seqs[:5])
    tf_key = f"0/tf/tf2_msgs::msg::dds_::TFMessage_/{KNOWN['tf2_msgs/msg/TFMessage']}"
    assert sum(1 for k in keys.values() if k == tf_key) == len(ROBOTS)  # one tf publisher per agent
    frames = {types.deserialize(s[1], types.MSG["tf"]).transforms[0].child_frame_id for s in raw.samples if s[0] == tf_key}
    assert frames == {f"sparse/{r}" for r in ROBOTS}


def _check_graph(tokens: list[str]) -> None:
    parts = [t.split("/") for t in tokens]
    assert all(p[0] == "@ros2_lv" and p[1] == "0" and "" not in p for p in parts), tokens
    nodes = {(p[7], p[8]) for p in parts if p[5] == "NN"}
    assert {("%bcov%sparse", n) for n in (*ROBOTS, "supervisor")} <= nodes, nodes
    for p in parts:
        if p[5] == "NN":
            assert len(p) == 9 and p[3] == p[4] and p[6] == "%"
        else:
            assert len(p) == 13, p
    pubs = {(p[8], p[9]): (p[10], p[11], p[12]) for p in parts if p[5] == "MP"}
    h = KNOWN
    for r in ROBOTS:
        assert pubs[(r, f"%bcov%sparse%{r}%pose")] == ("geometry_msgs::msg::dds_::PoseStamped_", h[types.MSG["pose"]], "::,10:,:,:,,")
        assert pubs[(r, f"%bcov%sparse%{r}%path")] == ("nav_msgs::msg::dds_::Path_", h[types.MSG["path"]], ":1:,1:,:,:,,")
        assert pubs[(r, "%tf")] == ("tf2_msgs::msg::dds_::TFMessage_", h["tf2_msgs/msg/TFMessage"], "::,100:,:,:,,")
    assert pubs[("supervisor", "%bcov%sparse%status")][2] == ":1:,1:,:,:,,"
    assert pubs[("supervisor", "%bcov%sparse%events")][0] == "bcov_msgs::msg::dds_::MissionEvent_"
    services = {p[9]: (p[10], p[11]) for p in parts if p[5] == "SS"}
    for name in ("pause", "resume", "replan", "abort"):
        assert services[f"%bcov%sparse%{name}"] == ("std_srvs::srv::dds_::Trigger_", h["std_srvs/srv/Trigger"])
    assert services["%bcov%sparse%ignore"][0] == "bcov_msgs::srv::dds_::Ignore_"
    assert services["%bcov%sparse%remove_robot"][0] == "bcov_msgs::srv::dds_::RemoveRobot_"


def _check_logs(log: Path) -> None:
    from rosbags.highlevel import AnyReader

    ros_log = log.with_name("run.ros2.mcap")
    counts: dict[str, int] = defaultdict(int)
    with AnyReader([ros_log]) as reader:  # types come from the definitions stored in the file
        for conn, _, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.msgtype == types.MSG["pose"]:
                assert msg.header.frame_id == "map"
            counts[f"{conn.topic}:{conn.msgtype}"] += 1
    for r in ROBOTS:
        assert counts[f"{NS}/{r}/pose:{types.MSG['pose']}"] > 10 and counts[f"{NS}/{r}/path:{types.MSG['path']}"] >= 1, counts
    assert counts[f"/tf:{types.MSG['tf']}"] > 10 and counts[f"{NS}/status:{types.MSG['status']}"] >= 1, counts
    validator = shared_path("tools/validate_mcap.py")
    for f in (log, ros_log):
        res = subprocess.run([sys.executable, str(validator), str(f), "--strict"], capture_output=True, text=True, timeout=120)
        assert res.returncode == 0, res.stdout[-3000:]


def test_start_without_ros2_declares_nothing_ros(tmp_path):
    """Defaults unchanged: no @ros2_lv tokens, no key outside bcov/."""
    port = bus.free_port()
    ep = f"tcp/127.0.0.1:{port}"
    p = subprocess.Popen(cli("start", str(MISSIONS / "lone.toml"), "--robots", "1", "--time-scale", "50", "--listen", ep,
                             "--plain"),
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT, start_new_session=True)
    obs = None
    keys: set[str] = set()
    try:
        obs = Observer(ep, "lone")
        sub = obs.session.declare_subscriber("**", lambda s: keys.add(str(s.key_expr)))
        obs.wait_for(lambda: obs.poses, 60, "a pose")
        tokens = [str(r.ok.key_expr) for r in obs.session.liveliness().get("@ros2_lv/**", timeout=2.0) if r.ok]
        everything = [str(r.ok.key_expr) for r in obs.session.liveliness().get("**", timeout=2.0) if r.ok]
        out, _ = p.communicate(timeout=120)
        sub.undeclare()
    finally:
        kill_all([p], interrupt=30)
        if obs is not None:
            obs.close()
    assert p.returncode == 0, out
    assert tokens == [] and everything and all(k.startswith("bcov/") for k in everything), everything
    assert keys and all(k.startswith("bcov/") for k in keys), sorted(keys)
