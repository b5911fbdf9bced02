"""Done-when "Live viewer" of issue 13: a real Foxglove WebSocket client (npm
``@foxglove/ws-protocol`` 0.8, run with node) on ``start --foxglove`` during a
mission: subscribes, decodes against the advertised schemas (and the official
foxglove.* schemas of ../shared, as validate_mcap.py does), pauses and resumes
the robots through the services, while a second client that subscribed and then
stopped reading does not delay anything."""

from __future__ import annotations

import base64
import importlib.util
import json
import os
import queue
import re
import shutil
import socket
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from executive import bus
from executive.foxglove_live import SERVICES, parse_listen, ws_url
from tests.common import SHARED, wait_until

ROOT = Path(__file__).resolve().parents[2]
CLIENT = Path(__file__).with_name("foxglove_client.js")
VALIDATOR = SHARED / "tools" / "validate_mcap.py"  # optional: without it only the official-schema check is left out
NPM_PACKAGES = ("@foxglove/ws-protocol@0.8.0", "ws@8.18.0")


def _node_modules() -> tuple[str, Path]:
    """node and a node_modules holding the client packages (npm-installed into a cache once)."""
    node, npm = shutil.which("node"), shutil.which("npm")
    if node is None or npm is None:
        pytest.skip("node/npm not installed: the live-viewer test runs the npm @foxglove/ws-protocol client")
    cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "bcov-mission" / "npm-foxglove-ws-0.8.0"
    mods = cache / "node_modules"
    if not ((mods / "@foxglove" / "ws-protocol" / "package.json").exists() and (mods / "ws" / "package.json").exists()):
        cache.mkdir(parents=True, exist_ok=True)
        r = subprocess.run([npm, "install", "--no-audit", "--no-fund", "--prefix", str(cache), *NPM_PACKAGES],
                           capture_output=True, text=True, timeout=180)
        assert r.returncode == 0, f"npm install failed: {r.stderr[-2000:]}"
    return node, mods


