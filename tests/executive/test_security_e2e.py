"""A secured mission end to end, with real processes on tcp/127.0.0.1 free ports:
supervisor (router with auth + ACL), three agents, the recorder, an operator
command, and an impostor authenticated as r1 that tries to act as r2, forge an
assignment and abort the mission.  Needs the security integration in the CLI
(``--credentials``, ``start --secure``); skipped until it is applied."""

from __future__ import annotations

import re
import signal
import subprocess
import sys
import threading
from pathlib import Path

import msgspec
import pytest
import zenoh

from executive import messages as m
from executive import security as sec
from executive.bus import KeySpace, free_port
from tests.common import open_session, wait_until
from tests.executive.recorder_support import validate_strict

ROOT = Path(__file__).resolve().parents[2]
MISSION = ROOT / "missions" / "sparse.toml"
IMPOSTOR_STAMP = 12345.5  # marks every forged message

try:
    from executive.start import StartConfig

    _INTEGRATED = "secure" in StartConfig.__dataclass_fields__
except ImportError:  # pragma: no cover - executive not there yet
    _INTEGRATED = False

pytestmark = pytest.mark.skipif(not _INTEGRATED, reason="security integration (start --secure, --credentials) not applied")


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "executive", *args]


class Procs:
    def __init__(self, logdir: Path) -> None:
        self.logdir = logdir
        self.procs: dict[str, subprocess.Popen] = {}

    def spawn(self, name: str, argv: list[str]) -> subprocess.Popen:
        out = open(self.logdir / f"{name}.log", "wb")
        p = subprocess.Popen(argv, cwd=ROOT, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                             start_new_session=True)
        out.close()
        self.procs[name] = p
        return p

    def stop_all(self) -> None:
        for name, p in self.procs.items():
            if p.poll() is None:
                p.send_signal(signal.SIGINT if name == "recorder" else signal.SIGTERM)
        for p in self.procs.values():
            try:
                p.wait(15)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(5)


def _mcap_plain_bytes(path: Path) -> bytes:
    """Every message payload and metadata record of an MCAP file, decompressed (chunks are zstd)."""
    from mcap.reader import make_reader

    parts: list[bytes] = []
    with open(path, "rb") as f:
        reader = make_reader(f)
        for _schema, channel, message in reader.iter_messages():
            parts += [channel.topic.encode(), bytes(message.data)]
        f.seek(0)
        for meta in make_reader(f).iter_metadata():
            parts += [meta.name.encode()] + [f"{k}={v}".encode() for k, v in meta.metadata.items()]
    return b"\n".join(parts)


_GENERIC_SECRET = re.compile(rb'(BEGIN [A-Z ]*PRIVATE KEY-----|"password"\s*:\s*"(?!(?:\*\*\*|<redacted>)")[^"]+")')


def _scan_for_secrets(paths: list[Path], texts: list[str], secrets: list[str]) -> list[str]:
    """Known secrets (or, with none given, anything that looks like a password value or a private key)."""
    leaks = []
    for path in paths:
        data = path.read_bytes()
        if path.suffix == ".mcap":
            data += _mcap_plain_bytes(path)
        if not secrets and _GENERIC_SECRET.search(data):
            leaks.append(f"{path.name}: {_GENERIC_SECRET.search(data).group(0)[:20]!r}")
        leaks += [f"{path.name}: {s[:6]}..." for s in secrets if s.encode() in data]
    for i, text in enumerate(texts):
        leaks += [f"output {i}: {s[:6]}..." for s in secrets if s in text]
        if not secrets and _GENERIC_SECRET.search(text.encode()):
            leaks.append(f"output {i}: looks like a secret")
    return leaks


SECURE_ROBOTS = ("r1", "r2", "r3")
PLAIN_LOG_CHANNELS = {
    *(f"bcov/sparse/robot/{r}/{ch}" for r in SECURE_ROBOTS for ch in ("heartbeat", "pose", "progress", "tour")),
    *(f"bcov/sparse/assign/{r}" for r in SECURE_ROBOTS),
    *(f"bcov/sparse/supervisor/{ch}" for ch in ("graph", "status", "events", "core", "commands", "control")),
    "/scene/site", "/scene/plan", "/scene/robots", "/events", "/tf", "/liveliness", "/recorder/stats",
}
"""What the recorder of a plain ``start missions/sparse.toml --robots 3`` with a pause and a resume
writes (measured): a secure run must record the same channels."""


