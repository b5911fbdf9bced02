"""The mission core without a bus: registry decisions, the bugs of issue 11, the routing
contract and replay determinism (``planner.mission_core``)."""

from __future__ import annotations

import pytest

from planner import mission_core as core
from planner.mission import load
from tests.executive.procs import MISSIONS


@pytest.fixture(scope="module")
def lone():
    return load(MISSIONS / "lone.toml")


@pytest.fixture(scope="module")
def sparse():
    return load(MISSIONS / "sparse.toml")


def _start(mission, k=2, method="improved", **kw):
    return core.start(core.Started(t=0.0, config=core.CoreConfig(robots=k, method=method, **kw), mission=mission))


def _run(state, events):
    """Step every event; the state after them and all actions."""
    out = []
    for ev in events:
        state, acts = core.step(state, ev)
        out.extend(acts)
    return state, out


def _join(state, names, t=0.1, plan_seq=1, robot_state="driving"):
    evs = []
    for n in names:
        evs += [core.Joined(t=t, robot=n), core.Beat(t=t, robot=n, state=robot_state, plan_seq=plan_seq)]
    return _run(state, evs)


def _kinds(actions, tp=core.Emit):
    return [a.kind for a in actions if isinstance(a, tp)]


def test_token_drop_of_a_robot_home_with_nothing_left_is_left_not_lost(lone):
    s, _ = _start(lone)
    s, _ = _join(s, ["r2"])
    s, _ = _join(s, ["r1"], robot_state="home")
    done = tuple(s.robots["r1"].group)
    s, _ = _run(s, [core.Moved(t=0.2, robot="r1", plan_seq=1, tour_index=0, edge=done[0], event="finish", edges_done=done,
                               from_vertex=0, to_vertex=s.graph.depot)])
    assert set(s.robots["r2"].group) - s.inspected
    s, acts = core.step(s, core.Gone(t=0.3, robot="r1"))
    assert s.robots["r1"].status is core.Member.LEFT and "r1" not in s.pending_lost
    s, acts = core.step(s, core.Gone(t=0.3, robot="r2"))
    assert "r2" in s.pending_lost and _kinds(acts) == ["lost"]
    s, acts = core.step(s, core.Tick(t=0.4))
    assert s.phase == "failed" and any(isinstance(a, core.End) for a in acts)  # nobody is left to do r2's edges


def test_token_drops_after_the_mission_finished_are_left(lone):
    s, _ = _start(lone)
    s, _ = _join(s, ["r1", "r2"], robot_state="home")
    s, _ = _run(s, [core.Moved(t=0.2, robot=n, plan_seq=1, tour_index=0, edge=0, event="finish", edges_done=s.robots[n].group,
                               from_vertex=0, to_vertex=s.graph.depot) for n in ("r1", "r2")] + [core.Tick(t=0.3)])
    assert s.phase == "finished"
    seq = s.plan_seq
    s, acts = _run(s, [core.Gone(t=0.4, robot="r1"), core.Gone(t=0.4, robot="r2"), core.Tick(t=0.5)])
    assert not s.pending_lost and s.plan_seq == seq and _kinds(acts) == ["left", "left"]
    assert all(r.status is core.Member.ACTIVE for r in s.robots.values())  # members to the end, not lost


def test_a_robot_joining_during_a_pause_is_told_to_hold(lone):
    """Bug: `pause` did not hold a robot that joined during the pause (it drove while the phase was paused)."""
    s, _ = _start(lone)
    s, _ = _join(s, ["r1", "r2"])
    s, acts = core.step(s, core.Pause(t=1.0))
    assert [a for a in acts if isinstance(a, core.SetControl)] == [core.SetControl(1, True)] and s.phase == "paused"
    s, acts = _join(s, ["r3"], t=2.0, plan_seq=-1)
    holds = [a for a in acts if isinstance(a, core.SetControl)]
    assert holds and holds[-1].paused and holds[-1].seq == s.control_seq
    s, acts = core.step(s, core.Tick(t=2.1))  # the join is revised: r3 gets work, still under the hold
    assert "r3" in [a.order.robot for a in acts if isinstance(a, core.Publish)] and s.paused and s.phase == "paused"
    s, acts = core.step(s, core.Resume(t=3.0))
    assert [a for a in acts if isinstance(a, core.SetControl)] == [core.SetControl(holds[-1].seq + 1, False)]


