"""Bus security at the Zenoh level: authentication, per-robot access control, TLS,
redaction.  Real Zenoh sessions on tcp/127.0.0.1 (and tls/127.0.0.1) free ports;
the router is the supervisor's in-process session, the clients are in-process
sessions built from the generated role configs."""

from __future__ import annotations

import json
import os
import queue
import shutil
import socket
import stat
import time
from pathlib import Path

import pytest
import zenoh

from executive import security as sec

P = "bcov/demo"
ARRIVE = 3.0  # positive controls: generous
ABSENT = 1.0  # negative checks, only after a positive control arrived


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _open(config_dict: dict):
    return zenoh.open(zenoh.Config.from_json5(json.dumps(config_dict)))


class Collector:
    """Samples from a subscriber, as (key, kind, payload) on a queue."""

    def __init__(self) -> None:
        self.q: queue.Queue = queue.Queue()

    def __call__(self, sample) -> None:
        self.q.put((str(sample.key_expr), sample.kind, sample.payload.to_bytes()))

    def wait_for(self, key: str, timeout: float = ARRIVE):
        """Wait until a sample on ``key`` arrives; return every sample seen meanwhile."""
        seen = []
        while True:
            try:
                item = self.q.get(timeout=timeout)
            except queue.Empty:
                raise AssertionError(f"nothing on {key} within {timeout}s; saw {seen}") from None
            seen.append(item)
            if item[0] == key:
                return seen

    def until(self, send, key: str, timeout: float = ARRIVE) -> list:
        """Repeat ``send()`` until a sample on ``key`` arrives (a new subscription
        reaches the router asynchronously); return the samples seen."""
        seen: list = []
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            send()
            try:
                while True:
                    item = self.q.get(timeout=0.2)
                    seen.append(item)
                    if item[0] == key:
                        return seen
            except queue.Empty:
                pass
        raise AssertionError(f"nothing on {key} within {timeout}s; saw {seen}")

    def drain(self, timeout: float = ABSENT) -> list:
        out = []
        while True:
            try:
                out.append(self.q.get(timeout=timeout))
            except queue.Empty:
                return out


class Bus:
    """A router with the generated supervisor config, its local supervisor
    session's subscribers and queryables, and clients opened on demand."""

    def __init__(self, directory: Path) -> None:
        self.dir = directory
        self.router = zenoh.open(sec.config_for(sec.ROLE_SUPERVISOR, directory))
        self.seen = Collector()
        self.tokens = Collector()
        self._keep = [
            self.router.declare_subscriber(f"{P}/**", self.seen),
            self.router.liveliness().declare_subscriber(f"{P}/**", self.tokens),
            self.router.declare_queryable(f"{P}/supervisor/command", self._answer(b"command-ok")),
            self.router.declare_queryable(f"{P}/supervisor/graph", self._answer(b"graph")),
            self.router.declare_queryable(f"{P}/assign/*", self._answer(b"assignment")),
            self.router.declare_queryable(f"{P}/supervisor/status", self._answer(b"status")),
            self.router.liveliness().declare_token(f"{P}/supervisor/alive"),
        ]
        self.tokens.wait_for(f"{P}/supervisor/alive")
        self.clients: list = []

    @staticmethod
    def _answer(payload: bytes):
        return lambda query: query.reply(query.key_expr, payload)

    def client(self, role: str, **changes):
        session = _open(sec.config_dict_for(role, self.dir, **changes))
        self.clients.append(session)
        return session

    def close(self) -> None:
        for s in self.clients:
            s.close()
        self._keep.clear()
        self.router.close()


def _replies(session, key: str, timeout: float = 2.0) -> list[bytes]:
    return [r.ok.payload.to_bytes() for r in session.get(key, timeout=timeout) if r.ok is not None]


