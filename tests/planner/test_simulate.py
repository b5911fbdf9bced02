"""The mission simulator with plan revision: the paper's examples (VI-B failure,
VI-C ignored regions) on the sparse mission, and a seeded property test of 300+
random scenarios with every kind of event."""

from __future__ import annotations

import math
import random

import msgspec
import pytest

from planner.coverage import coverage, path_intrusions
from planner.errors import EventError, MissionError
from planner.events import Event
from planner.graph import build_graph
from planner.krpp import solve
from planner.mission import check_new_objects
from planner.network import network_from_graph, shortest_paths
from planner.revision import edge_views
from planner.simulate import simulate
from tests.common import circle, planned, random_mission, square

CENTRE = ("centre-tank", "centre-block", "centre-silo")


def _east(mission, n=3):
    """The ids of the n rightmost objects (by their rightmost point)."""
    from planner.shapes import shape_of

    return tuple(sorted(mission.objects, key=lambda o: -shape_of(o).bounds[2])[i].id for i in range(n))


@pytest.fixture(scope="module")
def sparse():
    return planned("sparse", 3, "paper")


# ---------------------------------------------------------------------------
# invariants of a finished simulation
# ---------------------------------------------------------------------------


def check_result(mission, res, events, recompute=True):
    depot = tuple(mission.depot.position)
    objects = {o.id: o for o in res.objects}
    # no path enters an object (an added object only from the time it exists)
    for r in res.robots:
        wp = [tuple(p) for p in r.waypoints]
        assert r.times == tuple(sorted(r.times)), f"{r.robot}: time runs backwards"
        base = [o for oid, o in objects.items() if oid not in res.added_at]
        assert not path_intrusions(base, [wp]) if len(wp) >= 2 else True, f"{r.robot} enters an object"
        for oid, t in res.added_at.items():
            after = [p for p, ti in zip(wp, r.times) if ti >= t - 1e-9]
            if len(after) >= 2:
                assert not path_intrusions([objects[oid]], [after]), f"{r.robot} enters added {oid}"
    # survivors end at the depot; failed ones are partial
    for r in res.robots:
        if r.status in ("done", "retasked"):
            assert math.dist(r.waypoints[-1], depot) < 1e-6, f"{r.robot} ({r.status}) ends at {r.waypoints[-1]}"
            assert not r.partial
        else:
            assert r.partial
    # every revision partitions what remained: no required edge lost or counted twice
    for rv in res.revisions:
        req = set(rv.required)
        ins = set(rv.inspected)
        com = set(rv.committed)
        assert ins <= req and com <= req and not ins & com
        if rv.result == "revised":
            flat = [e for g in rv.groups.values() for e in g]
            assert len(flat) == len(set(flat)), "an edge in two groups"
            assert set(flat) | ins | com == req, "a required edge lost"
            assert not set(flat) & (ins | com), "a done edge assigned again"
        else:
            assert set(rv.uninspected) == req - ins
    # 100% of what remains required is inspected, unless every robot was lost
    ignored = {i for e in events if e.kind == "ignore" and e.t <= res.makespan for i in e.ids} & set(res.ignored)
    assert set(res.required_objects) == set(objects) - set(res.ignored) and ignored == set(res.ignored)
    if not res.all_lost:
        assert res.uninspected == ()
        assert res.coverage_pct == pytest.approx(100.0, abs=1e-9)
        if recompute:  # independently of the simulator's own figure
            live = [objects[oid] for oid in res.required_objects]
            paths = [list(r.waypoints) for r in res.robots if len(r.waypoints) >= 2]
            rep = coverage(live, mission.sensor, paths)
            assert rep.overall_pct == pytest.approx(100.0, abs=1e-9), rep.per_object
            assert res.coverage_pct == pytest.approx(rep.overall_pct)
    else:
        assert res.uninspected
        assert any(rv.result == "all_lost" for rv in res.revisions)
    # applied events are in the log in time order
    ts = [e.t for e in res.events]
    assert ts == sorted(ts) and len(res.events) == len(events)


# ---------------------------------------------------------------------------
# the paper's examples (Section VI-B, VI-C)
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("method", ["paper", "improved"])
def test_robot_failure_vi_b(sparse, method):
    mission, graph, net, sp, plan = sparse
    T = plan.max_length / mission.team.speed
    events = [Event(0.4 * T, "fail", robot="r1")]
    res = simulate(mission, graph, net, sp, plan, events, method=method)
    check_result(mission, res, events)
    r1 = res.robots[0]
    assert r1.status == "failed" and r1.times[-1] == pytest.approx(0.4 * T)
    assert r1.length == pytest.approx(0.4 * T * mission.team.speed)
    assert [r.status for r in res.robots[1:]] == ["done", "done"]
    assert res.revisions[0].result == "revised" and set(res.revisions[0].groups) == {"r2", "r3"}