class StalledClient:
    """A Foxglove WebSocket client with a 4 KiB receive buffer that subscribes to the
    channels advertised until the robots' pose channels exist, then stops reading."""

    def __init__(self, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        self.sock.settimeout(10.0)
        self.sock.connect(("127.0.0.1", port))
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall((f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                           f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
                           "Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n").encode())
        self.buf = b""
        while b"\r\n\r\n" not in self.buf:
            self._recv()
        head, self.buf = self.buf.split(b"\r\n\r\n", 1)
        assert head.startswith(b"HTTP/1.1 101"), head
        self.channels: dict[str, int] = {}
        self.subs: dict[int, str] = {}

    def _recv(self) -> bool:
        data = self.sock.recv(65536)
        self.buf += data
        return bool(data)

    def _frame(self) -> tuple[int, bytes] | None:
        b = self.buf
        if len(b) < 2:
            return None
        n, off = b[1] & 0x7F, 2
        if n == 126:
            if len(b) < 4:
                return None
            n, off = struct.unpack(">H", b[2:4])[0], 4
        elif n == 127:
            if len(b) < 10:
                return None
            n, off = struct.unpack(">Q", b[2:10])[0], 10
        if len(b) < off + n:
            return None
        self.buf = b[off + n:]
        return b[0] & 0x0F, b[off:off + n]

    def _send_text(self, obj: dict) -> None:
        data, mask = json.dumps(obj).encode(), os.urandom(4)
        n = len(data)
        head = bytes([0x81]) + (bytes([0x80 | n]) if n < 126 else bytes([0x80 | 126]) + struct.pack(">H", n))
        self.sock.sendall(head + mask + bytes(c ^ mask[i % 4] for i, c in enumerate(data)))

    def subscribe_when(self, ready, deadline: float) -> None:
        """Read advertisements until ``ready(topics)``, then subscribe to every advertised channel."""
        while time.monotonic() < deadline:
            f = self._frame()
            if f is None:
                self._recv()
                continue
            op, payload = f
            if op == 1:
                msg = json.loads(payload)
                if msg.get("op") == "advertise":
                    self.channels.update({c["topic"]: c["id"] for c in msg["channels"]})
            if ready(self.channels):
                subs = [{"id": i, "channelId": cid} for i, cid in enumerate(self.channels.values())]
                self.subs = {i: t for i, t in enumerate(self.channels)}
                self._send_text({"op": "subscribe", "subscriptions": subs})
                return
        raise AssertionError(f"the channels were not advertised in time (have {sorted(self.channels)})")

    def drain(self) -> tuple[dict[str, int], bool]:
        """Read what is left: messages per topic, and whether the server closed the connection."""
        counts: dict[str, int] = {}
        closed = False
        self.sock.settimeout(0.5)
        while True:
            f = self._frame()
            if f is None:
                try:
                    if not self._recv():
                        closed = True
                        break
                except (socket.timeout, OSError):
                    break
                continue
            op, payload = f
            if op == 8:
                closed = True
                break
            if op == 2 and payload[:1] == b"\x01":
                topic = self.subs.get(struct.unpack("<I", payload[1:5])[0], "?")
                counts[topic] = counts.get(topic, 0) + 1
        self.sock.close()
        return counts, closed


def _validate(messages_path: Path) -> dict[str, int]:
    """Every saved message decodes as JSON and validates against its channel's advertised
    schema; foxglove.* ones also against the official schema (skipped without ../shared)."""
    import jsonschema

    official: dict = {}
    vm = None
    if VALIDATOR.exists():
        spec = importlib.util.spec_from_file_location("validate_mcap", VALIDATOR)
        vm = sys.modules.setdefault("validate_mcap", importlib.util.module_from_spec(spec))
        spec.loader.exec_module(vm)  # dataclasses need the module registered
        official, _ = vm.load_official_schemas(str(VALIDATOR.parent / "foxglove_schemas"))
    validators: dict = {}
    per_topic: dict[str, int] = {}
    for line in messages_path.read_text().splitlines():
        rec = json.loads(line)
        topic, name = rec["topic"], rec["schemaName"]
        assert rec["encoding"] == "json" and rec["schemaEncoding"] == "jsonschema", rec
        msg = json.loads(rec["data"], parse_constant=lambda c: pytest.fail(f"{topic}: non-standard JSON {c}"))
        if topic not in validators:
            advertised = json.loads(rec["schema"])
            checks = [jsonschema.validators.validator_for(advertised, default=jsonschema.Draft202012Validator)(advertised)]
            if name.startswith("foxglove.") and vm is not None:
                assert name in official, f"{topic}: {name} is not an official Foxglove schema"
                assert vm.strip_descriptions(advertised) == vm.strip_descriptions(official[name]), \
                    f"{topic}: the advertised {name} differs from the official schema"
                checks.append(vm.MessageValidator(official[name]).py)
            validators[topic] = checks
        for v in validators[topic]:
            errors = [e.message for e in v.iter_errors(msg)]
            assert not errors, f"{topic} ({name}): {errors[:3]}"
        per_topic[topic] = per_topic.get(topic, 0) + 1
    return per_topic


@pytest.mark.timeout(60)
def test_a_stalled_client_loses_old_messages_and_blocks_no_log_call():
    """The view's writer on a server with a 16-message backlog: 12 MB logged to a subscribed
    client that does not read all return (no blocking), and the client gets far fewer
    messages than were logged (the oldest were dropped, or the client was disconnected)."""
    import foxglove

    from executive.foxglove_live import FoxgloveWriter

    context = foxglove.Context()
    writer = FoxgloveWriter(context)
    server = foxglove.start_server(host="127.0.0.1", port=0, context=context, message_backlog_size=16)
    try:
        cid = writer.register_channel("/flood", "json", writer.register_schema("bcov.Flood", "jsonschema", b'{"type":"object"}'))
        stalled = StalledClient(server.port)
        stalled.subscribe_when(lambda ch: "/flood" in ch, deadline=time.monotonic() + 10)
        wait_until(lambda: writer._channels[cid].has_sinks(), 10, "the subscription to reach the server")
        payload = json.dumps({"pad": "x" * 4000}).encode()
        sent = 3000
        for _ in range(sent):
            writer.add_message(cid, time.time_ns(), payload, 0)
        counts, closed = stalled.drain()
    finally:
        server.stop()
    print(f"stalled client: {counts.get('/flood', 0)} of {sent} messages, disconnected: {closed}")
    assert closed or 0 < counts.get("/flood", 0) < sent, (counts, closed)


def _plan_tours(messages_path: Path) -> set[str]:
    """The /scene/plan entities the client received that draw a tour (a line of 2+ points)."""
    tours = set()
    for line in messages_path.read_text().splitlines():
        rec = json.loads(line)
        if rec["topic"] == "/scene/plan":
            tours |= {e["id"] for e in json.loads(rec["data"])["entities"]
                      if any(len(ln["points"]) >= 2 for ln in e.get("lines", []))}
    return tours


def test_parse_listen():
    assert parse_listen("8765") == ("127.0.0.1", 8765)
    assert parse_listen("0.0.0.0:9000") == ("0.0.0.0", 9000)
    assert parse_listen("[::1]:9000") == ("::1", 9000)
    assert ws_url(*parse_listen("[::1]:9000")) == "ws://[::1]:9000" and ws_url("127.0.0.1", 1) == "ws://127.0.0.1:1"
    for bad in ("", "host:", "x:99999", "abc"):
        with pytest.raises(ValueError, match="--foxglove"):
            parse_listen(bad)


@pytest.mark.timeout(120)
def test_live_viewer_on_start(tmp_path):
    node, mods = _node_modules()
    ep = f"tcp/127.0.0.1:{bus.free_port()}"
    start = subprocess.Popen([sys.executable, "-m", "executive", "start", str(ROOT / "missions" / "lone.toml"),
                              "--time-scale", "10", "--listen", ep, "--plain", "--heartbeat-timeout", "5", "--secure",
                              "--foxglove", "127.0.0.1:0"],
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT, start_new_session=True)
    lines: queue.Queue[str] = queue.Queue()
    seen: list[str] = []
    reader = threading.Thread(target=lambda: [lines.put(x) for x in start.stdout], daemon=True)  # type: ignore[union-attr]
    reader.start()
    client = None
    try:
        deadline = time.monotonic() + 60
        while not any("Foxglove view" in s for s in seen):
            assert time.monotonic() < deadline and start.poll() is None, "".join(seen)
            try:
                seen.append(lines.get(timeout=0.5))
            except queue.Empty:
                pass
        found = re.search(r"Foxglove view \(pid \d+\) on ws://127\.0\.0\.1:(\d+)", seen[-1])
        assert found, seen[-1]  # port 0: the port the view bound, from its ready line
        fox_port = int(found.group(1))
        client = subprocess.Popen([node, str(CLIENT), f"ws://127.0.0.1:{fox_port}", str(tmp_path / "messages.jsonl"), "60"],
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
                                  env={**os.environ, "NODE_PATH": str(mods)}, start_new_session=True)
        stalled = StalledClient(fox_port)
        stalled.subscribe_when(lambda ch: "/scene/robots" in ch and sum(t.endswith("/pose") for t in ch) >= 2,
                               deadline=time.monotonic() + 30)
        out, err = client.communicate(timeout=70)
        code = start.wait(timeout=40)
        seen += [lines.get_nowait() for _ in range(lines.qsize())]
        stalled_counts, stalled_closed = stalled.drain()
    finally:
        for p in (client, start):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait(10)
        reader.join(timeout=10)
        start.stdout.close()  # type: ignore[union-attr]
    assert out.strip(), f"no summary from the node client; stderr: {err[-2000:]}"
    s = json.loads(out.strip().splitlines()[-1])
    steps = "\n".join(f"{t:7.3f} {x}" for t, x in s["steps"])
    assert s["result"] == "finished", f"{s['result']}\n{steps}\n{err[-1000:]}"
    assert code == 0, "".join(seen)
    # pause / resume through the services: the robots held (no pose moved), then moved on
    assert any("pause reply: paused" in x for _, x in s["steps"]), steps
    assert s["hold_updates"] >= 3 and s["hold_max_shift"] < 1e-6, (s["hold_updates"], s["hold_max_shift"], steps)
    assert any(x.startswith("moving on") for _, x in s["steps"]), steps
    assert s["status_phase"] == "running"
    assert "robot" in s["bad_request"] and "accepted" not in s["bad_request"]
    assert any("command: Pause" in x for x in seen) and any("command: Resume" in x for x in seen), "".join(seen)
    # the stalled client slowed nothing: fresh robot updates at the pose rate all along
    lat = sorted(s["latencies_ms"])
    assert lat and lat[int(0.95 * (len(lat) - 1))] < 500, f"p95 latency {lat[int(0.95 * (len(lat) - 1))]} ms"
    assert s["robot_gaps_s"] and max(s["robot_gaps_s"]) < 1.0, max(s["robot_gaps_s"])
    # a client joining mid-mission gets the site, every robot's tour and the robots at once
    got = s["late"]["got"]
    assert set(got) == {"/scene/site", "/scene/plan", "/scene/robots"}, s["late"]
    assert {"tour/r1", "tour/r2"} <= set(got["/scene/plan"]["entities"]), got["/scene/plan"]
    assert any(e.startswith("object/") for e in got["/scene/site"]["entities"]), got["/scene/site"]
    assert all(g["after_s"] < 3.0 for g in got.values()), got
    a_robots = s["per_channel"]["/scene/robots"]
    assert sum(stalled_counts.values()) > 0, "the stalled client never subscribed"
    print(f"live viewer: /scene/robots p95 latency {lat[int(0.95 * (len(lat) - 1))]} ms, max gap "
          f"{max(s['robot_gaps_s']):.3f} s; stalled client got {sum(stalled_counts.values())} messages "
          f"({stalled_counts.get('/scene/robots', 0)} of {a_robots} /scene/robots), closed: {stalled_closed}; "
          f"subscriptions asked again after the SDK's 'Unknown channel ID': {s['resubscribed']}")
    # channels and schemas: the scene layers, /events and the raw bus channels, each valid
    per_topic = _validate(tmp_path / "messages.jsonl")
    # under --secure too (the view is the operator role): the plans (assign/*, fetched if the view
    # came up after they were sent), the control and the command records of the pause and resume
    for topic in ("/scene/site", "/scene/plan", "/scene/robots", "/events", "/tf",
                  "bcov/lone/supervisor/status", "bcov/lone/robot/r1/pose", "bcov/lone/robot/r1/tour",
                  "bcov/lone/assign/r1", "bcov/lone/assign/r2"):
        assert per_topic.get(topic, 0) >= 1, (topic, sorted(per_topic))
    for topic in ("bcov/lone/supervisor/control", "bcov/lone/supervisor/commands"):
        assert per_topic.get(topic, 0) >= 2, (topic, sorted(per_topic))
    # the plan layer shows every robot's tour as a line
    assert _plan_tours(tmp_path / "messages.jsonl") >= {"tour/r1", "tour/r2"}
    assert set(SERVICES) == {"status", "pause", "resume", "replan", "ignore", "robot_add", "robot_remove", "abort"}


def test_view_bad_input_is_one_line_and_exit_2(tmp_path):
    from typer.testing import CliRunner

    from executive.cli import app

    runner = CliRunner()
    r = runner.invoke(app, ["view", "--foxglove", "abc"])
    assert r.exit_code == 2 and "--foxglove 'abc'" in r.output and "Traceback" not in r.output
    r = runner.invoke(app, ["view", "--mission", str(tmp_path / "none.toml")])
    assert r.exit_code == 2 and "none.toml" in r.output
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        r = runner.invoke(app, ["view", "--foxglove", f"127.0.0.1:{port}", "--connect", f"tcp/127.0.0.1:{bus.free_port()}"])
    assert r.exit_code == 2 and f"cannot serve Foxglove on 127.0.0.1:{port}" in r.output, r.output