@pytest.fixture(scope="module")
def creds(tmp_path_factory) -> Path:
    port = _free_port()
    d = tmp_path_factory.mktemp("creds") / "mission"
    sec.generate("Demo", 2, d, listen=[f"127.0.0.1:{port}"], connect=[f"127.0.0.1:{port}"])
    return d


@pytest.fixture(scope="module")
def bus(creds):
    b = Bus(creds)
    yield b
    b.close()


# --------------------------------------------------------------------------
# Generated files


def test_files_are_private_and_configs_load(creds):
    assert stat.S_IMODE(creds.stat().st_mode) == 0o700
    files = list(creds.iterdir())
    assert files
    for f in files:
        assert stat.S_IMODE(f.stat().st_mode) == 0o600, f
    configs = sec.secure_configs(creds)
    assert set(configs) == {"supervisor", "r1", "r2", "recorder", "operator"}
    for role, path in configs.items():
        zenoh.Config.from_file(str(path))  # a valid Zenoh config
        d = sec.config_dict_for(role, creds)
        assert d["scouting"]["multicast"]["enabled"] is False
        eps = d["listen"]["endpoints"] if role == "supervisor" else d["connect"]["endpoints"]
        assert eps and all(e.startswith("tcp/127.0.0.1:") for e in eps)
        assert sec.role_user(d) == role
    # One distinct password per role, and the manifest carries none of them.
    secrets = sec.secrets_in(creds)
    assert len(secrets) == len(set(secrets)) == 5
    manifest = (creds / sec.MANIFEST).read_text()
    assert not any(s in manifest for s in secrets)


def test_acl_is_default_deny_and_confines_each_robot(creds):
    acl = sec.config_dict_for("supervisor", creds)["access_control"]
    assert acl["enabled"] is True and acl["default_permission"] == "deny"
    rules = {r["id"]: r for r in acl["rules"]}
    writes = {"put", "delete", "liveliness_token", "declare_queryable", "reply"}
    for robot in ("r1", "r2"):
        policy = next(p for p in acl["policies"] if p["subjects"] == [robot])
        for rid in policy["rules"]:
            rule = rules[rid]
            if "-ros2-" in rid:  # the ROS 2 namespace (never bcov/): tests/executive/test_ros2_secure.py
                assert not any(k.startswith("bcov/") for k in rule["key_exprs"]), rule
                continue
            if "ingress" in rule["flows"] and writes & set(rule["messages"]):
                assert rule["key_exprs"] == [f"{P}/robot/{robot}/**"], rule
            if "ingress" in rule["flows"] and "query" in rule["messages"]:
                assert f"{P}/supervisor/command" not in rule["key_exprs"]
    # Only the supervisor's subject may write assignments.
    for rule in acl["rules"]:
        if "ingress" in rule["flows"] and writes & set(rule["messages"]) and any(k.startswith("bcov/") for k in rule["key_exprs"]):
            assert rule["id"].startswith(("r1-", "r2-", "supervisor-")), rule


# --------------------------------------------------------------------------
# Authentication


def test_no_credentials_or_wrong_password_cannot_connect(bus, creds):
    # Positive control: the right password connects and sees the router.
    ok = bus.client("r1")
    assert list(ok.info.routers_zid())
    anonymous = sec.config_dict_for("r1", creds)
    del anonymous["transport"]["auth"]["usrpwd"]
    wrong = sec.config_dict_for("r1", creds)
    wrong["transport"]["auth"]["usrpwd"]["password"] = "not-the-password"
    unknown = sec.config_dict_for("r1", creds)
    unknown["transport"]["auth"]["usrpwd"]["user"] = "r9"
    for config in (anonymous, wrong, unknown):
        # A client gives up at once (connect/exit_on_failure): zenoh.open raises.
        with pytest.raises(zenoh.ZError, match="Unable to connect"):
            _open(config)


