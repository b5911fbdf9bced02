"""Done-when 5 of issue 5: operator commands mid-mission, against real processes."""

from __future__ import annotations

import math
import subprocess

import msgspec

from executive import bus
from executive.messages import Abort, AddObject, Ignore, MissionStatus, Pause, Replan, Resume, RobotAdd, RobotRemove, Status
from executive.operator import send_command
from tests.executive.procs import ROOT, MissionRun, cli


def _cmd(run, cmd):
    return send_command(cmd, connect=[run.endpoint], mission=run.mission.name, timeout=10)


def _finishes(obs, robot, n):
    return sum(1 for p in obs.progress if p.robot == robot and p.event == "finish") >= n


def test_pause_resume_replan_remove_add_ignore(tmp_path):
    with MissionRun(tmp_path) as run:
        obs = run.obs
        obs.wait_for(lambda: _finishes(obs, "r1", 2), 60, "r1 driving")

        # the CLI: status --json parses as a MissionStatus, the table names every robot
        out = subprocess.run(cli("status", "--json", "--connect", run.endpoint), capture_output=True, text=True, cwd=ROOT, timeout=60)
        assert out.returncode == 0, out.stderr
        status = msgspec.json.decode(out.stdout, type=MissionStatus)
        assert status.phase == "running" and [r.robot for r in status.robots] == ["r1", "r2", "r3"]

        # pause: every robot holds position (poses keep coming, positions do not change)
        rep = _cmd(run, Pause())
        assert rep.ok and rep.status.phase == "paused"
        obs.wait_for(lambda: all(p.state in ("holding", "home") for p in obs.poses.values()) and len(obs.poses) == 3, 10, "robots holding")
        held = {r: (p.x, p.y, p.stamp) for r, p in obs.poses.items()}
        obs.wait_for(lambda: all(obs.poses[r].stamp > held[r][2] + 0.3 for r in held), 10, "poses while holding")
        for r, (x, y, _) in held.items():
            assert math.hypot(obs.poses[r].x - x, obs.poses[r].y - y) < 1e-9, r
        _a_late_recorder_logs_and_draws_every_tour_in_force(run, tmp_path / "late.mcap")  # while held
        rep = _cmd(run, Resume())
        assert rep.ok and rep.status.phase == "running"
        obs.wait_for(lambda: any(math.hypot(obs.poses[r].x - held[r][0], obs.poses[r].y - held[r][1]) > 1e-6 for r in held), 10, "robots moving again")

        # replan: a new plan_seq, every member gets it
        seq = _cmd(run, Status()).status.plan_seq
        rep = _cmd(run, Replan())
        assert rep.ok and rep.status.plan_seq == seq + 1
        obs.wait_for(lambda: {a.robot for a in obs.assignments if a.plan_seq == seq + 1} == {"r1", "r2", "r3"}, 10, "replan assignments")

        # ignore: the object's edges are no longer required (east-3: in the cover graph east-2, between
        # east-1 and east-3, is inspected from their S_min pieces and has no edge of its own)
        before = _cmd(run, Status()).status.required
        rep = _cmd(run, Ignore(ids=["east-3"]))
        assert rep.ok, rep.message
        assert rep.status.required < before and rep.status.ignored == ["east-3"]
        bad = _cmd(run, Ignore(ids=["no-such-object"]))
        assert not bad.ok and "no-such-object" in bad.message

        # robot remove: r2 is retasked home, the others take its edges
        rep = _cmd(run, RobotRemove(robot="r2"))
        assert rep.ok, rep.message
        seq = rep.status.plan_seq
        a2 = [a for a in obs.assignments if a.robot == "r2" and a.plan_seq == seq]
        obs.wait_for(lambda: [a for a in obs.assignments if a.robot == "r2" and a.plan_seq == seq], 10, "r2 stand-down")
        a2 = [a for a in obs.assignments if a.robot == "r2" and a.plan_seq == seq][0]
        assert not a2.active and a2.edges == []
        assert not _cmd(run, RobotRemove(robot="r2")).ok

        # robot add: outside `start` the supervisor names the new robot and accepts it when it joins
        rep = _cmd(run, RobotAdd(count=1))
        assert rep.ok
        spawn = obs.wait_for(lambda: obs.event("spawn"), 10, "spawn event")
        assert spawn.robots == ["r4"]
        run.start_agent("r4", discover=True)  # no --mission: found from the supervisor's token
        obs.wait_for(lambda: obs.event("joined", "r4"), 20, "r4 joined")
        obs.wait_for(lambda: [a for a in obs.assignments if a.robot == "r4" and a.active], 10, "r4 assignment")

        st = run.wait_end(90)
        assert st.phase == "finished", run.logs()
        assert st.coverage == 1.0
        # r2 drove nothing after its stand-down except its way home; r4 took part
        robots = {r.robot: r for r in st.robots}
        assert robots["r2"].state == "removed"
        assert "east-3" not in st.uninspected_objects



