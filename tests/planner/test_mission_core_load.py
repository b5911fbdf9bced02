"""The mission core under load and against untrusted traffic (issue 12 pts 4, 5):
the shell's stalls are not the robots' fault, one robot id is one member, and an edge is
credited only from a robot that was given it (``planner.mission_core``)."""

from __future__ import annotations

import pytest

from planner import mission_core as core
from planner.mission import load
from tests.executive.procs import MISSIONS


@pytest.fixture(scope="module")
def lone():
    return load(MISSIONS / "lone.toml")


def _started(mission, k=2):
    s, _ = core.start(core.Started(t=0.0, config=core.CoreConfig(robots=k, heartbeat_timeout=1.0), mission=mission))
    for n in s.robots:
        s, _ = core.step(s, core.Joined(t=0.1, robot=n))
        s, _ = core.step(s, core.Beat(t=0.1, robot=n, state="driving", plan_seq=1, session=f"z-{n}"))
    return s


def _lost(actions):
    return sorted(a.robot for a in actions if isinstance(a, core.Emit) and a.kind == "lost")


def test_a_gap_that_began_in_a_shell_stall_is_not_a_loss(lone):
    s = _started(lone)
    # the supervisor was frozen from 0.2 to 3.2: it says so on the first tick after waking
    s, acts = core.step(s, core.Tick(t=3.2, stall=3.0))
    assert _lost(acts) == [] and not core.tick_may_revise(s, 3.3)
    s, acts = core.step(s, core.Beat(t=3.3, robot="r1", state="driving", plan_seq=1, session="z-r1"))
    # r2 never beats again: it is lost one timeout after the stall ended, not before
    s, acts = core.step(s, core.Tick(t=4.1))
    assert _lost(acts) == []
    assert core.tick_may_revise(s, 4.3)
    s, acts = core.step(s, core.Tick(t=4.3))
    assert _lost(acts) == ["r2"]


def test_without_the_stall_field_the_same_gap_is_a_loss(lone):
    s = _started(lone)
    s, acts = core.step(s, core.Tick(t=3.2))
    assert _lost(acts) == ["r1", "r2"]


def test_the_timeout_stretches_to_observed_jitter_but_is_bounded(lone):
    s = _started(lone)
    t = 0.1
    for _ in range(5):  # a loaded host: beats 0.8 s apart
        t += 0.8
        s, _ = core.step(s, core.Beat(t=t, robot="r1", state="driving", plan_seq=1, session="z-r1"))
        s, _ = core.step(s, core.Beat(t=t, robot="r2", state="driving", plan_seq=1, session="z-r2"))
    r1 = s.robots["r1"]
    assert 1.0 < core.heartbeat_timeout(s, r1) <= 3.0
    s, acts = core.step(s, core.Tick(t=t + 1.3))
    assert _lost(acts) == []
    s, acts = core.step(s, core.Tick(t=t + 3.1))
    assert _lost(acts) == ["r1", "r2"]


def test_a_second_process_with_a_live_robot_id_is_refused(lone):
    s = _started(lone)
    s, acts = core.step(s, core.Beat(t=0.2, robot="r2", state="home", plan_seq=1, session="z-intruder"))
    assert [a.kind for a in acts if isinstance(a, core.Emit)] == ["duplicate"]
    assert s.robots["r2"].state == "driving" and s.robots["r2"].session == "z-r2"
    # once the first is silent beyond its timeout, the id is free again
    s, _ = core.step(s, core.Beat(t=2.0, robot="r2", state="home", plan_seq=1, session="z-new"))
    assert s.robots["r2"].session == "z-new"


def test_edges_are_credited_only_from_a_robot_that_holds_them(lone):
    s = _started(lone)
    g1, g2 = set(s.robots["r1"].group), set(s.robots["r2"].group)
    assert g1 and g2
    # r1 claims every required edge: only its own are credited
    s, _ = core.step(s, core.Moved(t=0.2, robot="r1", plan_seq=1, tour_index=0, edge=-1, event="finish",
                                   edges_done=tuple(sorted(s.required)), from_vertex=0, to_vertex=0))
    assert s.inspected == frozenset(g1)
    # a report under a plan_seq never issued to r2 credits nothing
    s, _ = core.step(s, core.Moved(t=0.3, robot="r2", plan_seq=7, tour_index=0, edge=-1, event="finish",
                                   edges_done=tuple(sorted(g2)), from_vertex=0, to_vertex=0))
    assert s.inspected == frozenset(g1)


def test_edges_held_under_an_older_plan_are_still_credited_after_a_loss(lone):
    """A robot cut off (partition) reports, on heal, the edges it drove under its old order."""
    s = _started(lone)
    g2 = tuple(sorted(s.robots["r2"].group))
    s, _ = core.step(s, core.Beat(t=1.0, robot="r1", state="driving", plan_seq=1, session="z-r1"))
    s, acts = core.step(s, core.Tick(t=1.5))
    assert _lost(acts) == ["r2"] and s.plan_seq == 2
    s, _ = core.step(s, core.Moved(t=1.6, robot="r2", plan_seq=1, tour_index=0, edge=-1, event="finish",
                                   edges_done=g2, from_vertex=0, to_vertex=0))
    assert set(g2) <= s.inspected