def test_rejected_connection_is_explained_without_secrets(bus, creds):
    wrong = sec.config_dict_for("r2", creds)
    password = wrong["transport"]["auth"]["usrpwd"]["password"]
    wrong["transport"]["auth"]["usrpwd"]["password"] = password[::-1]
    with pytest.raises(sec.SessionOpenError, match="^authentication failed for user r2 at tcp/127.0.0.1:") as info:
        sec.open_session(zenoh.Config.from_json5(json.dumps(wrong)))
    assert password[::-1] not in str(info.value) and password not in str(info.value)


def test_unreachable_router_is_not_called_an_auth_failure(creds):
    nobody = [f"tcp/127.0.0.1:{_free_port()}"]
    with pytest.raises(sec.SessionOpenError, match="cannot reach the router"):
        sec.open_session(sec.config_for("r1", creds, connect=nobody))


# --------------------------------------------------------------------------
# Access control


def test_robot_cannot_publish_under_another_robots_keys(bus):
    r1 = bus.client("r1")
    recorder_seen = Collector()
    recorder = bus.client("recorder")
    sub = recorder.declare_subscriber(f"{P}/**", recorder_seen)
    recorder_seen.until(lambda: r1.put(f"{P}/robot/r1/pose", b"ready"), f"{P}/robot/r1/pose")
    for kind in ("heartbeat", "progress", "pose"):
        r1.put(f"{P}/robot/r2/{kind}", b"impostor")
    r1.delete(f"{P}/robot/r2/pose")
    r1.put(f"{P}/robot/r1/heartbeat", b"genuine")  # positive control, sent last
    for collector in (bus.seen, recorder_seen):
        seen = collector.wait_for(f"{P}/robot/r1/heartbeat") + collector.drain()
        assert seen and not [s for s in seen if "/robot/r2/" in s[0]], seen
    sub.undeclare()


def test_robot_publishers_reach_subscribers_of_wide_keys(bus):
    # Agents publish through declared Publishers, which send only when the router
    # has told them of a matching subscriber; the recorder subscribes to bcov/**.
    r1, recorder = bus.client("r1"), bus.client("recorder")
    wide = Collector()
    subs = [recorder.declare_subscriber("bcov/**", wide)]
    heartbeat = r1.declare_publisher(f"{P}/robot/r1/heartbeat")
    progress = r1.declare_publisher(f"{P}/robot/r1/progress", congestion_control=zenoh.CongestionControl.BLOCK)
    wide.until(lambda: heartbeat.put(b"beat"), f"{P}/robot/r1/heartbeat")
    bus.seen.until(lambda: progress.put(b"edge"), f"{P}/robot/r1/progress")
    # The wide subscription still only delivers this mission's traffic.
    bus.router.put("bcov/other-mission/supervisor/status", b"elsewhere")
    bus.router.put(f"{P}/supervisor/status", b"here")
    got = wide.wait_for(f"{P}/supervisor/status") + wide.drain()
    assert "bcov/other-mission/supervisor/status" not in [g[0] for g in got]
    heartbeat.undeclare()
    progress.undeclare()
    for s in subs:
        s.undeclare()


def test_robot_cannot_declare_another_robots_liveliness_token(bus):
    r1 = bus.client("r1")
    fake = r1.liveliness().declare_token(f"{P}/robot/r2/alive")
    real = r1.liveliness().declare_token(f"{P}/robot/r1/alive")
    seen = bus.tokens.wait_for(f"{P}/robot/r1/alive") + bus.tokens.drain()
    assert not [s for s in seen if s[0] == f"{P}/robot/r2/alive"]
    # The recorder's liveliness query sees r1's token, not the fake one.
    keys = {str(r.ok.key_expr) for r in bus.client("recorder").liveliness().get(f"{P}/**", timeout=2) if r.ok}
    assert f"{P}/robot/r1/alive" in keys and f"{P}/robot/r2/alive" not in keys
    fake.undeclare()
    real.undeclare()