def test_start_secure_records_what_a_plain_run_does(tmp_path):
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    log = tmp_path / "secure.mcap"
    start = subprocess.Popen(
        _cli("start", str(MISSION), "--robots", "3", "--time-scale", "50", "--plain", "--secure",
             "--listen", endpoint, "--log", str(log)),
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True,
    )
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(start.stdout), daemon=True)  # type: ignore[arg-type]
    reader.start()
    try:
        def printed_credentials() -> str | None:
            assert start.poll() is None, "".join(lines)
            found = [re.search(r"status --credentials (\S+)\)", x) for x in list(lines)]
            # every robot joined before the pause: one joining during it is sent the hold again
            # (planner.mission_core._hold_if_paused), a third control message
            joined = all(any(f"joined {r}" in x for x in list(lines)) for r in SECURE_ROBOTS)
            return next((f.group(1) for f in found if f), None) if joined else None

        wait_until(printed_credentials, 90, lambda: "".join(lines), every=0.05)
        creds = printed_credentials()
        # The operator commands a secure run through the printed credentials folder (in-process:
        # the CLI's `--credentials DIR` is run by the test below and the README test).
        with zenoh.open(sec.config_for("operator", creds)) as operator:
            ks = KeySpace("sparse")
            for cmd, expect in ((m.Pause(), "paused"), (m.Resume(), "resumed")):
                reply = _operator_command(operator, ks, cmd)
                assert reply.ok and reply.message.startswith(expect), reply
        code = start.wait(timeout=120)
    finally:
        if start.poll() is None:
            start.kill()
            start.wait(10)
        reader.join(timeout=10)
        start.stdout.close()  # type: ignore[union-attr]
    out = "".join(lines)
    assert code == 0, out[-3000:]
    assert "coverage 100.0%" in out
    # The agents confirmed the end with the supervisor (a robot may ask the status key, not command)
    # and left while it was up: their "left" events are in the output and the log, as in a plain run.
    assert all(f"left {r}: mission finished" in out for r in SECURE_ROBOTS), out[-3000:]
    from executive.log_tools import check_log, log_info, read_log

    recorded = read_log(str(log))
    info = log_info(recorded)
    assert info.coverage_status == pytest.approx(1.0)  # a fraction in MissionStatus
    assert set(info.channels) == PLAIN_LOG_CHANNELS, set(info.channels) ^ PLAIN_LOG_CHANNELS
    assert info.channels["bcov/sparse/supervisor/control"] == 2 and info.channels["bcov/sparse/supervisor/commands"] == 2
    assert info.events.get("left") == len(SECURE_ROBOTS) and info.events.get("joined") == len(SECURE_ROBOTS), info.events
    assert info.events.get("finished") == 1, info.events
    # `log check` replays the mission core's records against the recorded assignments.
    checked = check_log(recorded)
    assert checked.ok and checked.assignments == len(SECURE_ROBOTS), checked
    # its credentials were temporary: nothing in the log or the output looks like a password or a key
    assert _scan_for_secrets([log], [out], []) == []
    strict = validate_strict(log)  # last: skips when ../shared is absent
    assert strict.returncode == 0, strict.stdout[-3000:] + strict.stderr[-2000:]


def _operator_command(session, ks: KeySpace, cmd) -> m.Reply:
    replies = [m.decode("reply", r.ok.payload.to_bytes())[0] for r in session.get(ks.command, payload=m.encode(cmd), timeout=10.0) if r.ok]
    assert replies and replies[0] is not None, f"no reply to {cmd}"
    return replies[0]


def _recorded_topics(path: Path) -> set[str]:
    """The topics of the messages in ``path`` so far (the recorder flushes a chunk every 0.5 s)."""
    from executive.log_tools import LogFileError, read_log

    try:
        return {lm.topic for lm in read_log(str(path), allow_incomplete=True).messages}
    except LogFileError:  # not even a header yet
        return set()


