"""The recorder on a real Zenoh router (tcp/127.0.0.1, free port): verbatim logging,
one channel per key, stamps, metadata, scene channels, strict Foxglove validation."""

from __future__ import annotations

import json
from collections import defaultdict

import msgspec
import pytest
import zenoh

from executive import bus
from executive import messages as m
from executive.log_tools import read_log
from executive.recorder import (
    EVENTS_TOPIC,
    LIVELINESS_TOPIC,
    MALFORMED_TOPIC,
    SCENE_PLAN,
    SCENE_ROBOTS,
    SCENE_SITE,
    RecorderConfig,
)
from tests.executive.recorder_support import (
    MISSION_TOML,
    graph_queryable,
    mission_traffic,
    publish,
    record_fixture,
    router,
    running_recorder,
    validate_strict,
    wait_until,
)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    path = tmp_path_factory.mktemp("rec") / "fixture.mcap"
    traffic = record_fixture(path)
    return path, traffic, read_log(str(path))


def test_log_passes_strict_foxglove_validation(recorded):
    path, _traffic, _log = recorded
    res = validate_strict(path)
    assert res.returncode == 0, res.stdout[-3000:]
    assert "OK: 0 error(s), 0 warning(s)" in res.stdout


def _valid(key: str, val) -> bool:
    tp = m.message_type(key)
    data = val if isinstance(val, bytes) else m.encode(val)
    try:
        msgspec.json.decode(data, type=tp)
    except (msgspec.DecodeError, ValueError):
        return False
    return True


def test_every_valid_sample_is_logged_verbatim_on_its_key_channel(recorded):
    _path, traffic, log = recorded
    sent: dict[str, list[bytes]] = defaultdict(list)
    bad = 0
    for key, val in traffic.puts():
        data = val if isinstance(val, bytes) else m.encode(val)
        if _valid(key, val):
            sent[key].append(data)
        else:
            bad += 1
    got: dict[str, list[bytes]] = defaultdict(list)
    for lm in log.messages:
        if lm.topic.startswith("bcov/") and not lm.topic.endswith("/graph"):
            got[lm.topic].append(lm.data)
    assert dict(got) == dict(sent)  # same keys, same bytes, same order
    assert bad == 2
    malformed = [json.loads(lm.data) for lm in log.messages if lm.topic == MALFORMED_TOPIC]
    assert sorted(x["key"] for x in malformed) == sorted(
        [k for k, v in traffic.puts() if not _valid(k, v)])
    for lm in log.messages:
        if lm.topic.startswith("bcov/"):
            assert log.channels[lm.topic] == "bcov." + (
                getattr(m.message_type(lm.topic), "__name__", "Command"))


def test_publish_time_is_the_sender_stamp_and_log_time_never_goes_back(recorded):
    _path, _traffic, log = recorded
    last: dict[str, int] = {}
    n = 0
    for lm in log.messages:
        if lm.topic.startswith("bcov/"):
            stamp = json.loads(lm.data)["stamp"]
            assert lm.publish_time == int(stamp * 1e9)
            n += 1
        assert lm.log_time >= last.get(lm.topic, 0)
        last[lm.topic] = lm.log_time
    assert n > 100


def test_metadata_records_mission_command_line_version_and_config(recorded):
    _path, _traffic, log = recorded
    md = log.metadata
    assert md["mission"]["text"] == MISSION_TOML and md["mission"]["name"] == "fixture"
    assert md["recorder"]["version"] and json.loads(md["recorder"]["command_line"])
    conf = json.loads(md["zenoh_config"]["config"])
    assert conf["mode"] == "client" and conf["scouting"]["multicast"]["enabled"] is False
    summary = md["recorder_summary"]
    assert int(summary["malformed"]) == 2