@pytest.mark.parametrize("method", ["paper", "improved"])
@pytest.mark.parametrize("which", ["centre", "east"])
@pytest.mark.parametrize("at", [0.2, 0.5, 0.8])
def test_ignoring_objects_mid_task_vi_c(sparse, which, at, method):
    mission, graph, net, sp, plan = sparse
    ids = CENTRE if which == "centre" else _east(mission)
    assert all(i in {o.id for o in mission.objects} for i in ids)
    T = plan.max_length / mission.team.speed
    base = simulate(mission, graph, net, sp, plan, [], method=method)
    events = [Event(at * T, "ignore", ids=ids)]
    res = simulate(mission, graph, net, sp, plan, events, method=method)
    check_result(mission, res, events)
    assert set(res.ignored) == set(ids) and not set(ids) & set(res.required_objects)
    if method == "improved":
        # keep-or-revise (on for improved) never lengthens the mission; the paper's revision
        # (keep-or-revise off) may: ignoring the centre at 0.5 T gives 490.6 s against 452.0 s
        assert res.makespan <= base.makespan + 1e-6
    assert base.makespan == pytest.approx(base.planned_makespan)


def test_no_events_drives_the_plan(sparse):
    mission, graph, net, sp, plan = sparse
    res = simulate(mission, graph, net, sp, plan, [])
    check_result(mission, res, [])
    for r, t in zip(res.robots, plan.tours):
        assert r.length == pytest.approx(t.length)


# ---------------------------------------------------------------------------
# stale and duplicate events, same instant, all lost, bad events
# ---------------------------------------------------------------------------


def test_stale_and_duplicate_events(sparse):
    mission, graph, net, sp, plan = sparse
    T = plan.max_length / mission.team.speed
    events = [
        Event(0.3 * T, "fail", robot="r1"),
        Event(0.3 * T, "fail", robot="r1"),  # duplicate, same instant
        Event(0.4 * T, "retask", robot="r1"),  # already failed
        Event(0.4 * T, "ignore", ids=("west-tank",)),
        Event(0.5 * T, "ignore", ids=("west-tank",)),  # already ignored
        Event(5 * T, "add_robot"),  # after the end
    ]
    res = simulate(mission, graph, net, sp, plan, events)
    check_result(mission, res, events)
    applied = [e.applied for e in res.events]
    assert applied == [True, False, False, True, False, False]
    assert "stale" in res.events[1].detail and "stale" in res.events[-1].detail
    assert len(res.revisions) == 2
    assert [r.robot for r in res.robots] == ["r1", "r2", "r3"]  # the late robot never joined


def test_losses_and_joins_of_an_instant_fold_into_its_first_command(sparse):
    """As the live supervisor: the fail and the joins of an instant are revised with the first
    command (the retask); the ignore, a second command, is a revision of its own."""
    mission, graph, net, sp, plan = sparse
    T = plan.max_length / mission.team.speed
    t = 0.35 * T
    events = [Event(t, "fail", robot="r2"), Event(t, "retask", robot="r3"), Event(t, "add_robot"), Event(t, "add_robot"), Event(t, "ignore", ids=CENTRE)]
    res = simulate(mission, graph, net, sp, plan, events)
    check_result(mission, res, events)
    assert len(res.revisions) == 2
    assert {e.kind: e.revision for e in res.events} == {"fail": 0, "retask": 0, "add_robot": 0, "ignore": 1}
    assert set(res.revisions[0].groups) == set(res.revisions[1].groups) == {"r1", "r4", "r5"}
    # only losses and joins: one revision, at the instant's tick
    only = [Event(t, "fail", robot="r2"), Event(t, "add_robot"), Event(t, "fail", robot="r3")]
    res1 = simulate(mission, graph, net, sp, plan, only)
    check_result(mission, res1, only)
    assert len(res1.revisions) == 1 and {e.revision for e in res1.events} == {0}
    assert set(res1.revisions[0].groups) == {"r1", "r4"}
    assert {r.robot: r.status for r in res.robots} == {"r1": "done", "r2": "failed", "r3": "retasked", "r4": "done", "r5": "done"}
    # the added robot can then be failed by name
    events2 = events + [Event(0.5 * T, "fail", robot="r4")]
    res2 = simulate(mission, graph, net, sp, plan, events2)
    check_result(mission, res2, events2)
    assert {r.robot: r.status for r in res2.robots}["r4"] == "failed"


