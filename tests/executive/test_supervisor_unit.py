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


def test_add_object_on_the_edge_a_robot_drives_replans_it_from_where_it_turns_back():
    """The supervisor's side of add-object (the agent turns back rather than enter the object,
    tests/agents): the blocked edge is not counted as driven and the robot's new start is the
    free vertex nearest the edge's start, not its end."""
    import math

    from shapely.geometry import Point

    from executive.messages import decode
    from planner.mission import Circle, SiteObject, check_new_objects
    from planner.revision import nearest_free_vertex
    from planner.shapes import shapes_of

    s = Supervisor(SupervisorConfig(mission=str(MISSIONS / "sparse.toml"), listen=[f"tcp/127.0.0.1:{bus.free_port()}"], robots=1))
    s.load()
    s.open()
    try:
        s.initial_plan()
        r1 = _member(s, "r1", "driving")
        shapes = shapes_of(s.mission.objects)
        depot = s.mission.depot.position
        # a long connectivity edge whose middle is far from every object and the depot
        far = 2 * s.mission.sensor.r_min + 4.0
        candidates = []
        for e in s.graph.edges:
            if e.required or len(e.waypoints) < 2:
                continue
            mid = e.waypoints[len(e.waypoints) // 2] if len(e.waypoints) > 2 else tuple((a + b) / 2 for a, b in zip(*e.waypoints[:2]))
            clear = min(sh.distance(Point(mid)) for sh in shapes)
            if clear > far and math.dist(mid, depot) > far:
                candidates.append((e, mid))
        e, mid = max(candidates, key=lambda c: s.graph.edges[c[0].id].cost)
        blocker = SiteObject(id="blocker", circle=Circle(tuple(mid), 2.0))
        check_new_objects(s.mission, [blocker], "test")
        r1.on_leg = (e.id, e.u, e.v, s.plan_seq, 0)
        u = s.graph.vertices[e.u]
        ok, message = s._add_objects([blocker])
        assert ok, message
        a, _ = decode("assign", s.assignments["r1"])
        expected = nearest_free_vertex(s.graph, (u.x, u.y), shapes_of(s.mission.objects))
        assert a.start_vertex == expected and a.graph_digest == s.digest
        assert s.graph_seq == s.plan_seq  # progress of older plans (old edge ids) is dropped from now on
    finally:
        s.close()


def test_resume_rebuilds_the_edited_graph_from_the_agents(monkeypatch):
    """``--resume`` after add-object and ignore: the objects and ignored ids the agents hold give the
    same graph (digest), the same required set, and what was inspected before the change."""
    import msgspec

    from executive.messages import AgentState, encode, graph_digest
    from planner.graph import build_graph
    from planner.mission import Circle, SiteObject, load

    mission = load(MISSIONS / "sparse.toml")
    new = SiteObject(id="new-tank", circle=Circle((120.0, 10.0), 6.0))
    edited = msgspec.structs.replace(mission, objects=list(mission.objects) + [new])
    graph = build_graph(edited)
    digest = graph_digest(graph)
    ign = {"east-2"}
    required = {e.id for e in graph.edges if e.required and not (e.objects and set(e.objects) <= ign)}
    hint = sorted(required)[:5]
    done = sorted(required)[5:8]
    depot = graph.depot
    states = [
        AgentState(robot=name, plan_seq=4, state="driving", assigned=[], edges_done=done if name == "r1" else [],
                   tour_index=0, edge=-1, to_vertex=depot, x=0.0, y=0.0, graph_digest=digest, active=True,
                   steps=[], end_vertex=depot, objects=list(edited.objects), ignored=sorted(ign), inspected=hint)
        for name in ("r1", "r2")
    ]
    s = Supervisor(SupervisorConfig(mission=str(MISSIONS / "sparse.toml"), listen=[f"tcp/127.0.0.1:{bus.free_port()}"],
                                    resume=True, resume_wait=0.2))
    s.load()
    s.open()
    try:
        monkeypatch.setattr("executive.supervisor.busmod.query", lambda *a, **k: [encode(st) for st in states])
        s.resume_state()
        assert s.digest == digest and s.ignored == ["east-2"]
        assert set(hint) | set(done) <= s.inspected
        assert {r.status for r in s.robots.values()} == {"active"}
        assert set(s.required) == required
    finally:
        s.close()