def test_scene_site_plan_and_events(recorded):
    _path, traffic, log = recorded
    sites = [json.loads(lm.data) for lm in log.messages if lm.topic == SCENE_SITE]
    assert sites, "no /scene/site"
    last = {e["id"]: e for e in sites[-1]["entities"]}
    assert len(last["edges/required"]["lines"]) == sum(e.required for e in traffic.graph.edges)
    assert {f"object/{o.id}" for o in traffic.mission.objects} <= set(last)
    # the plan: both tours under plan 1, r2's deleted when it was lost, r1 replaced by plan 2
    plan_msgs = [json.loads(lm.data) for lm in log.messages if lm.topic == SCENE_PLAN]
    state: dict[str, str] = {}
    history = []
    for upd in plan_msgs:
        for d in upd["deletions"]:
            state.pop(d["id"], None)
        for e in upd["entities"]:
            state[e["id"]] = next(kv["value"] for kv in e["metadata"] if kv["key"] == "plan_seq")
        history.append(dict(state))
    assert {"tour/r1": "1", "tour/r2": "1"} in history
    assert history[-1] == {"tour/r1": "2"}
    texts = [json.loads(lm.data)["message"] for lm in log.messages if lm.topic == EVENTS_TOPIC]
    assert any(t.startswith("lost r2") for t in texts)
    assert any(t.startswith("replanned") for t in texts)
    assert sum(t.startswith("command ") for t in texts) == 2
    live = [json.loads(lm.data) for lm in log.messages if lm.topic == LIVELINESS_TOPIC]
    assert {"key": "bcov/fixture/robot/r2/alive", "kind": "delete", "robot": "r2"} in live
    assert {"key": "bcov/fixture/robot/r2/alive", "kind": "put", "robot": "r2"} in live


def test_scene_robots_show_the_last_poses_with_short_trails(recorded):
    _path, traffic, log = recorded
    poses: dict[str, list[tuple[float, float]]] = defaultdict(list)
    for op, _k, v in traffic.ops:
        if op == "put" and isinstance(v, m.Pose):
            poses[v.robot].append((v.x, v.y))
    updates = [json.loads(lm.data) for lm in log.messages if lm.topic == SCENE_ROBOTS]
    assert updates and log.channels[SCENE_ROBOTS] == "foxglove.SceneUpdate"
    last = {e["id"]: e for e in updates[-1]["entities"]}
    assert set(last) == {f"robot/{r}" for r in poses}
    limit = RecorderConfig(output="unused").trail_points + 1
    assert any(e["lines"] for e in last.values()), "no trail drawn"
    for robot, seen in poses.items():
        ent = last[f"robot/{robot}"]
        (sphere,) = ent["spheres"]
        at = (sphere["pose"]["position"]["x"], sphere["pose"]["position"]["y"])
        assert at == pytest.approx(seen[-1])  # where the robot was last seen
        meta = {kv["key"]: kv["value"] for kv in ent["metadata"]}
        assert meta["lost"] == ("true" if robot == traffic.lost else "false")
        for line in ent["lines"]:  # the trail: recorded poses, ending at the robot
            pts = [(p["x"], p["y"]) for p in line["points"]]
            assert 2 <= len(pts) <= limit and pts[-1] == pytest.approx(seen[-1])
            assert all(p in seen for p in pts)


def test_zenoh_config_file_replaces_builtin_and_secrets_are_redacted(tmp_path):
    """A router with user/password auth; the recorder connects only through its config file."""
    dict_file = tmp_path / "users.txt"
    dict_file.write_text("operator:s3cret-pw\n")
    port = bus.free_port()
    ep = f"tcp/127.0.0.1:{port}"
    rconf = bus.router_config([ep])
    rconf.insert_json5("transport/auth/usrpwd/dictionary_file", json.dumps(str(dict_file)))
    conf_file = tmp_path / "recorder.json5"
    conf_file.write_text("{ mode: 'client', connect: { endpoints: ['%s'] },\n"
                         "  scouting: { multicast: { enabled: false } },\n"
                         "  transport: { auth: { usrpwd: { user: 'operator', password: 's3cret-pw' } } } }\n" % ep)
    out = tmp_path / "auth.mcap"
    traffic = mission_traffic(spacing=40.0)
    router_s = zenoh.open(rconf)
    try:
        cconf = bus.client_config([ep])
        cconf.insert_json5("transport/auth/usrpwd/user", json.dumps("operator"))
        cconf.insert_json5("transport/auth/usrpwd/password", json.dumps("s3cret-pw"))
        pub = zenoh.open(cconf)
        try:
            with running_recorder(out, "tcp/127.0.0.1:1", zenoh_config=str(conf_file)) as rec:
                publish(pub, traffic)
                wait_until(lambda: rec.received >= len(traffic.puts()), what="samples recorded")
        finally:
            pub.close()
    finally:
        router_s.close()
    log = read_log(str(out))
    assert sum(lm.topic.startswith("bcov/") for lm in log.messages) == sum(
        _valid(k, v) for k, v in traffic.puts())
    md = log.metadata["zenoh_config"]
    assert md["source"] == str(conf_file)
    assert "s3cret-pw" not in json.dumps(log.metadata)
    conf = json.loads(md["config"])
    assert conf["transport"]["auth"]["usrpwd"]["password"] == "<redacted>"
    assert conf["transport"]["auth"]["usrpwd"]["user"] == "operator"
    assert validate_strict(out).returncode == 0