def test_every_robot_lost_reports_uninspected_edges(sparse):
    mission, graph, net, sp, plan = sparse
    T = plan.max_length / mission.team.speed
    events = [Event(0.2 * T, "fail", robot="r1"), Event(0.2 * T, "retask", robot="r2"), Event(0.3 * T, "fail", robot="r3")]
    res = simulate(mission, graph, net, sp, plan, events)
    check_result(mission, res, events)
    assert res.all_lost and res.uninspected
    assert set(res.uninspected) <= set(net.required)
    assert res.revisions[-1].result == "all_lost" and res.revisions[-1].uninspected == res.uninspected
    assert res.coverage_pct < 100.0
    # the mission has failed (as the live core): a robot joining later finds it over
    events2 = events + [Event(0.6 * T, "add_robot")]
    res2 = simulate(mission, graph, net, sp, plan, events2)
    check_result(mission, res2, events2)
    assert res2.all_lost and res2.uninspected == res.uninspected
    assert not res2.events[-1].applied and "stale: the mission ended" in res2.events[-1].detail
    assert [r.robot for r in res2.robots] == ["r1", "r2", "r3"]


def test_retasked_robot_drives_home_without_inspecting(sparse):
    mission, graph, net, sp, plan = sparse
    T = plan.max_length / mission.team.speed
    events = [Event(0.3 * T, "retask", robot="r1")]
    res = simulate(mission, graph, net, sp, plan, events)
    check_result(mission, res, events)
    r1 = res.robots[0]
    assert r1.status == "retasked" and r1.length < plan.tours[0].length


def test_bad_events_raise(sparse):
    mission, graph, net, sp, plan = sparse
    with pytest.raises(EventError, match="unknown robot 'r9'"):
        simulate(mission, graph, net, sp, plan, [Event(1.0, "fail", robot="r9")])
    with pytest.raises(EventError, match="unknown robot 'r4'"):
        # r4 joins only later
        simulate(mission, graph, net, sp, plan, [Event(1.0, "fail", robot="r4"), Event(2.0, "add_robot")])
    with pytest.raises(EventError, match="unknown object id 'nope'"):
        simulate(mission, graph, net, sp, plan, [Event(1.0, "ignore", ids=("nope",))])
    with pytest.raises(EventError, match="time -1"):
        simulate(mission, graph, net, sp, plan, [Event(-1.0, "add_robot")])
    overlap = circle("blob", (25.0, 30.0), 5.0)  # on top of west-tank
    with pytest.raises(EventError, match="blob"):
        simulate(mission, graph, net, sp, plan, [Event(1.0, "add_object", objects=(overlap,))])


def test_added_object_is_inspected(sparse):
    mission, graph, net, sp, plan = sparse
    T = plan.max_length / mission.team.speed
    new = circle("new-tank", (100.0, 20.0), 6.0)
    check_new_objects(mission, [new])
    events = [Event(0.3 * T, "add_object", objects=(new,))]
    res = simulate(mission, graph, net, sp, plan, events)
    check_result(mission, res, events)
    assert "new-tank" in res.required_objects and res.revisions[0].rebuilt
    assert res.added_at == {"new-tank": pytest.approx(0.3 * T)}
    # state carried over: edges already inspected by coverage count as done
    assert res.revisions[0].inspected


def test_simulate_is_deterministic_and_pure(sparse):
    mission, graph, net, sp, plan = sparse
    T = plan.max_length / mission.team.speed
    events = [Event(0.3 * T, "fail", robot="r2"), Event(0.5 * T, "add_robot")]
    snap = msgspec.json.encode(plan), msgspec.json.encode(mission)
    a = simulate(mission, graph, net, sp, plan, events)
    b = simulate(mission, graph, net, sp, plan, events)
    assert msgspec.json.encode(a.robots) == msgspec.json.encode(b.robots)
    assert (msgspec.json.encode(plan), msgspec.json.encode(mission)) == snap


# ---------------------------------------------------------------------------
# seeded property test: >= 300 random scenarios
# ---------------------------------------------------------------------------

N_MISSIONS = 30
SCENARIOS_PER_MISSION = 10