def test_robot_cannot_publish_assignments_or_read_others(bus):
    r1, r2 = bus.client("r1"), bus.client("r2")
    got1, got2, snoop = Collector(), Collector(), Collector()
    subs = [
        r1.declare_subscriber(f"{P}/assign/r1", got1),
        r2.declare_subscriber(f"{P}/assign/r2", got2),
        r2.declare_subscriber(f"{P}/robot/*/pose", got2),
        r1.declare_subscriber(f"{P}/assign/r2", snoop),  # r1 snooping on r2's plan
    ]
    got1.until(lambda: bus.router.put(f"{P}/assign/r1", b"plan-r1"), f"{P}/assign/r1")
    got2.until(lambda: bus.router.put(f"{P}/assign/r2", b"plan-r2"), f"{P}/assign/r2")
    got2.until(lambda: r1.put(f"{P}/robot/r1/pose", b"ready"), f"{P}/robot/r1/pose")
    got2.drain(0.1)
    r1.put(f"{P}/assign/r2", b"forged")
    r1.put(f"{P}/robot/r1/pose", b"control")  # same link, sent after: arrives after the forgery would
    seen2 = got2.wait_for(f"{P}/robot/r1/pose") + got2.drain()
    assert b"control" in [s[2] for s in seen2]
    assert b"forged" not in [s[2] for s in seen2]
    # r1's own session loops its forged put back locally; the router's plan for r2 never reaches it.
    assert b"plan-r2" not in [s[2] for s in snoop.drain()]
    for s in subs:
        s.undeclare()


def test_robot_sees_other_robots_poses(bus):
    r1, r2 = bus.client("r1"), bus.client("r2")
    poses = Collector()
    sub = r1.declare_subscriber(f"{P}/robot/*/pose", poses)
    assert poses.until(lambda: r2.put(f"{P}/robot/r2/pose", b"here"), f"{P}/robot/r2/pose")[-1][2] == b"here"
    sub.undeclare()


def test_only_the_operator_can_query_commands(bus):
    operator, r1, recorder = bus.client("operator"), bus.client("r1"), bus.client("recorder")
    assert _replies(operator, f"{P}/supervisor/command") == [b"command-ok"]
    # Positive control for the robot and the recorder: the graph is queryable by them.
    assert _replies(r1, f"{P}/supervisor/graph") == [b"graph"]
    assert _replies(recorder, f"{P}/supervisor/graph") == [b"graph"]
    assert _replies(r1, f"{P}/supervisor/command") == []
    assert _replies(recorder, f"{P}/supervisor/command") == []
    # A robot confirms a final status by asking the status key (agents/agent.py), not by a command.
    assert _replies(r1, f"{P}/supervisor/status") == [b"status"]
    # A robot may fetch its own assignment, not another's.
    assert _replies(r1, f"{P}/assign/r1") == [b"assignment"]
    assert _replies(r1, f"{P}/assign/r2") == []
    # A recorder or a view (operator) started late fetches every robot's plan in force (recorder.py).
    for reader in (recorder, operator):
        assert _replies(reader, f"{P}/assign/r1") == [b"assignment"] and _replies(reader, f"{P}/assign/r2") == [b"assignment"]


def test_robot_cannot_answer_operator_commands(bus):
    r2, operator = bus.client("r2"), bus.client("operator")
    hijack = r2.declare_queryable(f"{P}/supervisor/command", lambda q: q.reply(q.key_expr, b"hijacked"))
    # Let the declaration reach the router (a put sent after it on the same link).
    r2.put(f"{P}/robot/r2/heartbeat", b"after-declare")
    bus.seen.wait_for(f"{P}/robot/r2/heartbeat")
    assert _replies(operator, f"{P}/supervisor/command") == [b"command-ok"]
    hijack.undeclare()


