"""Zenoh bus helpers: configs (loopback, no multicast), key space, a real router/client exchange."""

from __future__ import annotations

import json
import threading

import zenoh

from executive import bus
from executive.messages import Heartbeat, decode, encode


def test_configs_are_loopback_without_multicast(tmp_path):
    r = bus.router_config(["tcp/127.0.0.1:7000"])
    c = bus.client_config(["tcp/127.0.0.1:7000"])
    assert json.loads(r.get_json("mode")) == "router"
    assert json.loads(c.get_json("mode")) == "client"
    for conf in (r, c):
        assert json.loads(conf.get_json("scouting/multicast/enabled")) is False
    assert json.loads(r.get_json("listen/endpoints")) == ["tcp/127.0.0.1:7000"]
    assert json.loads(c.get_json("connect/endpoints")) == ["tcp/127.0.0.1:7000"]
    f = tmp_path / "z.json5"
    f.write_text('{ mode: "client", connect: { endpoints: ["tcp/127.0.0.1:7001"] }, scouting: { multicast: { enabled: false } } }')
    loaded = bus.make_config(mode="router", endpoints=["tcp/127.0.0.1:7000"], config_file=f)
    assert json.loads(loaded.get_json("mode")) == "client"  # the file replaces the built-in config


def test_keyspace_parse_round_trip():
    ks = bus.KeySpace("Sparse!")
    assert ks.parse(ks.pose("r2")) == ("robot", "r2", "pose")
    assert ks.parse(ks.assign("r9")) == ("assign", "r9", "assign")
    assert ks.parse(ks.status) == ("supervisor", "", "status")
    assert ks.parse("bcov/other/robot/r1/pose") is None
    assert ks.parse(ks.root + "/robot/r1") is None
    assert bus.mission_slug("  ") == "mission"


def _contract_keys(ks):
    return [ks.key(c, "r7") for c in bus.CHANNELS]


def test_every_contract_key_parses_back_to_its_channel_and_type():
    """One table: a key built from CHANNELS parses back to that channel, its type is the
    one executive.messages names for it (test_messages pins each), and its decoder is that
    channel's one decoder."""
    from typing import get_args, get_type_hints

    from executive import messages as m

    for ks in (bus.KeySpace("Sparse!"), bus.KeySpace("x")):
        for ch, key in zip(bus.CHANNELS, _contract_keys(ks)):
            area, robot, name = ks.parse(key)
            assert (area, name) == (ch.area, ch.name), key
            assert robot == ("" if ch.area == "supervisor" else "r7"), key
            assert bus.parse_key(key)[0].root == ks.root
            assert bus.channel_of(key) is ch
            tp = bus.message_type(key)
            if ch.message is None:
                assert tp is None and bus.decoder(key) is None
            else:
                assert tp is getattr(m, ch.message) and bus.decoder(key) is m.DECODERS[ch.name], key
    assert bus.message_type("bcov/x/robot/r1/unknown") is None and bus.decoder("elsewhere/k") is None
    assert bus.message_type("bcov/x/supervisor/command") is m.Command
    assert set(bus.TERMINAL_PHASES) < set(get_args(get_type_hints(m.MissionStatus)["phase"]))


def test_acl_keys_come_from_the_table():
    ks = bus.KeySpace("demo")
    keys = bus.acl_keys(ks, "r3")
    readable = {c.name for c in bus.CHANNELS if c.robots_read}
    assert {ks.parse(k)[2] for k in keys["robot_reads"]} == readable
    assert ks.assign("r3") in keys["robot_reads"] and ks.assign("*") not in keys["robot_reads"]
    assert keys["operator_queries"] == [ks.robots("tour"), ks.assign("*"), ks.graph, ks.command, ks.supervisor("role"),
                                        "bcov/*/supervisor/graph"]
    # a late one fetches the plan: every robot's order and the tour it drives
    assert keys["recorder_queries"] == [ks.robots("tour"), ks.assign("*"), ks.graph, "bcov/*/supervisor/graph"]
    assert keys["robot_queries"] == [ks.assign("r3"), ks.graph, ks.status]  # never a command
    assert keys["supervisor_queries"] == [ks.robots("state")]
    assert keys["discover_alive"] == ["bcov/*/supervisor/alive"]


