"""Plan revision, Section V: V-1..V-4 invariants, keep-or-revise, all-lost value,
bad input, no recomputation of shortest paths, purity."""

from __future__ import annotations

import random

import msgspec
import pytest

import planner.balance
import planner.krpp
import planner.network
from planner.errors import EventError
from planner.graph import build_graph
from planner.krpp import solve
from planner.mission import load
from planner.network import make_network, shortest_paths
from planner.revision import (
    AllLost,
    Changes,
    CurrentPlan,
    MissionState,
    TourProgress,
    Revision,
    initial_plan,
    revise,
    tour_remainder,
)
from tests.common import ROOT, planned

NAMES = ["r1", "r2", "r3"]


@pytest.fixture(scope="module")
def sparse():
    _, _, net, sp, plan = planned("sparse", 3, "paper")
    return net, sp, plan


def _grid(n: int = 5):
    edges = []
    for i in range(n):
        for j in range(n):
            if j + 1 < n:
                edges.append((i * n + j, i * n + j + 1, 1.0 + 0.1 * i, True))
            if i + 1 < n:
                edges.append((i * n + j, (i + 1) * n + j, 1.5, (i + j) % 2 == 0))
    net = make_network(n * n, edges, 0)
    return net, shortest_paths(net)


def _check_walk(net, tour, start, end):
    assert tour.start == start and tour.end == end
    at = start
    for s in tour.steps:
        e = net.edges[s.edge]
        assert s.start == at and {s.start, s.end} == {e.u, e.v}
        at = s.end
    assert at == end
    assert tour.length == pytest.approx(sum(net.edges[s.edge].cost for s in tour.steps))


def _check_revision(net, plan, state, changes, res):
    """Every V-1..V-4 invariant of a Revision."""
    assert isinstance(res, Revision)
    base = frozenset(net.required) if plan.required is None else plan.required
    required = (base | changes.new_required) - changes.dropped
    assert res.required == required
    groups = [set(r.group) for r in res.robots]
    flat = [e for r in res.robots for e in r.group]
    assert len(flat) == len(set(flat)), "an edge is in two groups"
    assert set(flat) == set(res.remaining), "an edge of E'_R is in no group"
    assert set(res.remaining) == required - state.inspected - set(res.committed)
    assert not set(res.committed) & state.inspected
    by_name = {rp.robot: rp for rp in plan.robots}
    live = [rp.robot for rp in plan.robots if rp.robot not in changes.lost]
    assert [r.robot for r in res.robots] == live + list(changes.added)
    for r, g in zip(res.robots, groups):
        _check_walk(net, r.tour, r.start, net.depot)
        assert g <= {s.edge for s in r.tour.steps}, f"{r.robot} does not drive its group"
        if r.added:
            assert r.start == net.depot and r.finishing is None
            continue
        rp = by_name[r.robot]
        prog = state.progress.get(r.robot, TourProgress())
        finishing, left, rest = tour_remainder(net, rp.tour, prog)
        assert r.finishing == finishing
        if r.turned_back:
            # only off an edge that needs no inspection, back to where it began
            s = rp.tour.steps[prog.step]
            assert finishing is not None and finishing not in res.committed and finishing not in res.remaining
            assert r.start == s.start and r.finish_length == pytest.approx(prog.fraction * net.edges[s.edge].cost)
            assert not r.kept
        else:
            assert r.start == rest.start and r.finish_length == pytest.approx(left)
            if prog.step < len(rp.tour.steps):
                s = rp.tour.steps[prog.step]
                assert r.start == (s.end if prog.fraction > 0 else s.start)
        if r.kept:
            assert r.tour.steps == rest.steps
    # lost robots' current edges go back into E'_R
    for name in changes.lost:
        fin, _, _ = tour_remainder(net, by_name[name].tour, state.progress.get(name, TourProgress()))
        if fin is not None and fin in required and fin not in state.inspected and fin not in res.committed:
            assert fin in res.remaining and fin in res.returned


def _midway_state(net, plan, rng, inspected_from_steps=True):
    progress = {}
    inspected = set()
    for name, rp in zip(NAMES, plan.robots):
        n = len(rp.tour.steps)
        j = rng.randrange(n + 1) if n else 0
        f = rng.choice([0.0, 0.3, 1.0]) if j < n else 0.0
        progress[name] = TourProgress(j, f)
        if inspected_from_steps:
            inspected |= {s.edge for s in rp.tour.steps[:j] if net.edges[s.edge].required}
    return MissionState(progress, frozenset(inspected))