def test_site_from_the_graph_query_alone(tmp_path):
    """Without --mission the site still gets the graph (required and connectivity edges)."""
    traffic = mission_traffic(spacing=40.0)
    out = tmp_path / "nomission.mcap"
    with router() as ep:
        sup = zenoh.open(bus.client_config([ep]))
        try:
            q = graph_queryable(sup, traffic.mission, traffic.graph)
            with running_recorder(out, ep) as rec:
                wait_until(lambda: rec._digest != "", what="graph fetched")  # noqa: SLF001
            q.undeclare()
        finally:
            sup.close()
    log = read_log(str(out))
    assert "mission" not in log.metadata
    graphs = [lm for lm in log.messages if lm.topic == "bcov/fixture/supervisor/graph"]
    assert len(graphs) == 1 and msgspec.json.decode(graphs[0].data, type=m.GraphMessage).graph == traffic.graph
    (site,) = [json.loads(lm.data) for lm in log.messages if lm.topic == SCENE_SITE]
    ids = {e["id"] for e in site["entities"]}
    assert {"edges/required", "edges/connectivity", "depot"} <= ids
    assert not any(i.startswith("object/") for i in ids)
    assert validate_strict(out).returncode == 0


def test_hostile_traffic_is_counted_and_the_log_stays_valid(tmp_path):
    rng = __import__("random").Random(7)
    ks = bus.KeySpace("fuzz")
    keys = [ks.heartbeat("r1"), ks.pose("r1"), ks.progress("r1"), ks.tour("r1"), ks.assign("r1"), ks.status,
            ks.events, ks.commands, ks.control]
    good_pose = m.encode(m.Pose(robot="r1", x=1.5, y=2.5, heading=0.0, plan_seq=1, state="driving", remaining=3.0))
    bad: list[tuple[str, bytes]] = []
    for key in keys:
        bad.append((key, bytes(rng.randrange(256) for _ in range(rng.randrange(1, 64)))))
        bad.append((key, b'{"type": "Heartbeat", "robot": 7}'))
        bad.append((key, b'{"stamp": NaN}'))
        bad.append((key, b"[1, 2, 3]"))
    bad.append((ks.pose("r1"), good_pose.replace(b'"plan_seq":1', b'"plan_seq":123456789012345678901')))
    bad.append((ks.heartbeat("r1"), m.encode(m.Pose(robot="r1", x=0, y=0, heading=0, plan_seq=1, state="home",
                                                     remaining=0))))
    unknown = [("bcov/fuzz/robot/r1/unknown", b'{"hello": 1}'), ("bcov/elsewhere", b'{"stamp": 5.0, "a": [1]}')]
    bad_unknown = [("bcov/fuzz/robot/r1/unknown", b"not json"), ("bcov/elsewhere", b"[]")]
    out = tmp_path / "fuzz.mcap"
    with router() as ep:
        s = zenoh.open(bus.client_config([ep]))
        try:
            with running_recorder(out, ep) as rec:
                pubs = {k: bus.reliable_publisher(s, k) for k, _ in bad + unknown + bad_unknown + [(ks.pose("r1"), b"")]}
                wait_until(lambda: all(p.matching_status.matching for p in pubs.values()), what="subscription")
                for k, data in bad + unknown + bad_unknown:
                    pubs[k].put(data)
                pubs[ks.pose("r1")].put(good_pose)
                n = len(bad) + len(unknown) + len(bad_unknown) + 1
                wait_until(lambda: rec.received >= n, what="samples")
                assert rec.malformed == len(bad) + len(bad_unknown)
        finally:
            s.close()
    log = read_log(str(out))
    assert [lm.data for lm in log.messages if lm.topic == ks.pose("r1")] == [good_pose]
    for key, data in unknown:
        assert log.channels[key] == ""  # schemaless JSON
        assert [lm.data for lm in log.messages if lm.topic == key] == [data]
    assert sum(lm.topic == MALFORMED_TOPIC for lm in log.messages) == len(bad) + len(bad_unknown)
    for key in keys:
        assert key not in log.channels or key == ks.pose("r1")
    res = validate_strict(out)
    assert res.returncode == 0, res.stdout[-3000:]


