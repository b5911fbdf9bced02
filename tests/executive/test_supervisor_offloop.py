"""The supervisor shell steps a tick that may revise off its loop, fenced by the state it started
from, and answers status from any thread (issue 12 pt 4).  In-process, no bus."""

from __future__ import annotations

import threading

from executive.supervisor import Supervisor, SupervisorConfig
from planner import mission_core as core
from tests.executive.procs import MISSIONS


def _supervisor(robots=2) -> Supervisor:
    s = Supervisor(SupervisorConfig(mission=str(MISSIONS / "sparse.toml"), robots=robots))
    s.load()
    return s


def _members(s: Supervisor, t: float) -> None:
    for name in list(s.core.robots):
        s.apply(core.Joined(t=t, robot=name))
        s.apply(core.Beat(t=t, robot=name, state="driving", plan_seq=s.plan_seq, session=f"z-{name}"))


def test_status_before_the_plan_says_planning_and_after_it_reads_the_state():
    s = _supervisor()
    assert not s.status_reply().ok and "planning" in s.status_reply().message
    s.initial_plan()
    rep = s.status_reply()
    assert rep.ok and rep.status.plan_seq == 1 and {r.robot for r in rep.status.robots} == {"r1", "r2"}


def test_a_revising_tick_runs_on_the_worker_and_is_recorded_once_in_order():
    s = _supervisor()
    s.initial_plan()
    _members(s, 0.0)
    n = len(s.records)
    gate = threading.Event()
    real_step = core.step

    def slow_step(state, ev):
        gate.wait(10)  # the revision "takes long": the loop must not wait for it
        return real_step(state, ev)

    core.step = slow_step
    try:
        s._tick(5.0, 0.0)  # r1 and r2 silent for 5 s: lost, revised
        assert s._job is not None and s.plan_seq == 1 and len(s.records) == n  # nothing applied yet
        assert s.status_reply().ok  # status is answered meanwhile, from the state held
        gate.set()
        s._job[2].result(10)
    finally:
        core.step = real_step
    assert s._finish_job()
    assert s._job is None and isinstance(s.records[-1], core.Tick) and len(s.records) == n + 1
    assert s.core.phase == "failed"  # both lost: no robot left, applied exactly once


def test_a_result_whose_base_state_changed_is_stepped_again():
    s = _supervisor()
    s.initial_plan()
    _members(s, 0.0)
    gate = threading.Event()
    real_step = core.step
    core.step = lambda state, ev: (gate.wait(10), real_step(state, ev))[1]
    try:
        s._tick(5.0, 0.0)
        base = s._job[0]
        gate.set()
        s._job[2].result(10)
    finally:
        core.step = real_step
    # something else changed the state meanwhile: the worker's result is stale
    s.core = real_step(s.core, core.Beat(t=4.9, robot="r1", state="driving", plan_seq=1, session="z-r1"))[0]
    assert s.core is not base
    assert s._finish_job()
    lost = [e for e in s.core.robots.values() if e.status is core.Member.LOST]
    assert [r.name for r in lost] == ["r2"]  # re-stepped on the new state: r1 beat at 4.9, so only r2 is lost