@pytest.mark.parametrize("method", ["paper", "improved"])
def test_failure_mid_mission_repartitions_unvisited_edges(sparse, method):
    net, sp, p = sparse
    plan = initial_plan(NAMES, p.tours, p.groups)
    rng = random.Random(1)
    for _ in range(6):
        state = _midway_state(net, plan, rng)
        changes = Changes(lost=frozenset({"r2"}))
        res = revise(net, sp, plan, state, changes, method=method)
        _check_revision(net, plan, state, changes, res)


def test_single_loss_local_repair_keeps_the_untouched_robots(monkeypatch):
    """One robot lost (improved): the robots outside the repair keep the rest of their tours exactly
    (sent as is), the repaired ones drive route() of their group (what an agent reproduces)."""
    import planner.revision as rev
    from planner.krpp import route

    _, _, net, sp, p = planned("sparse", 5, "improved")
    names = [f"r{i + 1}" for i in range(5)]
    plan = initial_plan(names, p.tours, p.groups)
    monkeypatch.setattr(rev, "REPAIR_TOURS", 1)
    monkeypatch.setattr(rev, "REPAIR_LONG", 0)
    monkeypatch.setattr(rev, "REPAIR_IDLE", 0)
    rng = random.Random(3)
    repaired = 0
    for trial in range(8):
        progress, inspected = {}, set()
        for name, rp in zip(names, plan.robots):
            j = rng.randrange(len(rp.tour.steps) + 1)
            progress[name] = TourProgress(j, 0.5 if j < len(rp.tour.steps) else 0.0)
            inspected |= {s.edge for s in rp.tour.steps[:j] if net.edges[s.edge].required}
        state = MissionState(progress, frozenset(inspected))
        changes = Changes(lost=frozenset({names[trial % 5]}))
        res = revise(net, sp, plan, state, changes, method="improved")
        _check_revision(net, plan, state, changes, res)
        moved = [r for r in res.robots if not r.kept]
        assert len(moved) <= 1  # one live robot took the lost robot's edges
        for r in moved:
            repaired += 1
            assert r.routed and r.tour == route(net, sp, list(r.group), r.start, net.depot, polish=True)
        for r in res.robots:
            if r.kept:
                assert not r.routed
    assert repaired


def test_lost_robot_current_edge_returns_to_unvisited(sparse):
    net, sp, p = sparse
    plan = initial_plan(NAMES, p.tours, p.groups)
    # r1 halfway through its first required step
    j = next(i for i, s in enumerate(p.tours[0].steps) if net.edges[s.edge].required)
    edge = p.tours[0].steps[j].edge
    state = MissionState({"r1": TourProgress(j, 0.5)}, frozenset())
    lost = revise(net, sp, plan, state, Changes(lost=frozenset({"r1"})), method="paper")
    assert edge in lost.returned and edge in lost.remaining and edge not in lost.committed
    kept = revise(net, sp, plan, state, Changes(), method="paper")
    assert edge in kept.committed and edge not in kept.remaining
    assert kept.robots[0].finishing == edge and kept.robots[0].start == p.tours[0].steps[j].end