def test_impostor_r1_cannot_act_as_r2_or_command(tmp_path):
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    creds = tmp_path / "creds"
    sec.generate("sparse", 3, creds, listen=[endpoint], connect=[endpoint])
    secrets = sec.secrets_in(creds)
    log = tmp_path / "mission.mcap"
    procs = Procs(tmp_path)
    ks = KeySpace("sparse")
    outputs: list[str] = []
    sessions: list = []  # closed in `finally`: an open session left at exit can hang the interpreter
    try:
        procs.spawn("supervisor", _cli("supervisor", str(MISSION), "--robots", "3", "--credentials", str(creds),
                                       "--listen", endpoint))
        # Watch the mission as the operator role (read-only plus commands).
        watcher = open_session(sec.config_for("operator", creds), 30)
        sessions.append(watcher)
        statuses: list = []
        finished = threading.Event()

        def on_status(sample) -> None:
            st, _ = m.decode("status", sample.payload.to_bytes())
            if st is not None:
                statuses.append(st)
                if st.phase in ("finished", "aborted", "failed"):
                    finished.set()

        sub = watcher.declare_subscriber(ks.status, on_status)
        procs.spawn("recorder", _cli("record", "--credentials", str(creds), "--mission", str(MISSION), "-o", str(log)))
        for robot in ("r1", "r2", "r3"):
            procs.spawn(robot, _cli("agent", robot, "--credentials", str(creds), "--mission", "sparse",
                                    "--time-scale", "50"))
        def going() -> bool:
            assert not finished.is_set(), "the mission finished before it was seen going"
            return bool(statuses) and any(r.done > 0 for r in statuses[-1].robots)

        wait_until(going, 60, "the mission to get going", every=0.1)

        # A recorder started late (the plan was published before it subscribed) still logs every
        # robot's assignment in force: it fetches them (the recorder role may query assign/*).  The
        # robots hold meanwhile, so their tokens (which trigger the fetch) outlive its start-up, and
        # the mission cannot finish (and its router go) before the impostor and the commands below.
        assert _operator_command(watcher, ks, m.Pause()).ok
        late_log = tmp_path / "late.mcap"
        procs.spawn("late-recorder", _cli("record", "--credentials", str(creds), "--mission", str(MISSION),
                                          "-o", str(late_log)))
        late_keys = {ks.assign(r) for r in ("r1", "r2", "r3")}
        def late_has_plan() -> bool:
            assert procs.procs["late-recorder"].poll() is None, "the late recorder died"
            return late_log.exists() and late_keys <= _recorded_topics(late_log)

        wait_until(late_has_plan, 60, "the late recorder to log the plan (it lacks it)", every=0.2)

        # The impostor: authenticated as r1, acting as r2 and as the supervisor/operator.
        imp = zenoh.open(sec.config_for("r1", creds))
        sessions.append(imp)
        required = list(range(200))
        forged = [
            (ks.progress("r2"), m.Progress(robot="r2", plan_seq=1, tour_index=999, edge=0, fraction=1.0, x=0.0, y=0.0,
                                           event="finish", edges_done=required, stamp=IMPOSTOR_STAMP)),
            (ks.heartbeat("r2"), m.Heartbeat(robot="r2", seq=10**6, state="home", plan_seq=99, stamp=IMPOSTOR_STAMP)),
            (ks.assign("r2"), m.Assignment(plan_seq=99, robot="r2", edges=[], start_vertex=0, end_vertex=0,
                                           graph_digest="forged", stamp=IMPOSTOR_STAMP)),
            (ks.supervisor("status"), statuses[-1].__class__(**{**msgspec.structs.asdict(statuses[-1]),
                                                                 "phase": "aborted", "stamp": IMPOSTOR_STAMP})),
        ]
        token = imp.liveliness().declare_token(ks.alive("r2"))
        for key, msg in forged:
            imp.put(key, m.encode(msg))
        abort_replies = [r for r in imp.get(ks.command, payload=m.encode(m.Abort()), timeout=2.0) if r.ok]
        assert abort_replies == []
        # The operator can command: a status query is answered.
        status = subprocess.run(_cli("status", "--credentials", str(creds), "--connect", endpoint, "--mission", "sparse"),
                                cwd=ROOT, capture_output=True, text=True, timeout=60)
        outputs += [status.stdout, status.stderr]
        assert status.returncode == 0, status.stderr
        assert status.stdout.startswith("ok: ")
        # A robot's credentials cannot command (no reply: exit 1).
        as_robot = subprocess.run(_cli("status", "--zenoh-config", str(creds / "r3.json5"), "--mission", "sparse",
                                       "--connect", endpoint), cwd=ROOT, capture_output=True, text=True, timeout=60)
        outputs += [as_robot.stdout, as_robot.stderr]
        assert as_robot.returncode == 1 and "no reply" in as_robot.stderr, (as_robot.returncode, as_robot.stdout, as_robot.stderr)

        assert _operator_command(watcher, ks, m.Resume()).ok
        assert finished.wait(120), "mission did not finish"
        token.undeclare()
        final = statuses[-1]
        assert final.phase == "finished" and final.inspected == final.required
        assert all(st.stamp != IMPOSTOR_STAMP for st in statuses)
        # r2's state and the plan are unchanged: the supervisor never held the forged heartbeat's
        # plan_seq for r2, and no revision happened (no loss, no forged join)
        assert not [r for st in statuses for r in st.robots if r.robot == "r2" and r.plan_seq == 99]
        assert final.plan_seq == 1, final
        sub.undeclare()
    finally:
        for s in sessions:
            s.close()
        procs.stop_all()
    from executive.log_tools import log_info, read_log

    recorded = read_log(str(log))
    late = read_log(str(late_log))
    forged_in_log = [lm.topic for log_ in (recorded, late) for lm in log_.messages if b"12345.5" in lm.data]
    assert forged_in_log == []
    info = log_info(recorded)
    assert info.phase == "finished"
    assert info.coverage_recomputed == pytest.approx(1.0, abs=1e-4)  # a fraction, from the driven paths
    # No password or private key in any log, MCAP or output of the run.
    files = [log, late_log, *sorted(tmp_path.glob("*.log"))]
    assert _scan_for_secrets(files, outputs, secrets) == []