def test_add_object_mid_mission(tmp_path):
    from planner.coverage import coverage
    from planner.mission import loads_objects

    obj_file = tmp_path / "new.toml"
    obj_file.write_text('[[objects]]\nid = "new-tank"\ncircle = { center = [120.0, 10.0], radius = 6.0 }\n')
    with MissionRun(tmp_path) as run:
        obs = run.obs
        obs.wait_for(lambda: _finishes(obs, "r1", 2), 60, "r1 driving")
        digest = obs.status.graph_digest
        out = subprocess.run(cli("add-object", str(obj_file), "--connect", run.endpoint), capture_output=True, text=True, cwd=ROOT, timeout=60)
        assert out.returncode == 0, out.stdout + out.stderr
        assert "new-tank" in out.stdout
        st = run.wait_end(90)
        assert st.phase == "finished", run.logs()
        assert st.graph_digest != digest
        assert st.coverage == 1.0
        # the tours driven after the change inspect the new object completely
        new = loads_objects(obj_file.read_text())
        seq = min(a.plan_seq for a in obs.assignments if a.graph_digest == st.graph_digest)
        paths = [list(t.waypoints) for t in obs.tours if t.plan_seq >= seq and len(t.waypoints) >= 2]
        rep = coverage(new, run.mission.sensor, paths)
        assert rep.overall_pct >= 99.9, rep.per_object
        assert not rep.intrusions  # no tour after the change drives into the new object
        # a second add of the same id is refused with a clear message
        again = _cmd(run, AddObject(objects=new))
        assert not again.ok


def test_abort_returns_everyone_home(tmp_path):
    with MissionRun(tmp_path) as run:
        obs = run.obs
        obs.wait_for(lambda: _finishes(obs, "r1", 2), 60, "r1 driving")
        rep = _cmd(run, Abort())
        assert rep.ok
        st = run.wait_end(60)
        assert st.phase == "aborted"
        assert st.coverage < 1.0 and st.uninspected_objects
        # commands after the end are refused (asked at once: the supervisor lingers only 1 s after the
        # end, less than the robots may take to drive home)
        assert not _cmd(run, Replan()).ok
        depot = run.graph().vertices[run.graph().depot]
        obs.wait_for(lambda: all(p.state == "home" for p in obs.poses.values()), 10, "robots home")
        for p in obs.poses.values():
            assert math.hypot(p.x - depot.x, p.y - depot.y) < 1e-6


def _a_late_recorder_logs_and_draws_every_tour_in_force(run, out) -> None:
    """Every robot published its tour (once, at adoption) before this recorder started: it asks
    each robot whose token it sees for its tour (agents answer with their last TourReport), so the
    log holds the tours in force and /scene/plan draws one line per robot (a late view too)."""
    import json

    from executive.log_tools import read_log, typed_messages
    from executive.messages import TourReport
    from executive.recorder import SCENE_PLAN
    from tests.executive.recorder_support import running_recorder

    robots = sorted(run.agents)
    in_force = {r: max((t for t in run.obs.tours if t.robot == r), key=lambda t: t.plan_seq) for r in robots}
    with running_recorder(out, run.endpoint) as rec:
        run.obs.wait_for(lambda: set(rec._tours) >= set(robots), 20, "the late recorder's tours")
    log = read_log(str(out))
    logged = {t.robot: t for _, t in typed_messages(log, TourReport)}
    assert set(logged) == set(robots), sorted(logged)
    for r in robots:
        assert (logged[r].plan_seq, logged[r].length, logged[r].waypoints) == \
            (in_force[r].plan_seq, in_force[r].length, in_force[r].waypoints), r
    drawn = {e["id"] for lm in log.messages if lm.topic == SCENE_PLAN for e in json.loads(lm.data)["entities"]
             if len(e["lines"]) == 1 and len(e["lines"][0]["points"]) >= 2}
    assert drawn == {f"tour/{r}" for r in robots}, drawn


def test_command_without_supervisor_fails_clearly():
    port = bus.free_port()
    out = subprocess.run(cli("pause", "--connect", f"tcp/127.0.0.1:{port}", "--mission", "sparse"), capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert out.returncode == 1
    assert "error:" in out.stderr and "Traceback" not in out.stderr