def test_representative_is_next_unvisited_group_edge(sparse):
    net, sp, p = sparse
    plan = initial_plan(NAMES, p.tours, p.groups)
    state = MissionState({n: TourProgress(len(t.steps) // 3, 0.5) for n, t in zip(NAMES, p.tours)})
    res = revise(net, sp, plan, state, Changes(lost=frozenset({"r3"})), method="paper", keep=False)
    for r, rp in zip(res.robots, plan.robots):
        _, _, rest = tour_remainder(net, rp.tour, state.progress[r.robot])
        expected = next((s.edge for s in rest.steps if s.edge in rp.group and s.edge in res.remaining), None)
        assert r.representative == expected
        if expected is not None:
            assert expected in r.group


def test_added_robot_starts_at_depot_and_gets_work(sparse):
    net, sp, p = sparse
    plan = initial_plan(NAMES, p.tours, p.groups)
    state = MissionState({n: TourProgress(2, 0.5) for n in NAMES})
    changes = Changes(added=("r4",))
    res = revise(net, sp, plan, state, changes, method="paper", keep=False)
    _check_revision(net, plan, state, changes, res)
    assert res.robots[-1].robot == "r4" and res.robots[-1].added and res.robots[-1].group


def test_dropped_edges_leave_every_group_and_new_ones_join(sparse):
    net, sp, p = sparse
    plan = initial_plan(NAMES, p.tours, p.groups)
    req = sorted(net.required)
    state = MissionState({n: TourProgress(1, 0.0) for n in NAMES}, frozenset(req[:3]))
    extra = next(e.id for e in net.edges if not e.required)
    changes = Changes(dropped=frozenset(req[5:12]), new_required=frozenset({extra}))
    res = revise(net, sp, plan, state, changes, method="paper")
    _check_revision(net, plan, state, changes, res)
    assert extra in res.remaining and not set(req[5:12]) & set(res.remaining)


def test_only_drops_never_lengthen_the_longest_remaining_tour(sparse):
    net, sp, p = sparse
    plan = initial_plan(NAMES, p.tours, p.groups)
    rng = random.Random(7)
    req = sorted(net.required)
    for _ in range(8):
        state = _midway_state(net, plan, rng)
        drop = frozenset(rng.sample(req, 6))
        before = max(tour_remainder(net, rp.tour, state.progress[rp.robot])[1] + tour_remainder(net, rp.tour, state.progress[rp.robot])[2].length for rp in plan.robots)
        res = revise(net, sp, plan, state, Changes(dropped=drop), method="paper")
        _check_revision(net, plan, state, Changes(dropped=drop), res)
        assert res.max_length <= before + 1e-6


def test_keep_or_revise_keeps_an_unchanged_plan(sparse):
    net, sp, p = sparse
    plan = initial_plan(NAMES, p.tours, p.groups)
    kept_somewhere = False
    for j in range(0, max(len(t.steps) for t in p.tours), 3):
        prog = {n: TourProgress(min(j, len(t.steps)), 0.5 if j < len(t.steps) else 0.0) for n, t in zip(NAMES, p.tours)}
        done = frozenset(s.edge for n, t in zip(NAMES, p.tours) for s in t.steps[: prog[n].step] if net.edges[s.edge].required)
        state = MissionState(prog, done)
        res = revise(net, sp, plan, state, Changes(), method="paper")
        _check_revision(net, plan, state, Changes(), res)
        carry_on = max(tour_remainder(net, rp.tour, prog[rp.robot])[1] + tour_remainder(net, rp.tour, prog[rp.robot])[2].length for rp in plan.robots)
        # nothing changed: the revised plan is never longer than carrying on
        assert res.max_length <= carry_on + 1e-6
        off = revise(net, sp, plan, state, Changes(), method="paper", keep=False)
        assert not any(r.kept for r in off.robots)
        assert res.max_length <= off.max_length + 1e-6
        for r, rp in zip(res.robots, plan.robots):
            rest = tour_remainder(net, rp.tour, prog[rp.robot])[2]
            if r.kept:
                assert r.tour.steps == rest.steps
                kept_somewhere = True
    assert kept_somewhere, "keep-or-revise never kept a tour"


def test_every_robot_lost_is_a_value(sparse):
    net, sp, p = sparse
    plan = initial_plan(NAMES, p.tours, p.groups)
    j = 4
    done = frozenset(s.edge for s in p.tours[0].steps[:j] if net.edges[s.edge].required)
    state = MissionState({"r1": TourProgress(j, 0.5)}, done)
    res = revise(net, sp, plan, state, Changes(lost=frozenset(NAMES)))
    assert isinstance(res, AllLost)
    assert res.uninspected == tuple(sorted(set(net.required) - done))
    match res:
        case AllLost(uninspected=u):
            assert u
        case _:  # pragma: no cover
            pytest.fail("not AllLost")
    # ... unless a robot joins in the same instant
    rescue = revise(net, sp, plan, state, Changes(lost=frozenset(NAMES), added=("r4",)))
    assert isinstance(rescue, Revision) and set(rescue.robots[0].group) == set(net.required) - done


def test_revision_never_recomputes_shortest_paths(sparse, monkeypatch):
    net, sp, p = sparse
    plan = initial_plan(NAMES, p.tours, p.groups)
    calls = []

    def forbidden(*a, **k):
        calls.append(a)
        raise AssertionError("shortest paths recomputed")

    monkeypatch.setattr(planner.network, "shortest_paths", forbidden)
    seen = []
    real_route = planner.krpp.route

    def spy(net_, sp_, *a, **k):
        seen.append(sp_)
        return real_route(net_, sp_, *a, **k)

    monkeypatch.setattr(planner.krpp, "route", spy)
    monkeypatch.setattr(planner.balance, "route", spy)  # the balance phase routes its own groups
    state = MissionState({n: TourProgress(2, 0.5) for n in NAMES})
    for changes in (Changes(lost=frozenset({"r1"}), added=("r4",)), Changes(lost=frozenset({"r1"}))):  # full, local repair
        seen.clear()
        res = revise(net, sp, plan, state, changes, method="improved")
        assert isinstance(res, Revision)
        assert not calls
        assert seen and all(s is sp for s in seen)


def test_revise_is_pure_and_deterministic(sparse):
    net, sp, p = sparse
    plan = initial_plan(NAMES, p.tours, p.groups)
    state = MissionState({n: TourProgress(5, 0.25) for n in NAMES}, frozenset(sorted(net.required)[:4]))
    changes = Changes(lost=frozenset({"r3"}), added=("r4",), dropped=frozenset(sorted(net.required)[-3:]))
    snap = [msgspec.json.encode(x) for x in (plan, state, changes)]
    a = revise(net, sp, plan, state, changes)
    b = revise(net, sp, plan, state, changes)
    assert msgspec.json.encode(a) == msgspec.json.encode(b)
    assert [msgspec.json.encode(x) for x in (plan, state, changes)] == snap


def test_duplicate_and_stale_changes_are_rejected(sparse):
    net, sp, p = sparse
    plan = initial_plan(NAMES, p.tours, p.groups)
    state = MissionState({n: TourProgress(2, 0.5) for n in NAMES})
    res = revise(net, sp, plan, state, Changes(lost=frozenset({"r2"})))
    # a duplicated "r2 lost" against the revised plan: r2 is no longer in it
    with pytest.raises(EventError, match="unknown robot 'r2'"):
        revise(net, sp, res.plan, MissionState(), Changes(lost=frozenset({"r2"})))
    with pytest.raises(EventError, match="robot 'r1' already exists"):
        revise(net, sp, plan, state, Changes(added=("r1",)))
    with pytest.raises(EventError, match="duplicate added robots"):
        revise(net, sp, plan, state, Changes(added=("r9", "r9")))
    with pytest.raises(EventError, match="progress step 999"):
        revise(net, sp, plan, MissionState({"r1": TourProgress(999, 0.0)}), Changes())
    with pytest.raises(EventError, match="fraction 1.5"):
        revise(net, sp, plan, MissionState({"r1": TourProgress(0, 1.5)}), Changes())
    with pytest.raises(EventError, match="dropped edge 100000"):
        revise(net, sp, plan, state, Changes(dropped=frozenset({100000})))
    with pytest.raises(EventError, match="unknown robot 'ghost'"):
        revise(net, sp, plan, MissionState({"ghost": TourProgress()}), Changes())


def test_revised_plan_feeds_the_next_revision():
    net, sp = _grid(5)
    p = solve(net, sp, 3, method="paper")
    plan = initial_plan(NAMES, p.tours, p.groups)
    rng = random.Random(3)
    inspected: set[int] = set()
    names = list(NAMES)
    for round_ in range(4):
        progress = {}
        for rp in plan.robots:
            n = len(rp.tour.steps)
            j = rng.randrange(n + 1) if n else 0
            progress[rp.robot] = TourProgress(j, 0.0)
            inspected |= {s.edge for s in rp.tour.steps[:j] if s.edge in (plan.required or net.required)}
        state = MissionState(progress, frozenset(inspected))
        lost = frozenset({names[0]}) if round_ % 2 == 0 and len(names) > 1 else frozenset()
        added = (f"r{10 + round_}",) if round_ % 2 else ()
        changes = Changes(lost=lost, added=added)
        res = revise(net, sp, plan, state, changes, method="paper")
        _check_revision(net, plan, state, changes, res)
        names = [r.robot for r in res.robots]
        plan = res.plan
    assert isinstance(plan, CurrentPlan)


# ---------------------------------------------------------------------------
# new objects: mapping the inspection state and positions onto a rebuilt graph
# ---------------------------------------------------------------------------


def test_remap_state_by_coverage():
    from planner.revision import edge_views, nearest_free_vertex, remap_state
    from planner.shapes import shape_of

    mission = load(ROOT / "missions" / "sparse.toml")
    graph = build_graph(mission)
    objs = list(mission.objects)
    views = edge_views(graph, objs, mission.sensor)
    required = [e for e in graph.edges if e.required]
    assert set(views) <= {e.id for e in required} and views
    # nothing driven: nothing done; everything driven: every edge that inspects something is done
    assert remap_state(graph, objs, mission.sensor, [], views=views) == frozenset()
    everything = [list(e.waypoints) for e in required]
    done_all = remap_state(graph, objs, mission.sensor, everything, views=views)
    sees = {eid for eid, v in views.items() if any(b > a for arcs in v.values() for a, b in arcs)}
    assert done_all == sees
    # the west group's edges only: exactly edges whose inspected boundary is on the west group can be done
    west = [e for e in required if e.objects and all(o.startswith("west") for o in e.objects)]
    done = remap_state(graph, objs, mission.sensor, [list(e.waypoints) for e in west], views=views)
    assert {e.id for e in west} & sees <= done
    for eid in done:
        assert all(o.startswith("west") for o in graph.edges[eid].objects)
    # ignoring the objects an edge inspects does not make it "done" by itself
    assert remap_state(graph, objs, mission.sensor, [list(e.waypoints) for e in west], views=views, ignored=frozenset({"east-1"})) == done
    # positions: the depot maps onto the depot vertex; a point whose nearest vertices are behind an object does not
    d = graph.vertices[graph.depot]
    shapes = [shape_of(o) for o in objs]
    assert nearest_free_vertex(graph, (d.x, d.y), shapes) == graph.depot
    for v in graph.vertices[:10]:
        got = nearest_free_vertex(graph, (v.x + 0.5, v.y + 0.5), shapes)
        gv = graph.vertices[got]
        from shapely.geometry import LineString

        seg = LineString([(v.x + 0.5, v.y + 0.5), (gv.x, gv.y)])
        assert not any(s.intersects(seg) and not s.touches(seg) for s in shapes)


def test_robot_on_a_useless_edge_turns_back(sparse):
    net, sp, p = sparse
    plan = initial_plan(NAMES, p.tours, p.groups)
    tour = p.tours[0]
    # a deadhead step of r1 heading away from the depot
    j = max(
        (i for i, s in enumerate(tour.steps) if not net.edges[s.edge].required),
        key=lambda i: sp.distance(tour.steps[i].end, net.depot) - sp.distance(tour.steps[i].start, net.depot),
    )
    s = tour.steps[j]
    assert sp.distance(s.end, net.depot) > sp.distance(s.start, net.depot)
    done = frozenset(x.edge for x in tour.steps[:j] if net.edges[x.edge].required)
    rest = {x.edge for x in tour.steps[j:] if net.edges[x.edge].required} - done
    state = MissionState({"r1": TourProgress(j, 0.1)}, done)
    changes = Changes(dropped=frozenset(rest), lost=frozenset({"r2", "r3"}))
    res = revise(net, sp, plan, state, changes, method="paper", turn_back=True)
    _check_revision(net, plan, state, changes, res)
    r1 = res.robots[0]
    assert r1.turned_back and r1.start == s.start
    strict = revise(net, sp, plan, state, changes, method="paper")  # the paper: always finish the edge
    _check_revision(net, plan, state, changes, strict)
    assert not strict.robots[0].turned_back and strict.robots[0].start == s.end
    assert r1.remaining_length < strict.robots[0].remaining_length


def test_nearest_free_vertex_goes_around_a_blocking_object():
    from shapely.geometry import box

    from planner.graph import InspectionGraph, Vertex
    from planner.revision import nearest_free_vertex

    wall = box(4.0, -3.0, 6.0, 3.0)
    behind = Vertex(0, 10.0, 0.0)  # nearest, but the straight segment crosses the wall
    clear = Vertex(1, -15.0, 0.0)
    graph = InspectionGraph((behind, clear), (), 1, 1, 0)
    assert nearest_free_vertex(graph, (0.0, 0.0), [wall]) == 1
    assert nearest_free_vertex(graph, (0.0, 0.0), []) == 0
    # touching the wall's boundary is not entering it
    graph2 = InspectionGraph((Vertex(0, 4.0, 5.0), clear), (), 1, 1, 0)
    assert nearest_free_vertex(graph2, (4.0, -5.0), [wall]) == 0
    # every vertex behind the wall: None
    graph3 = InspectionGraph((behind, Vertex(1, 12.0, 1.0)), (), 0, 1, 0)
    assert nearest_free_vertex(graph3, (0.0, 0.0), [wall]) is None