def _new_object_pool(rng, mission, n=2):
    """A few objects that can be added to ``mission`` (checked like an object file)."""
    from planner.shapes import shape_of

    shapes = [shape_of(o) for o in mission.objects]
    minx = min(s.bounds[0] for s in shapes) - 20
    maxx = max(s.bounds[2] for s in shapes) + 20
    miny = min(s.bounds[1] for s in shapes) - 20
    maxy = max(s.bounds[3] for s in shapes) + 20
    out = []
    for i in range(400):
        if len(out) == n:
            break
        c = (rng.uniform(minx, maxx), rng.uniform(miny, maxy))
        obj = circle(f"new-{len(out)}", c, rng.uniform(3.0, 7.0)) if rng.random() < 0.5 else square(f"new-{len(out)}", c, rng.uniform(5.0, 10.0))
        try:
            check_new_objects(mission, out + [obj])
        except MissionError:
            continue
        out.append(obj)
    return out


def _scenario(rng, k, T, ids, pool):
    """Up to three events of every kind, some at the same instant."""
    times: list[float] = []

    def when():
        if times and rng.random() < 0.3:
            return rng.choice(times)  # same instant as an earlier event
        t = rng.uniform(0.0, 1.05) * T
        times.append(t)
        return t

    raw = []
    for kind in ("fail", "retask", "add_robot", "ignore", "add_object"):
        n = rng.choice([0, 0, 1, 1, 2, 3]) if kind != "add_object" else rng.choice([0, 0, 0, 0, 1, 2])
        for _ in range(n):
            raw.append((when(), kind))
    raw.sort(key=lambda x: x[0])
    events = []
    names = [f"r{i + 1}" for i in range(k)]
    used_pool = 0
    for t, kind in raw:
        if kind in ("fail", "retask"):
            events.append(Event(t, kind, robot=rng.choice(names)))
        elif kind == "add_robot":
            events.append(Event(t, kind))
            names.append(f"r{len(names) + 1}")
        elif kind == "ignore":
            events.append(Event(t, kind, ids=tuple(rng.sample(ids, rng.randint(1, min(3, len(ids)))))))
        elif used_pool < len(pool):
            events.append(Event(t, kind, objects=(pool[used_pool],)))
            used_pool += 1
    return events


def test_random_scenarios_property():
    rng = random.Random(20061)
    built: dict = {}

    def build(m):
        key = msgspec.json.encode(m)
        if key not in built:
            built[key] = build_graph(m)
        return built[key]

    seen_views: dict = {}

    def views(graph, objects, sensor):
        # graphs come from `built`, so their identity is stable within this test
        if id(graph) not in seen_views:
            seen_views[id(graph)] = edge_views(graph, objects, sensor)
        return seen_views[id(graph)]

    count = 0
    all_lost_seen = 0
    kinds_seen: set[str] = set()
    same_instant = 0
    for mi in range(N_MISSIONS):
        mission = random_mission(rng, rng.randint(1, 8), tight=mi % 3 == 0)
        graph = build(mission)
        net = network_from_graph(graph)
        sp = shortest_paths(net)
        pool = _new_object_pool(rng, mission)
        ids = [o.id for o in mission.objects]
        plans = {}
        for si in range(SCENARIOS_PER_MISSION):
            k = rng.randint(1, 6)
            if k not in plans:
                plans[k] = solve(net, sp, k, method="paper")
            plan = plans[k]
            T = plan.max_length / mission.team.speed
            if si == SCENARIOS_PER_MISSION - 1 and mi % 5 == 0:
                # lose every robot at one instant
                events = [Event(0.3 * T, "fail" if i % 2 == 0 else "retask", robot=f"r{i + 1}") for i in range(k)]
            else:
                events = _scenario(rng, k, T, ids, pool)
            method = "improved" if si % 3 == 0 else "paper"
            res = simulate(mission, graph, net, sp, plan, events, method=method, build=build, views_fn=views)
            # coverage_pct is planner.coverage over the objects still required (checked above)
            check_result(mission, res, events, recompute=si % 4 == 0)
            count += 1
            all_lost_seen += res.all_lost
            kinds_seen |= {e.kind for e in res.events if e.applied}
            ts = [e.t for e in events]
            same_instant += len(ts) != len(set(ts))
    assert count >= 300
    assert all_lost_seen >= 1
    assert kinds_seen == {"fail", "retask", "add_robot", "ignore", "add_object"}
    assert same_instant >= 30