def test_robots_answer_state_queries_only_for_themselves(bus):
    r1, r2 = bus.client("r1"), bus.client("r2")
    decls = [
        r2.declare_queryable(f"{P}/robot/r2/state", lambda q: q.reply(f"{P}/robot/r2/state", b"r2-state")),
        r1.declare_queryable(f"{P}/robot/r1/state", lambda q: q.reply(f"{P}/robot/r1/state", b"r1-state")),
        # r1 pretending to be r2: a queryable on r2's key, and a reply under r2's key.
        r1.declare_queryable(f"{P}/robot/r2/state", lambda q: q.reply(f"{P}/robot/r2/state", b"r1-fake")),
        r1.declare_queryable(f"{P}/robot/r1/status", lambda q: q.reply(f"{P}/robot/r2/state", b"r1-spoof")),
    ]
    deadline = time.monotonic() + ARRIVE
    while True:
        got = _replies(bus.router, f"{P}/robot/*/state", timeout=1.0)
        if {b"r1-state", b"r2-state"} <= set(got) or time.monotonic() > deadline:
            break
    assert {b"r1-state", b"r2-state"} <= set(got), got
    got += _replies(bus.router, f"{P}/robot/**", timeout=1.0)
    assert b"r1-fake" not in got and b"r1-spoof" not in got, got
    for d in decls:
        d.undeclare()


def test_a_late_reader_asks_each_robot_for_its_tour_and_only_the_robot_answers(bus):
    """A recorder or a view (operator) started late asks ``robot/R/tour`` (agents answer with their
    last TourReport, recorder.py draws /scene/plan from it); another robot may not ask, and a
    robot cannot answer for another."""
    r1, r2 = bus.client("r1"), bus.client("r2")
    operator, recorder = bus.client("operator"), bus.client("recorder")
    decls = [
        r1.declare_queryable(f"{P}/robot/r1/tour", lambda q: q.reply(f"{P}/robot/r1/tour", b"r1-tour")),
        r2.declare_queryable(f"{P}/robot/r2/tour", lambda q: q.reply(f"{P}/robot/r2/tour", b"r2-tour")),
        r1.declare_queryable(f"{P}/robot/r2/tour", lambda q: q.reply(f"{P}/robot/r2/tour", b"r1-fake")),
    ]
    try:
        for reader in (recorder, operator):  # each robot's key, as recorder.py asks
            deadline = time.monotonic() + ARRIVE
            while True:  # positive control: the declarations reached the router
                got = _replies(reader, f"{P}/robot/r1/tour", timeout=1.0) + _replies(reader, f"{P}/robot/r2/tour", timeout=1.0)
                if {b"r1-tour", b"r2-tour"} <= set(got) or time.monotonic() > deadline:
                    break
            assert {b"r1-tour", b"r2-tour"} <= set(got) and b"r1-fake" not in got, got
        assert _replies(r2, f"{P}/robot/r1/tour", timeout=1.0) == []
    finally:
        for d in decls:
            d.undeclare()


def test_robot_discovers_the_mission_and_hears_the_supervisor(bus):
    r1, recorder = bus.client("r1"), bus.client("recorder")
    alive = [str(r.ok.key_expr) for r in r1.liveliness().get("bcov/*/supervisor/alive", timeout=2) if r.ok]
    assert alive == [f"{P}/supervisor/alive"]
    heard = Collector()
    subs = [r1.declare_subscriber(f"{P}/supervisor/{ch}", heard) for ch in ("control", "status", "events")]
    heard.until(lambda: bus.router.put(f"{P}/supervisor/control", b"pause"), f"{P}/supervisor/control")
    heard.until(lambda: bus.router.put(f"{P}/supervisor/status", b"status"), f"{P}/supervisor/status")
    # Not every supervisor channel is a robot's business: events are for operators and the recorder.
    bus.router.put(f"{P}/supervisor/events", b"event")
    bus.router.put(f"{P}/supervisor/status", b"status-2")
    later = heard.wait_for(f"{P}/supervisor/status") + heard.drain()
    assert f"{P}/supervisor/events" not in [s[0] for s in later]
    assert _replies(recorder, "bcov/*/supervisor/graph") == [b"graph"]
    for s in subs:
        s.undeclare()


