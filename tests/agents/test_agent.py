"""Agent logic without processes: plan_seq ordering, driving a tour, re-planning mid-edge,
standing down, pause, proximity yielding (Section IV-B)."""

from __future__ import annotations

import math

import msgspec

import pytest

from agents.agent import Agent, AgentConfig, _goes_first
from agents.robot import PointRobot
from executive.messages import Assignment, Control, GraphMessage, Pose, graph_digest
from planner.graph import build_graph
from tests.common import CANONICAL, mission_from


@pytest.fixture(scope="module")
def graph():
    return build_graph(mission_from(CANONICAL[:2], robots=2))


def _agent(graph, robot="r1", **kw) -> Agent:
    a = Agent(AgentConfig(robot=robot, time_scale=50.0, **kw))
    assert a.set_graph(GraphMessage(mission="test", digest=graph_digest(graph), speed=2.0, graph=graph, proximity=0.0))
    return a


def _assign(graph, seq, edges, robot="r1", active=True, start=None):
    return Assignment(plan_seq=seq, robot=robot, edges=list(edges), start_vertex=graph.depot if start is None else start,
                      end_vertex=graph.depot, graph_digest=graph_digest(graph), active=active)


def _drive(agent, t=0.0, until=lambda a: a.state == "home", dt=0.02, limit=20000):
    for _ in range(limit):
        t += dt
        agent.step(t)
        if until(agent):
            return t
    raise AssertionError("agent did not reach the condition")


def _required(graph):
    return [e.id for e in graph.edges if e.required]


def test_stale_and_duplicate_assignments_are_ignored(graph):
    a = _agent(graph)
    req = _required(graph)
    assert a.on_assignment(_assign(graph, 2, req[:2]))
    tour = list(a.tour_edges)
    assert not a.on_assignment(_assign(graph, 1, req))  # older plan
    assert not a.on_assignment(_assign(graph, 2, req))  # duplicate of the held plan
    assert a.plan_seq == 2 and a.tour_edges == tour and a.assignment.edges == req[:2]
    assert a.drops.as_dict() == {"stale_plan_seq": 2}
    assert not a.on_assignment(_assign(graph, 3, req, robot="r2"))  # not ours
    assert a.drops.as_dict()["wrong_key"] == 1
    assert a.on_assignment(_assign(graph, 5, req))  # newer wins, gaps allowed
    assert a.plan_seq == 5


def test_agent_drives_its_whole_tour_and_reports_progress(graph):
    a = _agent(graph)
    req = _required(graph)
    a.on_assignment(_assign(graph, 1, req))
    (_, report), = [x for x in a.outbox if x[0] == "tour"]
    assert set(req) <= set(report.edges) and report.vertices[0] == report.vertices[-1] == graph.depot
    _drive(a)
    assert a.edges_done == set(req)
    depot = graph.vertices[graph.depot]
    assert a.robot.position() == pytest.approx((depot.x, depot.y))
    prog = [m for ch, m in a.outbox if ch == "progress"]
    starts = [p for p in prog if p.event == "start"]
    finishes = [p for p in prog if p.event == "finish"]
    assert [p.edge for p in starts] == [p.edge for p in finishes] == report.edges
    assert [p.tour_index for p in finishes] == list(range(len(report.edges)))
    assert set(finishes[-1].edges_done) == set(req)
    # the distance driven is the tour's length (nothing skipped, nothing added)
    assert a.robot.odometer == pytest.approx(report.length, rel=1e-6)


def test_new_plan_mid_edge_finishes_the_current_edge_first(graph):
    a = _agent(graph)
    req = _required(graph)
    a.on_assignment(_assign(graph, 1, req))
    t = _drive(a, until=lambda ag: ag.on_leg and ag.leg_i >= 1 and ag._fraction() > 0.1)
    cur = a.legs[a.leg_i]
    a.on_assignment(_assign(graph, 2, req[:1], start=cur.end))
    assert (a.legs[0].edge, a.legs[0].points, a.legs[0].tour_index) == (cur.edge, cur.points, -1)
    report = [m for ch, m in a.outbox if ch == "tour"][-1]
    assert report.plan_seq == 2 and report.start == cur.end
    _drive(a, t)
    assert req[0] in a.edges_done


