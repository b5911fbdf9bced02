"""Robots that discover objects (issue 13 pt 3, done-when "Discovery"): Detection messages through
the supervisor shell, and `start --world` on the shipped world file end to end."""

from __future__ import annotations

import subprocess

from executive import bus
from executive.messages import Detection, encode
from executive.supervisor import Supervisor, SupervisorConfig
from planner.discovery import outline
from planner.mission import Circle, SiteObject, load, load_objects
from tests.executive.procs import MISSIONS, ROOT, cli, kill_all


def _detection_sample(sup, robot, obj):
    key = sup.ks.robot(robot, "detection")
    return sup.sample_event("detection", key, encode(Detection(robot=robot, object_id=obj.id, outline=outline(obj), x=0.0, y=0.0)), sup.now())


def test_supervisor_refuses_an_overlapping_detection_counts_it_and_adds_a_good_one_once():
    from planner import mission_core as core

    sup = Supervisor(SupervisorConfig(mission=str(MISSIONS / "sparse.toml"), robots=2))
    sup.load()
    sup.initial_plan()
    for n in ("r1", "r2"):
        sup.apply(core.Joined(t=sup.now(), robot=n))
        sup.apply(core.Beat(t=sup.now(), robot=n, state="driving", plan_seq=1))
    seq = sup.plan_seq
    shed = next(o for o in sup.mission.objects if o.id == "west-shed")
    x0, y0 = shed.polygon[0]
    bad = SiteObject(id="ghost", circle=Circle((x0, y0), 3.0))  # straddles the shed's corner
    ev = _detection_sample(sup, "r1", bad)
    assert isinstance(ev, core.AddObjects) and ev.detected_by == "r1"
    sup.apply(ev)
    st = sup.status()
    assert st.phase == "running" and sup.plan_seq == seq and st.dropped.get("detection_refused") == 1
    assert "ghost" not in {o.id for o in sup.core.mission.objects}
    good = load_objects(MISSIONS / "sparse-world.toml", sup.mission)[0]
    for robot in ("r1", "r2", "r1"):
        sup.apply(_detection_sample(sup, robot, good))
    st = sup.status()
    assert sup.plan_seq == seq + 1 and [o.id for o in sup.core.mission.objects].count(good.id) == 1
    assert st.dropped.get("detection_duplicate") == 2 and st.dropped.get("detection_refused") == 1
    # the graph served to the agents holds the object and says the sensor range
    from executive.messages import decode

    g, _ = decode("graph", sup.graph_bytes)
    assert good.id in {o.id for o in g.objects} and g.r_max == sup.mission.sensor.r_max
    # a detection from a robot that is not a member is a dropped message
    assert _detection_sample(sup, "r9", good) is None and sup.drops.counts["unknown_robot"] == 1


def test_start_with_the_shipped_world_discovers_both_hidden_objects_and_covers_every_world_object(tmp_path):
    """Done-when "Discovery": `start missions/sparse.toml --world missions/sparse-world.toml`
    discovers the two hidden objects mid-mission, revises, and the recorded driven paths inspect
    every object of the world (mission's and hidden ones) at 100%, entering none."""
    from executive.log_tools import check_log, driven_paths, read_log, typed_messages
    from executive.messages import MissionEvent
    from planner.coverage import coverage

    mission = load(MISSIONS / "sparse.toml")
    world = load_objects(MISSIONS / "sparse-world.toml", mission)
    ep = f"tcp/127.0.0.1:{bus.free_port()}"
    log = tmp_path / "run.mcap"
    p = subprocess.Popen(cli("start", str(MISSIONS / "sparse.toml"), "--world", str(MISSIONS / "sparse-world.toml"), "--time-scale", "20",
                             "--heartbeat-timeout", "5", "--listen", ep, "--log", str(log), "--plain"),
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT, start_new_session=True)
    try:
        out, _ = p.communicate(timeout=240)
    finally:
        kill_all([p], interrupt=30)
    assert p.returncode == 0, out
    assert "coverage 100.0%" in out, out
    rec = read_log(str(log))
    events = [e for _, e in typed_messages(rec, MissionEvent)]
    kinds = [e.kind for e in events]
    detected = [e for e in events if e.kind == "detected"]
    assert {e.detail.split(":")[0] for e in detected} == {o.id for o in world}, kinds
    # mid-mission: after the initial plan and the robots joined, before the end; each revised the plan
    for e in detected:
        i = events.index(e)
        assert "joined" in kinds[:i] and "finished" in kinds[i:]
        assert e.plan_seq >= 2
    assert not [e for e in events if e.kind in ("detection_refused", "planner_error", "lost")], kinds
    paths = [pth.waypoints for pth in driven_paths(rec)]
    rep = coverage(list(mission.objects) + world, mission.sensor, paths)
    assert rep.overall_pct == 100.0, {k: v for k, v in rep.per_object.items() if v < 100.0}
    assert all(rep.per_object[o.id] == 100.0 for o in world)
    assert not rep.intrusions, rep.intrusions
    assert check_log(rec).ok  # the recorded detections replay through the core to the same state


def test_a_bad_world_file_is_one_line_and_exit_2(tmp_path):
    """The world is checked like add-object objects against the mission, before anything starts."""
    bad = tmp_path / "world.toml"
    bad.write_text('[[objects]]\nid = "bad"\ncircle = { center = [26.0, 30.0], radius = 3.0 }\n')
    for cmd in ("start", "simulate"):
        r = subprocess.run(cli(cmd, str(MISSIONS / "sparse.toml"), "--world", str(bad)), capture_output=True, text=True, cwd=ROOT, timeout=60)
        assert r.returncode == 2, (cmd, r.stdout, r.stderr)
        assert r.stderr.strip() == f"error: {bad}: objects 'west-tank' and 'bad' overlap", (cmd, r.stderr)