def test_recorder_reads_everything_and_publishes_nothing(bus):
    recorder, r1 = bus.client("recorder"), bus.client("r1")
    seen = Collector()
    sub = recorder.declare_subscriber(f"{P}/**", seen)
    seen.until(lambda: r1.put(f"{P}/robot/r1/pose", b"ready"), f"{P}/robot/r1/pose")
    for key in (f"{P}/robot/r1/heartbeat", f"{P}/supervisor/status", f"{P}/assign/r1"):
        recorder.put(key, b"from-recorder")
    # The query travels on the recorder's link after its puts: once it is
    # answered, the router has judged the puts.
    assert _replies(recorder, f"{P}/supervisor/graph") == [b"graph"]
    assert not [s for s in bus.seen.drain() if s[2] == b"from-recorder"]
    # It does receive the supervisor's and the robots' traffic.
    seen.drain(0.1)  # its own puts loop back locally
    bus.router.put(f"{P}/assign/r1", b"plan")
    r1.put(f"{P}/robot/r1/progress", b"progress")
    seen.wait_for(f"{P}/assign/r1")
    seen.wait_for(f"{P}/robot/r1/progress")
    sub.undeclare()


# --------------------------------------------------------------------------
# TLS


@pytest.fixture(scope="module")
def tls_bus(tmp_path_factory):
    port = _free_port()
    d = tmp_path_factory.mktemp("tls") / "mission"
    sec.generate("Demo", 2, d, tls=True, listen=[f"127.0.0.1:{port}"], connect=[f"127.0.0.1:{port}"])
    b = Bus(d)
    yield b
    b.close()


def _tls(config: dict) -> dict:
    return config["transport"]["link"]["tls"]


def test_tls_roles_connect_and_acl_holds(tls_bus):
    r1 = tls_bus.client("r1")
    for name in ("ca.pem", "router.pem", "router.key", "r1.pem", "r1.key"):
        assert (tls_bus.dir / name).exists()
    r1.put(f"{P}/robot/r2/heartbeat", b"impostor")
    r1.put(f"{P}/robot/r1/heartbeat", b"genuine")
    seen = tls_bus.seen.wait_for(f"{P}/robot/r1/heartbeat") + tls_bus.seen.drain()
    assert not [s for s in seen if "/robot/r2/" in s[0]]
    assert _replies(tls_bus.client("operator"), f"{P}/supervisor/command") == [b"command-ok"]


def test_tls_client_without_the_ca_is_refused(tls_bus):
    assert list(tls_bus.client("r2").info.routers_zid())  # positive control
    config = sec.config_dict_for("r2", tls_bus.dir)
    _tls(config)["root_ca_certificate"] = None
    with pytest.raises(zenoh.ZError, match="Unable to connect"):
        _open(config)


def test_mtls_client_without_a_certificate_is_refused(tls_bus):
    assert list(tls_bus.client("r2").info.routers_zid())  # positive control
    config = sec.config_dict_for("r2", tls_bus.dir)
    for key in ("connect_certificate", "connect_private_key", "enable_mtls"):
        _tls(config)[key] = None
    with pytest.raises(zenoh.ZError, match="Unable to connect"):
        _open(config)