def test_stand_down_drives_home_without_work(graph):
    a = _agent(graph)
    req = _required(graph)
    a.on_assignment(_assign(graph, 1, req))
    t = _drive(a, until=lambda ag: len(ag.edges_done) >= 2)
    a.on_assignment(_assign(graph, 2, [], active=False))
    assert a.state == "returning" and not a.active
    _drive(a, t)
    depot = graph.vertices[graph.depot]
    assert a.robot.position() == pytest.approx((depot.x, depot.y))


def test_pause_holds_position_and_resume_continues(graph):
    a = _agent(graph)
    a.on_assignment(_assign(graph, 1, _required(graph)))
    t = _drive(a, until=lambda ag: ag.robot.odometer > 5)
    a.on_control(Control(seq=1, paused=True))
    t = _drive(a, t, until=lambda ag: ag.state == "holding")
    here = a.robot.position()
    for _ in range(50):
        t += 0.02
        a.step(t)
    assert a.robot.position() == here and a.state == "holding"
    a.on_control(Control(seq=0, paused=False))  # stale control: ignored
    assert a.paused
    a.on_control(Control(seq=2, paused=False))
    _drive(a, t)
    assert a.edges_done == set(_required(graph))


def test_bad_graph_digest_is_refused(graph):
    a = Agent(AgentConfig(robot="r1"))
    assert not a.set_graph(GraphMessage(mission="t", digest="0" * 64, speed=1.0, graph=graph))
    assert a.graph is None and a.drops.as_dict() == {"bad_graph": 1}


def test_priority_rule_larger_remaining_first_ties_by_id():
    assert _goes_first(10.0, "r2", 5.0, "r1")
    assert not _goes_first(5.0, "r1", 10.0, "r2")
    assert _goes_first(5.0, "r1", 5.0, "r2") and not _goes_first(5.0, "r2", 5.0, "r1")


def _pose(robot, x, y, remaining, state="driving"):
    return Pose(robot=robot, x=x, y=y, heading=0.0, plan_seq=1, state=state, remaining=remaining)


def test_proximity_the_robot_with_less_to_do_waits(graph):
    a = _agent(graph, proximity=5.0, max_wait=100.0)
    a.on_assignment(_assign(graph, 1, _required(graph)))
    t = _drive(a, until=lambda ag: ag.robot.odometer > 5)
    x, y = a.robot.position()
    mine = a.remaining()
    # a nearby robot with more to do goes first: we wait and hold still, still heartbeating
    a.peers["r2"] = (_pose("r2", x + 1, y, mine + 100), t)
    n_hb = len([1 for ch, _ in a.outbox if ch == "heartbeat"])
    a.step(t + 0.02)
    assert a.state == "waiting"
    here = a.robot.position()
    for i in range(20):
        a.peers["r2"] = (_pose("r2", x + 1, y, mine + 100), t + 0.02 * (i + 2))
        a.step(t + 0.02 * (i + 2))
    assert a.robot.position() == here
    assert len([1 for ch, _ in a.outbox if ch == "heartbeat"]) > n_hb
    # once it has moved out of range, we go
    t2 = t + 0.5
    a.peers["r2"] = (_pose("r2", x + 50, y, mine + 90), t2)
    a.step(t2)
    assert a.state == "driving"
    # a nearby robot with less to do does not stop us
    a.peers["r2"] = (_pose("r2", x + 1, y, 0.5), t2 + 0.02)
    a.step(t2 + 0.02)
    assert a.state == "driving"


def test_proximity_wait_is_bounded(graph):
    """A robot that never leaves (stuck) is waited for at most max_wait mission seconds."""
    a = _agent(graph, proximity=5.0, max_wait=10.0)  # 0.2 s at time scale 50
    a.on_assignment(_assign(graph, 1, _required(graph)))
    t = _drive(a, until=lambda ag: ag.robot.odometer > 5)
    x, y = a.robot.position()
    a.peers["r2"] = (_pose("r2", x + 1, y, 1e6), t)
    a.step(t + 0.02)
    assert a.state == "waiting"
    waited = t + 0.02
    while a.state == "waiting":
        waited += 0.02
        a.peers["r2"] = (_pose("r2", x + 1, y, 1e6), waited)
        a.step(waited)
        assert waited - t < 1.0
    assert waited - t >= 0.2 - 1e-9


