"""Done-when 2-4 of issue 5: agent killed, agent frozen, supervisor killed (real processes)."""

from __future__ import annotations

import os
import signal

import pytest

from tests.executive.procs import MissionRun

pytestmark = pytest.mark.skipif(not hasattr(signal, "SIGSTOP"), reason="POSIX signals")


def _assigned_edges(obs, plan_seq):
    """robot -> edges of the active assignments of plan ``plan_seq``."""
    return {a.robot: set(a.edges) for a in obs.assignments if a.plan_seq == plan_seq and a.active}


def _no_double_booking(obs):
    for seq in {a.plan_seq for a in obs.assignments}:
        seen: dict[int, str] = {}
        for robot, edges in _assigned_edges(obs, seq).items():
            for e in edges:
                assert e not in seen, f"edge {e} assigned to {seen[e]} and {robot} in plan_seq {seq}"
                seen[e] = robot


def test_agent_killed_mid_mission(tmp_path):
    with MissionRun(tmp_path) as run:
        obs = run.obs
        # mid-mission: r2 has finished some edges
        obs.wait_for(lambda: sum(1 for p in obs.progress if p.robot == "r2" and p.event == "finish") >= 3, 60, "r2 driving")
        run.agents["r2"].send_signal(signal.SIGKILL)
        lost = obs.wait_for(lambda: obs.event("lost", "r2"), 10, "r2 lost")
        assert "liveliness" in lost.detail
        replanned = obs.wait_for(lambda: [e for e in obs.events if e.kind == "replanned" and e.plan_seq >= 2], 10, "a revision")
        assert "r2" not in replanned[0].robots and set(replanned[0].robots) == {"r1", "r3"}
        st = run.wait_end(90)
        assert st.phase == "finished", run.logs()
        assert st.coverage == 1.0
        _no_double_booking(obs)
        assert run.coverage_pct() >= 99.9


def test_agent_frozen_then_continued(tmp_path):
    with MissionRun(tmp_path) as run:
        obs = run.obs
        obs.wait_for(lambda: sum(1 for p in obs.progress if p.robot == "r3" and p.event == "finish") >= 2, 60, "r3 driving")
        pid = run.agents["r3"].pid
        os.kill(pid, signal.SIGSTOP)
        try:
            lost = obs.wait_for(lambda: obs.event("lost", "r3"), 10, "r3 lost by heartbeat timeout")
            assert "heartbeat" in lost.detail
            obs.wait_for(lambda: any(e.kind == "replanned" and "r3" not in e.robots for e in obs.events), 10, "revision without r3")
            # the stand-down order may reach the observer just after the "replanned" event
            obs.wait_for(lambda: any(a.robot == "r3" and not a.active for a in obs.assignments), 10, "r3 stood down")
            stood = max(a.plan_seq for a in obs.assignments if a.robot == "r3")
            assert not [a for a in obs.assignments if a.robot == "r3" and a.plan_seq == stood][0].active
        finally:
            os.kill(pid, signal.SIGCONT)
        # r3 learns its plan_seq is stale and stands down: it drives home with the stand-down plan_seq
        obs.wait_for(lambda: any(t.robot == "r3" and t.plan_seq == stood for t in obs.tours), 15, "r3 standing down")
        r3_tour = [t for t in obs.tours if t.robot == "r3" and t.plan_seq == stood][-1]
        st = run.wait_end(90)
        assert st.phase == "finished", run.logs()
        assert st.coverage == 1.0
        _no_double_booking(obs)
        # the stand-down route serves nothing: it is the way home
        assert r3_tour.end == run.graph().depot
        # after standing down r3 never starts an edge under an older plan
        late = [p for p in obs.progress if p.robot == "r3" and p.stamp > r3_tour.stamp and p.plan_seq < stood]
        assert not late
        assert run.coverage_pct() >= 99.9


def test_supervisor_killed_and_resumed(tmp_path):
    import re

    with MissionRun(tmp_path) as run:
        obs = run.obs
        obs.wait_for(lambda: sum(1 for p in obs.progress if p.event == "finish") >= 6, 60, "robots driving")
        run.supervisor.send_signal(signal.SIGKILL)
        run.supervisor.wait(10)
        with obs.cond:
            done_at_kill = set().union(*(set(p.edges_done) for p in obs.progress))
            n_before = len(obs.progress)
        run.start_supervisor("--resume")
        resumed = obs.wait_for(lambda: obs.event("resumed"), 30, "the resumed supervisor")
        assert set(resumed.robots) == {"r1", "r2", "r3"}
        # the agents kept driving while no supervisor (and no router) was up: the resumed
        # supervisor learns from them more inspected edges than were reported before the kill
        inspected = int(re.search(r"(\d+)/\d+ edges inspected", resumed.detail).group(1))
        assert inspected > len(done_at_kill)
        st = run.wait_end(90)
        assert st.phase == "finished", run.logs()
        assert st.coverage == 1.0
        assert len(obs.progress) > n_before
        assert run.coverage_pct() >= 99.9


def test_resume_after_add_object_and_ignore_rebuilds_the_same_graph(tmp_path):
    import re

    from executive.messages import AddObject, Ignore
    from executive.operator import send_command
    from planner.mission import loads_objects

    new = loads_objects('[[objects]]\nid = "new-tank"\ncircle = { center = [120.0, 10.0], radius = 6.0 }\n')
    with MissionRun(tmp_path) as run:
        obs = run.obs

        def cmd(c):
            return send_command(c, connect=[run.endpoint], mission=run.mission.name, timeout=10)

        obs.wait_for(lambda: sum(1 for p in obs.progress if p.event == "finish") >= 3, 60, "robots driving")
        rep = cmd(AddObject(objects=new))
        assert rep.ok, rep.message
        rep = cmd(Ignore(ids=["east-2"]))
        assert rep.ok, rep.message
        digest, seq, required = rep.status.graph_digest, rep.status.plan_seq, rep.status.required
        # every agent holds the edited plan before the supervisor dies
        obs.wait_for(lambda: {t.robot for t in obs.tours if t.plan_seq == seq} == {"r1", "r2", "r3"}, 15, "tours of the edited plan")
        run.supervisor.send_signal(signal.SIGKILL)
        run.supervisor.wait(10)
        run.start_supervisor("--resume")
        resumed = obs.wait_for(lambda: obs.event("resumed"), 30, "the resumed supervisor")
        # what was inspected before the graph changed is not forgotten (the agents keep it)
        inspected = int(re.search(r"(\d+)/\d+ edges inspected", resumed.detail).group(1))
        assert inspected >= rep.status.inspected, (resumed.detail, rep.status.inspected)
        obs.wait_for(lambda: obs.status is not None and obs.status.plan_seq > seq, 15, "a status of the resumed supervisor")
        st = obs.status
        assert st.graph_digest == digest  # the same edited graph, rebuilt from what the agents hold
        assert st.ignored == ["east-2"] and st.required == required
        assert not [r.robot for r in st.robots if r.state == "stood_down"], st.robots
        st = run.wait_end(90)
        assert st.phase == "finished", run.logs()
        assert st.coverage == 1.0 and st.graph_digest == digest
        assert "east-2" not in st.uninspected_objects