def test_mtls_password_and_certificate_must_name_the_same_role(tls_bus):
    # r1's password with r2's certificate: the link opens, but no ACL subject
    # matches both, so default deny drops everything it sends.
    config = sec.config_dict_for("r1", tls_bus.dir)
    _tls(config)["connect_certificate"] = str(tls_bus.dir / "r2.pem")
    _tls(config)["connect_private_key"] = str(tls_bus.dir / "r2.key")
    mixed = _open(config)
    tls_bus.clients.append(mixed)
    mixed.put(f"{P}/robot/r1/heartbeat", b"mixed")
    mixed.put(f"{P}/robot/r2/heartbeat", b"mixed")
    tls_bus.client("r1").put(f"{P}/robot/r1/progress", b"control")
    seen = tls_bus.seen.wait_for(f"{P}/robot/r1/progress") + tls_bus.seen.drain()
    assert not [s for s in seen if s[2] == b"mixed"]


# --------------------------------------------------------------------------
# Files: errors and relocation


def test_missing_credentials_are_clear_errors(tmp_path, creds):
    with pytest.raises(sec.CredentialsError, match="does not exist"):
        sec.config_for("r1", tmp_path / "nowhere")
    with pytest.raises(sec.CredentialsError, match="hold neither r1.json5 nor the manifest credentials.json"):
        sec.config_for("r1", tmp_path)
    with pytest.raises(sec.CredentialsError, match=r"no role 'r7' \(known: "):
        sec.config_for("r7", creds)
    broken = tmp_path / "broken"
    shutil.copytree(creds, broken)
    (broken / "r1.json5").write_text("{ mode: 'client', transport: { auth: { usrpwd: { password: 'hunter2'")
    with pytest.raises(sec.CredentialsError, match="not a valid Zenoh JSON5 config") as info:
        sec.config_for("r1", broken)
    assert "hunter2" not in str(info.value)
    fresh = tmp_path / "fresh"
    sec.generate("Demo", 1, fresh)
    (fresh / sec.DICTIONARY).unlink()
    with pytest.raises(sec.CredentialsError, match="dictionary_file .* does not exist"):
        sec.config_for("supervisor", fresh)


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads files whatever their mode")
def test_unreadable_config_is_a_clear_error(tmp_path, creds):
    copy = tmp_path / "c"
    shutil.copytree(creds, copy)
    os.chmod(copy / "r1.json5", 0)
    with pytest.raises(sec.CredentialsError, match="not readable"):
        sec.config_for("r1", copy)


def test_copied_credentials_find_their_files(tmp_path):
    port = _free_port()
    original = tmp_path / "orig"
    sec.generate("Demo", 1, original, tls=True, listen=[f"127.0.0.1:{port}"], connect=[f"127.0.0.1:{port}"])
    moved = tmp_path / "moved"
    shutil.move(original, moved)  # recorded absolute paths are gone now
    tls = _tls(sec.config_dict_for("r1", moved))
    assert Path(tls["connect_certificate"]) == (moved / "r1.pem").resolve()
    assert Path(tls["root_ca_certificate"]) == (moved / "ca.pem").resolve()
    router = sec.config_dict_for("supervisor", moved)
    assert Path(router["transport"]["auth"]["usrpwd"]["dictionary_file"]) == (moved / sec.DICTIONARY).resolve()


_PATH_FIELDS = ("dictionary_file", "root_ca_certificate", "listen_certificate", "listen_private_key",
                "connect_certificate", "connect_private_key")


def _path_fields(config: dict) -> dict[str, str]:
    usrpwd = config["transport"]["auth"]["usrpwd"]
    tls = config["transport"].get("link", {}).get("tls", {})
    return {k: v for k, v in {**usrpwd, **tls}.items() if k in _PATH_FIELDS and v is not None}


def test_generated_configs_name_their_files_relative_to_their_folder(tmp_path):
    out = tmp_path / "creds"
    made = sec.generate("Demo", 2, out, tls=True)
    for role, path in made.configs.items():
        text = path.read_text()
        assert str(tmp_path) not in text  # no absolute path recorded anywhere
        fields = _path_fields(json.loads(str(zenoh.Config.from_file(str(path)))))
        assert fields and all(not Path(v).is_absolute() and (out / v).exists() for v in fields.values()), role
        # exactly the files machine_files lists for that role are named (plus the config itself)
        assert {path.name, *fields.values()} == set(sec.machine_files(role, tls=True))