def test_proximity_never_deadlocks(graph):
    """Two robots waiting for each other: exactly the one with priority drives on."""
    a, b = _agent(graph, "r1", proximity=5.0), _agent(graph, "r2", proximity=5.0)
    for ag in (a, b):
        ag.on_assignment(_assign(graph, 1, _required(graph), robot=ag.robot_id))
    t = 0.0
    for _ in range(200):
        t += 0.02
        for me, other in ((a, b), (b, a)):
            x, y = other.robot.position()
            me.peers[other.robot_id] = (_pose(other.robot_id, x, y, other.remaining(), other.state), t)
            me.step(t)
        assert not (a.state == "waiting" and b.state == "waiting" and t > 1.0)
    # both start at the depot: they must not both be stuck there
    assert a.robot.odometer > 0 and b.robot.odometer > 0


def test_sim_robot_carries_distance_over_waypoints():
    r = PointRobot((0.0, 0.0), speed=10.0)
    r.navigate((1.0, 0.0))
    r.update(0.5)  # 5 units of budget, 1 used
    assert r.arrived()
    r.navigate((1.0, 3.0))  # 4 left over: reaches it at once
    assert r.arrived() and r.position() == (1.0, 3.0)
    r.end_tick()
    r.navigate((1.0, 10.0))
    assert not r.arrived()
    r.update(0.2)
    assert r.position() == pytest.approx((1.0, 5.0))
    assert math.isclose(r.odometer, 6.0)


