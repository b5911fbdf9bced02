"""Supervisor decisions in-process (one real router session, no agents): who is lost and who left."""

from __future__ import annotations

import time

import pytest

from executive import bus
from executive.supervisor import Supervisor, SupervisorConfig
from tests.executive.procs import MISSIONS


@pytest.fixture
def sup():
    s = Supervisor(SupervisorConfig(mission=str(MISSIONS / "lone.toml"), listen=[f"tcp/127.0.0.1:{bus.free_port()}"], robots=2))
    s.load()
    s.open()
    s.initial_plan()
    try:
        yield s
    finally:
        s.close()


def _member(s, name, state):
    r = s.robots[name]
    r.status, r.token, r.seen, r.state, r.hb_plan_seq, r.last_hb = "active", True, True, state, s.plan_seq, time.monotonic()
    return r


def test_token_drop_of_a_robot_home_with_nothing_left_is_left_not_lost(sup):
    r1 = _member(sup, "r1", "home")
    r2 = _member(sup, "r2", "driving")
    sup.inspected |= set(r1.group)  # r1 has done all its edges, r2 has not
    assert set(r2.group) - sup.inspected
    sup._liveliness("r1", False, time.monotonic())
    assert r1.status == "left" and "r1" not in sup._pending_lost
    sup._liveliness("r2", False, time.monotonic())
    assert "r2" in sup._pending_lost  # a robot with work left is lost: replanned
    sup._flush_changes()
    assert sup.phase == "failed"  # nobody is left to do r2's edges


def test_token_drops_after_the_mission_finished_are_left(sup):
    for name in ("r1", "r2"):
        _member(sup, name, "home")
    sup.inspected |= set(sup.required)
    sup._check_end()
    assert sup.phase == "finished"
    seq = sup.plan_seq
    for name in ("r1", "r2"):
        sup._liveliness(name, False, time.monotonic())
    assert not sup._pending_lost and sup.plan_seq == seq
    assert all(r.status == "active" for r in sup.robots.values())  # members to the end, not lost