@pytest.mark.parametrize("tls", [False, True])
def test_a_machine_folder_of_exactly_its_files_resolves_wherever_it_is(tmp_path, monkeypatch, tls):
    out = tmp_path / "creds"
    sec.generate("Demo", 2, out, tls=tls)
    for role in ("supervisor", "r2"):
        copy = tmp_path / f"{role}-files"
        copy.mkdir()
        for name in sec.machine_files(role, tls=tls):
            shutil.copy2(out / name, copy / name)
        assert sec.CA_KEY not in sec.machine_files(role, tls=tls)
        monkeypatch.chdir(tmp_path)  # zenoh alone would read relative paths from here
        fields = _path_fields(sec.config_dict_for(role, copy.name))
        assert bool(fields) == (tls or role == "supervisor")
        assert all(Path(v) == (copy / Path(v).name).resolve() for v in fields.values())
        # the file handed to the processes (--credentials or --zenoh-config) loads from any cwd
        for loadable in (sec.resolve_zenoh_config(role, copy, None), sec.resolve_zenoh_config(role, None, copy / f"{role}.json5")):
            loaded = _path_fields(json.loads(str(zenoh.Config.from_file(loadable))))
            assert loaded == fields
        # one file short: the error names it
        missing = sec.machine_files(role, tls=tls)[-1]
        (copy / missing).unlink()
        with pytest.raises(sec.CredentialsError, match=rf"{missing} does not exist|neither {missing}"):
            sec.config_dict_for(role, copy)


def test_existing_credentials_are_not_overwritten_without_force(tmp_path):
    d = tmp_path / "c"
    sec.generate("Demo", 1, d)
    before = sec.secrets_in(d)
    with pytest.raises(sec.CredentialsError, match="--force"):
        sec.generate("Demo", 1, d)
    assert sec.secrets_in(d) == before
    sec.generate("Demo", 1, d, force=True)
    assert not set(sec.secrets_in(d)) & set(before)


@pytest.mark.parametrize("robots", [0, ["r1", "r1"], ["supervisor"], ["r/1"]])
def test_bad_robot_ids_are_rejected(tmp_path, robots):
    with pytest.raises(sec.CredentialsError, match="robot"):
        sec.generate("Demo", robots, tmp_path / "c")


# --------------------------------------------------------------------------
# Redaction


def test_redact_config_dict_and_text(creds):
    config = sec.config_dict_for("supervisor", creds)
    password = config["transport"]["auth"]["usrpwd"]["password"]
    text = (creds / "supervisor.json5").read_text()
    assert password in text and password in json.dumps(config)
    clean = sec.redact(config)
    assert password not in json.dumps(clean)
    assert clean["transport"]["auth"]["usrpwd"]["user"] == "supervisor"  # users are not secrets
    assert config["transport"]["auth"]["usrpwd"]["password"] == password  # input not mutated
    assert password not in sec.redact(text)
    assert "supervisor" in sec.redact(text)


def test_redact_private_keys_and_known_secrets(tmp_path):
    d = tmp_path / "c"
    sec.generate("Demo", 1, d, tls=True)
    key = (d / "r1.key").read_text()
    line = f"loaded key {key} for r1"
    out = sec.redact(line)
    assert "PRIVATE KEY" in key and key.strip().splitlines()[1] not in out
    assert out.startswith("loaded key ") and out.endswith(" for r1")
    dictionary = (d / sec.DICTIONARY).read_text()
    secrets = sec.secrets_in(d)
    cleaned = sec.redact({"log": [dictionary, (b"x " + secrets[0].encode())]}, secrets)
    assert not any(s in json.dumps(cleaned, default=bytes.decode) for s in secrets)
    assert sec.redact(42) == 42 and sec.redact(None) is None