def test_robot_add_twice_names_new_robots_each_time(lone):
    """Bug: `robot add` then `robot add 2` under a bare supervisor named r3 twice."""
    s, _ = _start(lone)
    s, a1 = core.step(s, core.AddRobots(t=1.0, count=1))
    s, a2 = core.step(s, core.AddRobots(t=1.1, count=2))
    spawned = [a.robots for a in a1 + a2 if isinstance(a, core.Emit) and a.kind == "spawn"]
    assert spawned == [("r3",), ("r4", "r5")]
    # a requested robot is no member until its agent is up, then it joins like any other
    assert not [r for r in s.members() if r.name in ("r3", "r4", "r5")]
    s, _ = _join(s, ["r1", "r2", "r4"], t=1.2, plan_seq=-1)
    s, acts = core.step(s, core.Tick(t=1.3))
    assert s.robots["r4"].status is core.Member.ACTIVE and s.robots["r3"].status is core.Member.REQUESTED


def test_inconsistent_reports_are_named_and_replanned_not_silently_dropped(lone):
    """Bug: a planner exception became a silent re-plan or a drop counted as "error". Now the robot
    whose reports broke the revision is named in a planner_error event and replanned from its vertex."""
    s, _ = _start(lone)
    s, _ = _join(s, ["r1", "r2"])
    tour = s.robots["r1"].tour
    bad = core.Routed(t=0.2, robot="r1", plan_seq=1, start=tour.start, end=tour.end, edges=tuple(x.edge for x in tour.steps),
                      vertices=(tour.start,) * (len(tour.steps) + 1), length=tour.length)  # not a walk
    s, acts = core.step(s, bad)
    assert _kinds(acts) == ["tour_mismatch"]
    s, acts = _run(s, [core.Replan(t=0.3)])
    errs = [a for a in acts if isinstance(a, core.Emit) and a.kind == "planner_error"]
    assert [e.robot for e in errs] == ["r1"] and s.phase == "running" and s.plan_seq == 2
    assert {a.order.robot for a in acts if isinstance(a, core.Publish)} == {"r1", "r2"}


def test_a_planner_exception_fails_the_mission_once_and_tells_the_operator(lone, monkeypatch):
    s, _ = _start(lone)
    s, _ = _join(s, ["r1", "r2"])

    def broken(*a, **k):
        raise RuntimeError("solver bug")

    monkeypatch.setattr("planner.revision.revise", broken)
    s, acts = _run(s, [core.Gone(t=0.5, robot="r2"), core.Tick(t=0.6)])
    assert "planner_error" in _kinds(acts) and s.phase == "failed" and "solver bug" in s.message
    stood = [a.order for a in acts if isinstance(a, core.Publish)]
    assert [(o.robot, o.active) for o in stood] == [("r2", False)]
    s, later = _run(s, [core.Tick(t=0.7), core.Tick(t=0.8)])
    assert not later  # no retry loop


def test_a_planner_exception_is_told_and_retried_once_from_the_vertices(lone, monkeypatch):
    import planner.revision

    s, _ = _start(lone)
    s, _ = _join(s, ["r1", "r2"])
    real, calls = planner.revision.revise, []

    def flaky(*a, **k):
        calls.append(1)
        if len(calls) == 1:
            raise RuntimeError("solver bug")
        return real(*a, **k)

    monkeypatch.setattr("planner.revision.revise", flaky)
    s, acts = _run(s, [core.Gone(t=0.5, robot="r2"), core.Tick(t=0.6)])
    assert _kinds(acts).count("planner_error") == 1 and "replanned" in _kinds(acts) and len(calls) == 2
    assert s.phase == "running" and [a.order.robot for a in acts if isinstance(a, core.Publish) and a.order.active] == ["r1"]


