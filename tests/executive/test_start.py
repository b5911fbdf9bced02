"""`bcov-mission start`: done-when 1 of issue 5, and Ctrl-C leaves no process behind."""

from __future__ import annotations

import os
import re
import signal
import subprocess

from executive import bus
from tests.executive.procs import MISSIONS, ROOT, Observer, cli, kill_all
from tests.executive.test_live_equals_plan import check_live_equals_plan, plan_json_tours


def _pids(line: str) -> list[int]:
    m = re.search(r"pids ([\d, ]+);", line)
    assert m, line
    return [int(x) for x in m.group(1).split(",")]


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie is not running: reaped or not, it is gone
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split()[2] != "Z"
    except OSError:
        return False


def test_start_sparse_three_robots_full_coverage(tmp_path):
    from planner.coverage import coverage
    from planner.graph import build_graph
    from planner.mission import load

    port = bus.free_port()
    ep = f"tcp/127.0.0.1:{port}"
    mission = load(MISSIONS / "sparse.toml")
    log = tmp_path / "run.mcap"
    p = subprocess.Popen(cli("start", str(MISSIONS / "sparse.toml"), "--robots", "3", "--time-scale", "50", "--listen", ep,
                             "--log", str(log), "--method", "paper"),
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT, start_new_session=True)
    obs = None
    try:
        obs = Observer(ep, mission.name)
        out, _ = p.communicate(timeout=120)
        assert p.returncode == 0, out
        lines = out.splitlines()
        # not a TTY: plain event lines, then the summary
        assert any("finished" in ln for ln in lines), out
        assert "coverage 100.0%" in out
        pids = _pids(lines[0])
        assert len(pids) == 4  # supervisor + 3 agents, each its own process
        assert len(set(pids)) == 4 and os.getpid() not in pids
        assert not any(_alive(x) for x in pids)
        graph = build_graph(mission, graph="paper")  # start --method paper runs on the paper's graph
        robots = {pr.robot for pr in obs.progress}
        assert robots == {"r1", "r2", "r3"}
        rep = coverage(mission.objects, mission.sensor, obs.driven_paths(graph))
        assert rep.overall_pct >= 99.9, rep.per_object
        assert not rep.intrusions
        # every robot ended at the depot
        depot = graph.vertices[graph.depot]
        for pose in obs.poses.values():
            assert abs(pose.x - depot.x) < 1e-6 and abs(pose.y - depot.y) < 1e-6, pose
        # agents leaving a finished mission are not losses (no replan, no "lost" event)
        kinds = [(ev.kind, ev.robot) for ev in obs.events]
        assert not [k for k in kinds if k[0] == "lost"], kinds
        assert any(k[0] == "left" for k in kinds), kinds
        # --log: the recorder was ready before the agents started, so the log holds every
        # robot's first tour (plan_seq 1), a pose at the depot and its "joined" event
        _check_log_has_the_start(log, mission.name, depot)
        assert "recorder (pid" in lines[0] and "ready" in lines[0], lines[0]
        check_live_equals_plan(log, plan_json_tours(MISSIONS / "sparse.toml", "paper"), "paper")
    finally:
        if obs is not None:
            obs.close()
        kill_all([p], interrupt=30)


def test_start_ctrl_c_stops_every_child(tmp_path):
    port = bus.free_port()
    ep = f"tcp/127.0.0.1:{port}"
    p = subprocess.Popen(cli("start", str(MISSIONS / "sparse.toml"), "--robots", "2", "--time-scale", "1", "--listen", ep),
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT, start_new_session=True)
    try:
        first = p.stdout.readline()
        pids = _pids(first)
        assert all(_alive(x) for x in pids)
        p.send_signal(signal.SIGINT)
        out, _ = p.communicate(timeout=60)
        assert p.returncode == 130, first + out
        assert "interrupted" in out
        assert not any(_alive(x) for x in pids), [x for x in pids if _alive(x)]
    finally:
        kill_all([p], interrupt=30)


def test_start_robot_add_spawns_and_no_robot_left_fails_with_summary(tmp_path):
    port = bus.free_port()
    ep = f"tcp/127.0.0.1:{port}"
    p = subprocess.Popen(cli("start", str(MISSIONS / "lone.toml"), "--robots", "1", "--time-scale", "2", "--listen", ep),
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT, start_new_session=True)
    lines: list[str] = []

    def read_until(pred) -> str:
        while True:
            line = p.stdout.readline()
            assert line, "".join(lines)
            lines.append(line)
            if pred(line):
                return line

    try:
        pids = _pids(read_until(lambda ln: "pids" in ln))
        add = subprocess.run(cli("robot", "add", "1", "--connect", ep), capture_output=True, text=True, cwd=ROOT, timeout=60)
        assert add.returncode == 0, add.stdout + add.stderr
        assert "r2" in add.stdout
        spawned = read_until(lambda ln: "spawned r2" in ln)
        r2 = int(re.search(r"pid (\d+)", spawned).group(1))
        read_until(lambda ln: "joined r2" in ln)
        read_until(lambda ln: "replanned" in ln and "r2" in ln)
        for pid in (pids[1], r2):
            os.kill(pid, signal.SIGKILL)
        out, _ = p.communicate(timeout=60)
        out = "".join(lines) + out
        assert p.returncode == 1, out
        assert "failed" in out and "no robot left" in out
        assert re.search(r"uninspected objects: \S+", out), out
        assert not any(_alive(x) for x in pids + [r2])
    finally:
        kill_all([p], interrupt=30)


def _check_log_has_the_start(path, mission_name: str, depot) -> None:
    from executive.log_tools import read_log
    from executive.messages import decode

    ks = bus.KeySpace(mission_name)
    first_tour: dict[str, int] = {}
    first_pose: dict[str, object] = {}
    joined: set[str] = set()
    for lm in read_log(str(path)).messages:
        parsed = ks.parse(lm.topic)
        if parsed is None:
            continue
        channel = parsed[2]
        if channel in ("tour", "pose"):
            msg, _ = decode(channel, lm.data)
            if msg is None:
                continue
            if channel == "tour":
                first_tour.setdefault(msg.robot, msg.plan_seq)
            else:
                first_pose.setdefault(msg.robot, msg)
        elif lm.topic == ks.events:
            ev, _ = decode("events", lm.data)
            if ev is not None and ev.kind == "joined":
                joined.add(ev.robot)
    robots = {"r1", "r2", "r3"}
    assert first_tour == {r: 1 for r in robots}, first_tour
    assert set(first_pose) == robots, first_pose
    for pose in first_pose.values():
        assert abs(pose.x - depot.x) < 1e-6 and abs(pose.y - depot.y) < 1e-6, pose
    assert joined == robots, joined


def test_the_supervisors_start_up_fails_only_after_a_quiet_startup_timeout():
    """``start`` waits for the supervisor as long as its set-up phases keep ending (a 1,000-object
    site builds its graph and shortest paths for over 30 s before its router is up, and ``start``
    used to give up at 30 s), and gives up once none has ended for ``startup_timeout``."""
    from executive.start import QuietDeadline

    now = [0.0]
    ended = []  # phases that end at the next check
    d = QuietDeadline(30.0, lambda: ended.pop() if ended else 0, clock=lambda: now[0])
    for t in (10.0, 25.0, 29.0):
        now[0] = t
        assert not d.expired()
    ended.append(1)  # a phase ends at 29.5 s: 30 s more
    now[0] = 29.5
    assert not d.expired()
    for t in (45.0, 59.5):
        now[0] = t
        assert not d.expired()
    now[0] = 59.6
    assert d.expired()  # 30.1 s without a finished phase
