"""`bcov-mission log check` (issue 11, replay check): a recorded mission with an ignore, an
add-object and a killed agent is re-derived from its event log through the mission core."""

from __future__ import annotations

import dataclasses
import signal
import subprocess

import pytest
from typer.testing import CliRunner

from executive import bus
from executive.cli import app
from executive.log_tools import check_log, read_log
from executive.messages import AddObject, Ignore
from executive.operator import send_command
from planner.mission import Circle, SiteObject, load
from tests.executive.procs import MISSIONS, ROOT, Observer, cli, kill_all

runner = CliRunner()


def _finished(obs, n):
    return sum(1 for p in obs.progress if p.event == "finish") >= n


@pytest.fixture(scope="module")
def eventful_log(tmp_path_factory):
    """`start --log` on sparse: ignore east-2, add an object, SIGKILL r3, to the end."""
    import re

    tmp = tmp_path_factory.mktemp("log_check")
    log = tmp / "run.mcap"
    mission = load(MISSIONS / "sparse.toml")
    ep = f"tcp/127.0.0.1:{bus.free_port()}"
    p = subprocess.Popen(cli("start", str(MISSIONS / "sparse.toml"), "--time-scale", "40", "--listen", ep, "--log", str(log), "--plain",
                             "--heartbeat-timeout", "10"),  # agents block their heartbeat while they route (issue 12)
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT, start_new_session=True)
    obs = Observer(ep, mission.name)
    try:
        obs.wait_for(lambda: _finished(obs, 3), 90, "robots driving")
        rep = send_command(Ignore(ids=["east-2"]), connect=[ep], mission=mission.name, timeout=20)
        assert rep.ok, rep.message
        obs.wait_for(lambda: _finished(obs, 6), 60, "driving after the ignore")
        new = SiteObject(id="new-tank", circle=Circle((120.0, 10.0), 6.0))
        rep = send_command(AddObject(objects=[new]), connect=[ep], mission=mission.name, timeout=30)
        assert rep.ok, rep.message
        seq = obs.status.plan_seq if obs.status else 0
        obs.wait_for(lambda: any(t.robot == "r3" and t.plan_seq >= seq for t in obs.tours), 30, "r3 on the new graph")
        pids = re.search(r"pids ([\d, ]+);", obs_first_line := p.stdout.readline())
        assert pids, obs_first_line
        r3 = [int(x) for x in pids.group(1).split(",")][3]
        import os

        os.kill(r3, signal.SIGKILL)
        obs.wait_for(lambda: obs.event("lost", "r3"), 20, "r3 lost")
        out, _ = p.communicate(timeout=120)
        assert p.returncode == 0, out
    finally:
        obs.close()
        kill_all([p], interrupt=30)
    return log


def test_log_check_confirms_every_assignment_of_an_eventful_mission(eventful_log):
    log = read_log(str(eventful_log))
    res = check_log(log)
    assert res.ok, res.difference
    # initial plan, ignore, add-object: 3 robots each; the loss: at least the 2 survivors
    assert res.revisions >= 3 and res.assignments >= 3 + 3 + 3 + 2
    # the routing contract held through the ignore, the add-object and the loss: every agent drove the
    # tour the supervisor predicted (an agent ahead of the supervisor's knowledge bridges to the start)
    from executive.log_tools import typed_messages
    from executive.messages import MissionEvent

    assert not [e.detail for _, e in typed_messages(log, MissionEvent) if e.kind == "tour_mismatch"]
    out = runner.invoke(app, ["log", "check", str(eventful_log)])
    assert out.exit_code == 0, out.output
    assert out.output.startswith("ok: ")


def test_log_check_exits_1_at_the_first_difference(eventful_log):
    """A recorded assignment that the core does not re-derive is reported, first difference only."""
    import msgspec

    from executive.messages import Assignment, decode, encode

    log = read_log(str(eventful_log))
    i, a = next((i, a) for i, lm in enumerate(log.messages) if lm.schema == "bcov.Assignment"
                and (a := decode("assign", lm.data)[0]).plan_seq == 2 and a.active)
    tampered = msgspec.structs.replace(a, start_vertex=a.start_vertex + 1)
    log.messages[i] = dataclasses.replace(log.messages[i], data=encode(tampered))
    res = check_log(log)
    assert not res.ok
    assert f"{a.robot} plan_seq 2: start_vertex recorded {a.start_vertex + 1}, re-derived {a.start_vertex}" in res.difference
    del Assignment


def test_log_check_without_an_event_log_exits_1(tmp_path):
    from tests.executive.recorder_support import record_fixture

    path = tmp_path / "old.mcap"
    record_fixture(path)
    out = runner.invoke(app, ["log", "check", str(path)])
    assert out.exit_code == 1 and "no mission core events" in out.output


def test_log_paths_after_add_object_follow_the_poses(eventful_log):
    """Bug: `log paths`/`log plot` drew each edge from the last graph, so after add-object a robot's
    path was far from its poses (r2 1366.0 long against 731.6 from its raw poses)."""
    import math

    from executive.log_tools import driven_paths

    log = read_log(str(eventful_log))

    def length(p):
        return sum(math.dist(a, b) for a, b in zip(p.waypoints, p.waypoints[1:]))

    from shapely.geometry import LineString, Point

    from executive.log_tools import typed_messages
    from executive.messages import Pose

    raw = {p.robot: p for p in driven_paths(log, use_progress=False)}
    # how far a robot can drive between two pose samples: the fixture's speed (sparse, 2 m/s) at
    # time scale 40, times the longest gap between its samples, by the agent's stamps and by the
    # recorder's receive times (a loaded machine delays either)
    wall_speed = load(MISSIONS / "sparse.toml").team.speed * 40.0
    stamps: dict[str, list[float]] = {}
    for _, pose in typed_messages(log, Pose):
        stamps.setdefault(pose.robot, []).append(pose.stamp)

    def longest_gap(ts):
        ts = sorted(ts)
        return max((b - a for a, b in zip(ts, ts[1:])), default=0.0)

    for p in driven_paths(log):
        pts = raw[p.robot]
        # the poses are samples of the same walk: each lies on the drawn path, and the path never
        # strays from the poses by more than a chord's sagitta (10 Hz samples cut the S_min arcs).
        # Any point of a walk between two samples lies within half the walk's length of one of them,
        # so a pose gap (a loaded machine) widens the bound by half the longest walk between samples.
        # The drawn path's ends (the depot the first edge leaves, where the last one ends) lie before
        # the first sample or after the last: within a whole walk of it (CI: r3 6.40 m from the depot
        # to its first pose, with a 9.0 m walk between samples)
        drawn, sampled = LineString(p.waypoints), LineString(pts.waypoints)
        assert max(drawn.distance(Point(q)) for q in pts.waypoints) < 0.5, p.robot
        stretch = wall_speed * max(longest_gap(pts.times), longest_gap(stamps[p.robot]))
        inner, ends = p.waypoints[1:-1], (p.waypoints[0], p.waypoints[-1])
        assert max((sampled.distance(Point(q)) for q in inner), default=0.0) < max(5.0, stretch / 2 + 0.5), (p.robot, stretch)
        assert max(sampled.distance(Point(q)) for q in ends) < max(5.0, stretch + 0.5), (p.robot, stretch, ends)
        # and the poses miss up to a walk between samples at each end (CI: r3, killed early, drawn 76.8 m
        # against 53.7 m of poses whose first sample was 6.3 m from the depot)
        assert 0.9 * length(pts) <= length(p) <= 1.25 * (length(pts) + 2 * stretch) + 1.0, (p.robot, length(p), length(pts), stretch)