def test_added_object_with_loss_at_the_same_instant_and_a_robot_returning(sparse):
    mission, graph, net, sp, plan = sparse
    T = plan.max_length / mission.team.speed
    new = circle("new-tank", (100.0, 20.0), 6.0)
    events = [
        Event(0.2 * T, "retask", robot="r3"),
        Event(0.3 * T, "add_object", objects=(new,)),
        Event(0.3 * T, "fail", robot="r1"),
        Event(0.3 * T, "add_robot"),
    ]
    res = simulate(mission, graph, net, sp, plan, events)
    check_result(mission, res, events)
    assert len(res.revisions) == 2 and res.revisions[1].rebuilt
    assert set(res.revisions[1].groups) == {"r2", "r4"}
    assert {r.robot: r.status for r in res.robots} == {"r1": "failed", "r2": "done", "r3": "retasked", "r4": "done"}


# ---------------------------------------------------------------------------
# same core: simulate's orders are the ones the live core gives in the same state
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("method", ["paper", "improved"])
def test_simulate_orders_are_the_live_cores_at_each_event(sparse, method):
    """Record every core step of a simulation with --fail, --ignore and --add-object, send the
    events through the supervisor's CoreRecord wire format, and replay them through a fresh core
    (no caches, as ``log check`` does): at every step, in the recorded state before it, the core
    publishes exactly the orders simulate applied, and reaches the same state."""
    from executive.messages import CoreRecord
    from planner import mission_core as core

    mission, graph, net, sp, plan = planned("sparse", 3, method)  # the method's graph and plan, as a live core makes them
    T = plan.max_length / mission.team.speed
    new = circle("new-tank", (100.0, 20.0), 6.0)
    events = [Event(0.3 * T, "fail", robot="r1"), Event(0.45 * T, "ignore", ids=CENTRE),
              Event(0.6 * T, "add_object", objects=(new,)), Event(0.7 * T, "retask", robot="r3"), Event(0.7 * T, "add_robot")]
    steps = []
    built: dict = {}

    def build(m):  # a cache: the replay below builds without it
        key = msgspec.json.encode(m)
        if key not in built:
            built[key] = build_graph(m, graph="paper" if method == "paper" else "cover")  # the method's graph, as the core builds
        return built[key]

    res = simulate(mission, graph, net, sp, plan, events, method=method, build=build, views_fn=edge_views,
                   trace=lambda *x: steps.append(x))
    check_result(mission, res, events)
    assert res.revisions and [rv.rebuilt for rv in res.revisions].count(True) == 1

    def orders(actions):
        return [a.order for a in actions if isinstance(a, core.Publish)]

    # 1. the recorded state before each revising event gives the same orders again (the core is a function of it)
    revising = [(before, ev, acts) for before, ev, _, acts in steps if before is not None and any(isinstance(a, core.Emit) and a.kind == "replanned" for a in acts)]
    assert {type(ev).__name__ for _, ev, _ in revising} >= {"Tick", "IgnoreObjects", "AddObjects", "RemoveRobot"}
    for before, ev, acts in revising:
        _, again = core.step(before, ev)
        assert orders(again) == orders(acts) != []
    # 2. what a live supervisor records, replayed by a fresh core, publishes the same orders at every step
    wire = [msgspec.json.decode(msgspec.json.encode(CoreRecord(seq=i + 1, event=ev)), type=CoreRecord).event
            for i, (_, ev, _, _) in enumerate(steps)]
    assert wire == [ev for _, ev, _, _ in steps]
    replayed = list(core.replay(wire, plan=plan))
    assert len(replayed) == len(steps)
    for (ev, state, acts), (_, _, sim_state, sim_acts) in zip(replayed, steps):
        assert orders(acts) == orders(sim_acts), f"{type(ev).__name__} at t = {ev.t}"
        assert state.fingerprint() == sim_state.fingerprint()
        assert not [a for a in acts if isinstance(a, core.Emit) and a.kind in ("tour_mismatch", "planner_error")]
    # 3. the revisions simulate reports are the orders the core published (groups, per revision, in order)
    revised = [acts for _, _, acts in replayed if any(isinstance(a, core.Emit) and a.kind == "replanned" for a in acts)]
    assert [{o.robot: o.edges for o in orders(acts) if o.active} for acts in revised] == [rv.groups for rv in res.revisions]
    # 4. the live core (no plan handed in) routes its initial orders to the very tours simulate drove
    if method != "paper":
        return
    live, first = core.start(replayed[0][0], graph=graph, net=net, sp=sp)
    for o, tour in zip(orders(first), plan.tours):
        assert core.order_tour(net, sp, o).steps == tour.steps