@pytest.mark.parametrize("method", ["paper", "improved"])
def test_every_order_routes_to_the_predicted_tour(sparse, method):
    """The routing contract: an order routed by ``assigned_tour`` is the core's prediction bit for bit,
    initially and after a loss mid-edge (finishing, turn-back or a kept remainder)."""
    s, acts = _start(sparse, k=3, method=method)
    orders = [a.order for a in acts if isinstance(a, core.Publish)]
    s, _ = _join(s, ["r1", "r2", "r3"])
    r1 = s.robots["r1"]
    st = r1.tour.steps[2]
    s, _ = _run(s, [core.Moved(t=1.0, robot="r1", plan_seq=1, tour_index=2, edge=st.edge, event="start", edges_done=(),
                               from_vertex=st.start, to_vertex=st.end)])
    s, acts = _run(s, [core.Gone(t=1.1, robot="r3"), core.Tick(t=1.2)])
    orders += [a.order for a in acts if isinstance(a, core.Publish) and a.order.active]
    assert s.plan_seq == 2
    for o in orders:
        predicted = s.robots[o.robot].predicted if o.plan_seq == 2 else None
        tour = core.order_tour(s.net, s.sp, o)
        assert tour.length == o.length
        if predicted is not None:
            assert tour == predicted
        assert o.polish is (method == "improved")


def test_keep_or_revise_follows_the_method_unless_given(sparse):
    assert core.CoreConfig(robots=1, method="paper").keep is False
    assert core.CoreConfig(robots=1, method="improved").keep is True
    assert core.CoreConfig(robots=1, method="paper", keep_or_revise=True).keep is True


def test_replaying_the_recorded_events_reaches_the_same_state_and_orders(lone):
    """Event sourcing: the same events through the core give the same orders and state."""
    import msgspec

    first = core.Started(t=0.0, config=core.CoreConfig(robots=2), mission=lone)
    events = [core.Joined(t=0.1, robot="r1"), core.Beat(t=0.1, robot="r1", state="driving", plan_seq=1),
              core.Joined(t=0.1, robot="r2"), core.Beat(t=0.1, robot="r2", state="driving", plan_seq=1),
              core.IgnoreObjects(t=0.5, ids=(lone.objects[0].id,)), core.Tick(t=0.6), core.Tick(t=9.0)]
    enc = msgspec.json.Encoder()
    dec = msgspec.json.Decoder(core.CoreEvent)
    wire = [dec.decode(enc.encode(e)) for e in [first, *events]]  # through JSON, as the recorder keeps them
    runs = []
    for stream in ([first, *events], wire):
        orders, last = [], None
        for _, state, acts in core.replay(stream):
            orders += [a.order for a in acts if isinstance(a, core.Publish)]
            last = state
        runs.append((orders, last.fingerprint()))
    assert runs[0] == runs[1]
    assert runs[0][1]["phase"] == "failed"  # r1, r2 silent from 0.1 s to 9 s: lost by heartbeat timeout


def test_step_never_changes_its_input_state(lone):
    s0, _ = _start(lone)
    s1, _ = _join(s0, ["r1", "r2"])

    def snap(s):
        return s.fingerprint(), {n: {k: getattr(r, k) for k in core.RobotRecord.__slots__} for n, r in s.robots.items()}, dict(s.orders)

    before = snap(s1)
    st = next(x for x in s1.robots["r1"].tour.steps if s1.net.edges[x.edge].required)
    s2, _ = _run(s1, [core.Moved(t=0.5, robot="r1", plan_seq=1, tour_index=0, edge=st.edge, event="finish", edges_done=(st.edge,),
                                 from_vertex=st.start, to_vertex=st.end),
                      core.Beat(t=0.6, robot="r2", state="driving", plan_seq=1), core.Gone(t=0.7, robot="r2"), core.Tick(t=0.8)])
    assert snap(s1) == before and s2.plan_seq == 2 and st.edge in s2.inspected and st.edge not in s1.inspected