@pytest.mark.parametrize("where", ["ahead", "behind"])
def test_new_object_on_the_current_edge_is_never_entered(graph, where):
    """add-object mid-edge (as planner.simulate): an object ahead on the edge makes the robot
    turn back along what it drove; one behind lets it finish the edge.  Old edge ids are not
    credited under the new graph."""
    import msgspec
    from shapely.geometry import LineString, Point

    from planner.graph import Vertex
    from planner.mission import Circle, SiteObject
    from planner.shapes import shape_of

    a = _agent(graph)
    req = _required(graph)
    a.on_assignment(_assign(graph, 1, req))
    edge = max(req, key=lambda e: len(graph.edges[e].waypoints))
    n = len(graph.edges[edge].waypoints)
    assert n >= 6
    _drive(a, until=lambda x: x.on_leg and x.legs[x.leg_i].edge == edge and x.wp_i >= n // 2)
    cur = a.legs[a.leg_i]
    here = a.robot.position()
    i = a.wp_i
    center = cur.points[i + 1] if where == "ahead" else cur.points[i - 2]
    gap = min(math.dist(here, center), *(math.dist(p, q) for p, q in zip(cur.points, cur.points[1:])))
    blocker = SiteObject(id="blocker", circle=Circle(tuple(center), 0.3 * gap))
    shape = shape_of(blocker)
    # a new graph (another digest) carrying the new object
    g2 = msgspec.structs.replace(graph, vertices=list(graph.vertices) + [Vertex(len(graph.vertices), 1e4, 1e4)])
    objects = list(mission_from(CANONICAL[:2], robots=2).objects) + [blocker]
    msg = GraphMessage(mission="test", digest=graph_digest(g2), speed=2.0, graph=g2, proximity=0.0, objects=objects)
    assert a.set_graph(msg)
    a2 = Assignment(plan_seq=2, robot="r1", edges=[], start_vertex=cur.end, end_vertex=g2.depot, graph_digest=msg.digest, ignored=["x"], inspected=[1, 2])
    assert a.on_assignment(a2)
    assert a.edges_done == set() and a.ignored == ["x"]
    walk = [lg for lg in a.legs if lg.edge < 0]  # the old-graph walk and the bridge to the new graph
    first = walk[0]
    assert first.points[0] == pytest.approx(here)
    if where == "ahead":
        # turned back: the walk heads back towards the edge's start
        assert first.points[-1] == pytest.approx(cur.points[0])
    else:
        assert first.points[-1] == pytest.approx(cur.points[-1])
    pts = [p for lg in walk for p in lg.points]
    line = LineString(pts)
    assert not (line.intersects(shape) and not line.touches(shape))
    # drive the walk: no position ever inside the new object, nothing credited
    seen = []
    _drive(a, until=lambda x: seen.append(x.robot.position()) or x.leg_i >= len(walk))
    assert not any(shape.contains(Point(p)) for p in seen)
    assert a.edges_done == set()
    st = a.agent_state()
    assert st.objects == objects and st.ignored == ["x"] and st.inspected == [1, 2]


def test_an_assignment_that_cannot_be_routed_leaves_the_held_plan(graph):
    """Bug: the agent committed the new plan_seq before its route succeeded, so a failing route left it
    reporting the new plan while driving the old legs. Adoption is transactional now."""
    a = _agent(graph)
    req = _required(graph)
    assert a.on_assignment(_assign(graph, 1, req))
    t = _drive(a, until=lambda ag: ag.leg_i >= 1)
    legs, seq, tours = list(a.legs), a.plan_seq, len([m for ch, m in a.outbox if ch == "tour"])
    bad = msgspec.structs.replace(_assign(graph, 2, req[:1]), end_vertex=len(graph.vertices) + 5)
    assert not a.on_assignment(bad)
    assert a.plan_seq == seq == 1 and a.legs == legs and a.assignment.plan_seq == 1
    assert len([m for ch, m in a.outbox if ch == "tour"]) == tours and a.drops.counts["bad_assignment"] == 1
    assert all(hb.plan_seq == 1 for ch, hb in a.outbox if ch == "heartbeat")
    _drive(a, t)  # and it finishes the plan it holds
    assert set(req) <= a.edges_done


def test_turn_back_order_drives_back_to_the_predicted_start(graph):
    """The routing contract mid-edge: ``turn_back`` drives back along the current edge to its start,
    and the tour then starts there, as the supervisor predicted."""
    a = _agent(graph)
    req = _required(graph)
    a.on_assignment(_assign(graph, 1, req))
    t = _drive(a, until=lambda ag: ag.on_leg and ag.leg_i >= 1 and ag._fraction() > 0.3)
    cur = a.legs[a.leg_i]
    order = msgspec.structs.replace(_assign(graph, 2, req[:1], start=cur.start), finishing=cur.edge, turn_back=True)
    assert a.on_assignment(order)
    back = a.legs[0]
    assert (back.start, back.end, back.tour_index) == (cur.end, cur.start, -1)
    report = [m for ch, m in a.outbox if ch == "tour"][-1]
    assert report.start == cur.start and report.plan_seq == 2
    _drive(a, t)
    assert req[0] in a.edges_done and a.vertex == graph.depot


def test_agent_drives_through_an_injected_robot_seam(graph):
    """The robot seam is given to the constructor (a real driver replaces PointRobot)."""
    d = graph.vertices[graph.depot]
    robot = PointRobot((d.x, d.y), 100.0)
    a = Agent(AgentConfig(robot="r1", time_scale=50.0), robot=robot)
    assert a.set_graph(GraphMessage(mission="test", digest=graph_digest(graph), speed=2.0, graph=graph, proximity=0.0))
    assert a.robot is robot
    a.on_assignment(_assign(graph, 1, _required(graph)))
    _drive(a)
    assert robot.odometer > 0 and a.state == "home"


def test_the_highest_epoch_wins_and_a_new_epoch_confirming_the_plan_keeps_the_tour(graph):
    from executive.messages import MissionStatus

    a = _agent(graph)
    req = _required(graph)
    assert a.on_assignment(_assign(graph, 2, req[:2]))
    _drive(a, until=lambda ag: ag.on_leg and ag.wp_i > 1)
    n_reports = len([x for x in a.outbox if x[0] == "tour"])
    leg, wp = a.leg_i, a.wp_i
    same = msgspec.structs.replace(a.assignment, epoch=1, stamp=a.assignment.stamp + 1.0)
    assert a.on_assignment(same) and a.epoch == 1  # the new supervisor confirms the held plan
    assert (a.leg_i, a.wp_i) == (leg, wp) and len([x for x in a.outbox if x[0] == "tour"]) == n_reports  # no reroute
    # the deposed supervisor's order, hold and final status are ignored, even with a higher plan_seq
    assert not a.on_assignment(_assign(graph, 9, req))
    a.on_control(Control(seq=99, paused=True))
    st = MissionStatus(mission="test", phase="finished", plan_seq=9, required=0, inspected=0, coverage=1.0, robots=[], dropped={},
                       uninspected_objects=[], ignored=[], elapsed=0.0, graph_digest=a.digest)
    a.on_status(st)
    assert a.plan_seq == 2 and not a.paused and not a.mission_over
    assert a.drops.as_dict()["stale_epoch"] == 3
    # under the new epoch, plan_seq orders again (and a newer epoch may restart the count)
    assert a.on_assignment(msgspec.structs.replace(_assign(graph, 3, req), epoch=1)) and a.plan_seq == 3
    assert a.on_assignment(msgspec.structs.replace(_assign(graph, 1, req[:1]), epoch=2)) and a.plan_seq == 1