def test_a_late_recorder_fetches_the_assignments_in_force(tmp_path):
    """Tokens and assignments exist before the recorder starts: it queries bcov/M/assign/R."""
    ks = bus.KeySpace("late")
    a1 = m.encode(m.Assignment(plan_seq=3, robot="r1", edges=[1, 2], start_vertex=0, end_vertex=0, graph_digest="d"))
    out = tmp_path / "late.mcap"
    with router() as ep:
        sup = zenoh.open(bus.client_config([ep]))
        try:
            def on_query(q):
                with q:
                    if str(q.key_expr) == ks.assign("r1"):
                        q.reply(ks.assign("r1"), a1)

            qa = sup.declare_queryable(f"{ks.root}/assign/*", on_query)
            tok = sup.liveliness().declare_token(ks.alive("r1"))
            with running_recorder(out, ep) as rec:
                wait_until(lambda: rec.received >= 1, what="assignment fetched")
            tok.undeclare()
            qa.undeclare()
        finally:
            sup.close()
    log = read_log(str(out))
    assert [lm.data for lm in log.messages if lm.topic == ks.assign("r1")] == [a1]
    assert log.channels[ks.assign("r1")] == "bcov.Assignment"


def test_record_command_errors_exit_2(tmp_path):
    from typer.testing import CliRunner

    from executive.cli import app

    runner = CliRunner()
    bad_mission = tmp_path / "bad.toml"
    bad_mission.write_text("name = 3\n")
    res = runner.invoke(app, ["record", "-o", str(tmp_path / "x.mcap"), "--mission", str(bad_mission)])
    assert res.exit_code == 2 and res.output.startswith("error: ") and not (tmp_path / "x.mcap").exists()
    blocker = tmp_path / "file"
    blocker.write_text("")
    res = runner.invoke(app, ["record", "-o", str(blocker / "sub" / "x.mcap"), "--connect", "tcp/127.0.0.1:1"])
    assert res.exit_code == 2 and res.output.startswith("error: ")
    res = runner.invoke(app, ["record", "-o", str(tmp_path / "y.mcap"), "--zenoh-config", str(tmp_path / "none.json5")])
    assert res.exit_code == 2 and res.output.startswith("error: ")


def test_an_assignment_asked_for_before_it_exists_is_asked_for_again(monkeypatch):
    """A robot's token can reach the recorder (or the live view) before its first order exists, and
    that order can be published before the recorder's subscriber reached the router: the one query
    the token triggered then found nothing, and the plan of that robot was never logged (CI: the live
    view had assign/r1 and not assign/r2).  An unanswered assignment query is asked again, until it is
    answered, its channel exists, or ``_ASK_AGAIN`` tries; the graph query is not disturbed."""
    import threading

    from executive.recorder import Recorder

    rec = Recorder(RecorderConfig(output="unused.mcap", graph_retry=0.01))
    key_r1, key_r2, key_r3 = (f"bcov/m/assign/r{i}" for i in (1, 2, 3))
    asked: dict[str, int] = defaultdict(int)
    r2_given_up, r3_asked = threading.Event(), threading.Event()

    def fetch(key):
        asked[key] += 1
        if key == key_r2 and asked[key] == rec._ASK_AGAIN:
            r2_given_up.set()
        if key == key_r3:
            r3_asked.set()
        return key in (bus.ANY_MISSION.graph, key_r3) or (key == key_r1 and asked[key] >= 3)

    monkeypatch.setattr(rec, "_fetch", fetch)
    rec._query_keys.put(key_r1)  # answered at the third try
    rec._query_keys.put(key_r2)  # never answered: asked _ASK_AGAIN times, then left
    loop = threading.Thread(target=rec._graph_loop, daemon=True)
    loop.start()
    try:
        assert r2_given_up.wait(10), dict(asked)
        rec._query_keys.put(key_r3)  # a later round: any further try of r2 would come before it
        assert r3_asked.wait(10), dict(asked)
    finally:
        rec._stop_graph.set()
        rec._query_keys.put(None)
        loop.join(5)
    assert not loop.is_alive()
    assert asked[key_r1] == 3 and asked[key_r2] == rec._ASK_AGAIN and asked[key_r3] == 1, dict(asked)
    assert asked[bus.ANY_MISSION.graph] == 1