def test_mission_slug_and_robot_order():
    assert bus.mission_slug(" Sparse Field! ") == "sparse-field"
    assert bus.KeySpace("").root == "bcov/mission"
    from executive import security

    assert security.key_prefix("  ") == bus.KeySpace("  ").root  # the credentials' prefix is the bus's
    assert sorted(["r10", "r2", "r1", "b", "r2a"], key=bus.robot_order) == ["b", "r1", "r2", "r2a", "r10"]
    assert bus.robot_ids(3) == ["r1", "r2", "r3"]
    assert bus.DEFAULT_ENDPOINT == "tcp/" + bus.DEFAULT_HOST_PORT


def test_router_client_publish_and_query():
    port = bus.free_port()
    ep = f"tcp/127.0.0.1:{port}"
    ks = bus.KeySpace("t")
    got = []
    ev = threading.Event()
    with zenoh.open(bus.router_config([ep])) as router:

        def on(sample):
            got.append(decode("heartbeat", sample.payload.to_bytes())[0])
            ev.set()

        sub = router.declare_subscriber(ks.robots("heartbeat"), on)
        q = router.declare_queryable(ks.graph, lambda query: query.reply(ks.graph, b"graph!"))
        with zenoh.open(bus.client_config([ep])) as client:
            assert bus.query(client, ks.graph, timeout=5) == [b"graph!"]
            pub = bus.reliable_publisher(client, ks.heartbeat("r1"))
            msg = Heartbeat(robot="r1", seq=1, state="driving", plan_seq=3)
            # the subscription may take a moment to propagate: publish until it is heard
            for _ in range(100):
                bus.put(pub, msg)
                if ev.wait(0.05):
                    break
            assert got and got[0] == msg
            assert bus.query(client, ks.command, encode(msg), timeout=0.5) == []  # no queryable: no reply
        sub.undeclare()
        q.undeclare()


def test_cli_import_stays_light():
    """`bcov-mission --help` / `validate` must not pay for numpy, shapely or the message module (lazy imports)."""
    import subprocess
    import sys

    code = ("import sys, executive.cli; "
            "print(sorted(m for m in ('numpy', 'shapely', 'planner.graph', 'executive.messages', 'executive.security') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]", out.stdout


def test_assignments_events_and_control_are_reliable_and_block():
    """Issue 5, Messages: assignments (and events, command records, pause/resume control) use
    reliable delivery with congestion_control=BLOCK; periodic status stays lossy."""
    import zenoh

    from executive.supervisor import Supervisor, SupervisorConfig
    from tests.executive.procs import MISSIONS

    sup = Supervisor(SupervisorConfig(mission=str(MISSIONS / "lone.toml"), listen=[f"tcp/127.0.0.1:{bus.free_port()}"], robots=2))
    sup.load()
    sup.open()
    try:
        sup.initial_plan()
        assigns = {k: p for k, p in sup._pubs.items() if k.startswith("assign/")}
        assert set(assigns) == {"assign/r1", "assign/r2"}
        for name, pub in [*assigns.items(), *((n, sup._pubs[n]) for n in ("events", "commands", "control"))]:
            assert pub.congestion_control == zenoh.CongestionControl.BLOCK, name
            assert pub.reliability == zenoh.Reliability.RELIABLE, name
        assert sup._pubs["status"].congestion_control != zenoh.CongestionControl.BLOCK
    finally:
        sup.close()


class _StalledSession:
    """A session whose close gives up the way Zenoh's does (eclipse-zenoh/zenoh#2675)."""

    closed = 0

    def close(self):
        self.closed += 1
        raise zenoh.ZError("close operation timed out")


def test_a_session_close_that_zenoh_gives_up_on_is_reported_not_raised(capsys):
    stalled = _StalledSession()
    with bus.closing(stalled, "recorder") as s:
        assert s is stalled
    assert stalled.closed == 1
    assert "recorder: zenoh could not close the session cleanly: close operation timed out" in capsys.readouterr().err
    # an error of the body is the body's: it is not swallowed
    try:
        with bus.closing(_StalledSession(), "recorder"):
            raise KeyError("body")
    except KeyError:
        pass
    else:
        raise AssertionError("closing() swallowed the body's exception")
