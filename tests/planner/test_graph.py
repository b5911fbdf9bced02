"""The inspection graph of Section III: invariants on canonical shapes, shipped missions and random fields."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest
import shapely

from planner.cover_variants import COVER_VARIANTS
from planner.coverage import RADIAL_SLACK, coverage
from planner.graph import Edge, InspectionGraph, build_graph, build_graph_timed
from planner.mission import Mission, load
from planner.shapes import shapes_of
from tests.common import (
    CANONICAL,
    ROOT,
    SHIPPED_MISSIONS,
    circle,
    ellipse,
    mission_from,
    random_mission,
    square,
    translated,
)

REQUIRED_KINDS = {"gvg", "direct", "tangent", "boundary"}


def _required(g: InspectionGraph) -> list[Edge]:
    return [e for e in g.edges if e.required]


def _components(g: InspectionGraph) -> list[int]:
    parent = list(range(len(g.vertices)))

    def find(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for e in g.edges:
        parent[find(e.u)] = find(e.v)
    return [find(i) for i in range(len(g.vertices))]


def check_structure(m: Mission, g: InspectionGraph) -> None:
    """Ids, ends, costs, kinds; connectivity edges straight, free and Euclidean; graph connected."""
    assert all(v.id == i for i, v in enumerate(g.vertices))
    assert all(e.id == i for i, e in enumerate(g.edges))
    assert 0 <= g.depot < len(g.vertices)
    d = g.vertices[g.depot]
    assert (d.x, d.y) == pytest.approx(tuple(m.depot.position))
    ids = {o.id for o in m.objects}
    xy = np.array([(v.x, v.y) for v in g.vertices])
    assert all(0 <= e.u < len(xy) and 0 <= e.v < len(xy) for e in g.edges)
    for e in _required(g):
        wp = np.asarray(e.waypoints)
        assert len(wp) >= 2
        assert np.abs(wp[0] - xy[e.u]).max() <= 1e-9 and np.abs(wp[-1] - xy[e.v]).max() <= 1e-9
        length = float(np.hypot(*np.diff(wp, axis=0).T).sum())
        assert abs(e.cost - length) <= 1e-9 * max(1.0, length)
        assert e.kind in REQUIRED_KINDS
        assert e.objects and set(e.objects) <= ids
    conn = [e for e in g.edges if not e.required]
    assert all(e.kind == "connect" and e.objects == () and len(e.waypoints) == 2 for e in conn)
    if conn:
        uv = np.array([(e.u, e.v) for e in conn])
        wp = np.array([e.waypoints for e in conn])
        assert np.abs(wp[:, 0] - xy[uv[:, 0]]).max() <= 1e-9 and np.abs(wp[:, 1] - xy[uv[:, 1]]).max() <= 1e-9
        cost = np.array([e.cost for e in conn])
        assert np.allclose(cost, np.hypot(*(xy[uv[:, 1]] - xy[uv[:, 0]]).T), rtol=1e-9, atol=1e-9)
    # Every vertex is reachable from the depot through E_R ∪ E_C.
    comp = _components(g)
    assert set(comp) == {comp[g.depot]}


def check_connectivity_edges(m: Mission, g: InspectionGraph, *, complete: bool) -> None:
    """No connectivity edge crosses an object; with ``complete``, every free pair is an edge."""
    shapes = shapes_of(list(m.objects))
    tree = shapely.STRtree(shapes)
    conn = [e for e in g.edges if not e.required]
    if conn:
        lines = shapely.linestrings(np.array([e.waypoints for e in conn]))
        hit = tree.query(lines, predicate="intersects")[0]
        assert len(hit) == 0, f"connect edges {[conn[k].id for k in hit[:5]]} meet an object"
    if complete:
        have = {(min(e.u, e.v), max(e.u, e.v)) for e in conn}
        xy = np.array([(v.x, v.y) for v in g.vertices])
        iu, iv = np.triu_indices(len(xy), 1)
        lines = shapely.linestrings(np.stack([xy[iu], xy[iv]], axis=1))
        blocked = np.zeros(len(iu), dtype=bool)
        blocked[tree.query(lines, predicate="intersects")[0]] = True
        for a, b, bl in zip(iu.tolist(), iv.tolist(), blocked.tolist()):
            if not bl:
                assert (a, b) in have, f"free pair {a}-{b} has no connectivity edge"


def check_required_geometry(m: Mission, g: InspectionGraph, *, whole: bool = False) -> None:
    """Required polylines: >= r_min (1 - 1e-3) from every object, within r_max of what they inspect:
    with ``whole`` (the paper's graph) all of the polyline, else some point of it (a cover graph's
    S_min piece of one object may also inspect a stretch of a neighbour)."""
    r_min, r_max = m.sensor.r_min, m.sensor.r_max
    shapes = shapes_of(list(m.objects))
    by_id = dict(zip((o.id for o in m.objects), shapes))
    union = shapely.union_all(shapes)
    for e in _required(g):
        line = shapely.LineString(e.waypoints)
        assert line.distance(union) >= r_min * (1 - 1e-3), f"edge {e.id} ({e.kind}) too close to an object"
        pts = shapely.points(np.asarray(e.waypoints))
        for oid in e.objects:
            # Distance to a convex set is convex along a segment: the vertices bound it.
            far = float(shapely.distance(pts, by_id[oid]).max()) if whole else line.distance(by_id[oid])
            assert far <= r_max * (1 + (1e-9 if whole else RADIAL_SLACK)), f"edge {e.id} ({e.kind}) is {far} from {oid}"


def check_coverage(m: Mission, g: InspectionGraph) -> None:
    rep = coverage(m.objects, m.sensor, [e.waypoints for e in _required(g)])
    assert not rep.intrusions
    assert rep.overall_pct == pytest.approx(100.0), {k: v for k, v in rep.uncovered.items() if v}
    assert min(rep.per_object.values()) == pytest.approx(100.0)


def check_all(m: Mission, g: InspectionGraph, *, complete: bool = True, whole: bool = False) -> None:
    check_structure(m, g)
    check_required_geometry(m, g, whole=whole)
    check_connectivity_edges(m, g, complete=complete)
    check_coverage(m, g)


# ---- canonical shapes --------------------------------------------------------


@pytest.mark.parametrize(
    "obj",
    [circle("c", (40.0, 40.0), 8.0), ellipse("e", (40.0, 40.0), (12.0, 5.0), 25.0)],
    ids=["circle", "ellipse"],
)
def test_lone_round_object_is_one_loop_split_at_four_cardinal_points(obj):
    m = mission_from([obj])
    g = build_graph(m)
    check_all(m, g)
    req = _required(g)
    assert len(req) == 4 and {e.kind for e in req} == {"boundary"}
    assert len(g.vertices) == 5  # four tangent vertices and the depot
    assert (g.inspection_regions, g.multiview_regions) == (1, 0)
    # The four vertices are the extreme points of the loop in x and y.
    loop = np.concatenate([np.asarray(e.waypoints) for e in req])
    ends = np.array([(g.vertices[e.u].x, g.vertices[e.u].y) for e in req])
    for axis in (0, 1):
        assert ends[:, axis].max() == pytest.approx(loop[:, axis].max())
        assert ends[:, axis].min() == pytest.approx(loop[:, axis].min())
    # The loop closes: each vertex starts one edge and ends another.
    assert sorted(e.u for e in req) == sorted(e.v for e in req)


def test_lone_polygon_drops_its_corner_arcs_and_keeps_both_ends_of_every_side():
    """The S_min arc around a corner inspects the corner point only (Section II: its points are in
    the corner's normal cone), so the cover graph requires the sides' offset segments and no arc;
    every boundary point is still inspected (check_all), the corner points by the segments' ends,
    and a robot may cut each corner on the straight chord.  The paper's graph keeps the loop."""
    side, r_min = 16.0, 5.0
    m = mission_from([square("s", (40.0, 40.0), side)])
    g = build_graph(m)
    check_all(m, g)
    req = _required(g)
    assert {e.kind for e in req} == {"boundary"}
    assert sum(e.cost for e in req) == pytest.approx(4 * side, rel=1e-6)  # the sides, no arc
    for e in req:  # each a straight piece of one side's offset segment, r_min out
        pts = np.asarray(e.waypoints)
        assert np.ptp(pts[:, 0]) < 1e-9 or np.ptp(pts[:, 1]) < 1e-9
    ends = {(round(g.vertices[x].x, 6), round(g.vertices[x].y, 6)) for e in req for x in (e.u, e.v)}
    for cx, cy in [(32.0, 32.0), (48.0, 32.0), (48.0, 48.0), (32.0, 48.0)]:  # both arc ends are vertices
        near = [p for p in ends if math.isclose(math.hypot(p[0] - cx, p[1] - cy), r_min, rel_tol=1e-2)]
        assert len(near) == 2, (cx, cy, near)
    paper = _required(build_graph(m, graph="paper"))
    assert sum(e.cost for e in paper) == pytest.approx(4 * side + 2 * math.pi * r_min, rel=1e-2)


def test_pair_in_a_multiview_region_uses_the_gvg_and_drops_part_of_each_loop():
    a = circle("a", (40.0, 40.0), 8.0)
    b = square("b", (75.0, 40.0), 14.0)  # 20 apart: visibility regions (r_max 25) overlap
    m = mission_from([a, b])
    g = build_graph(m, graph="paper")
    check_all(m, g, whole=True)
    assert (g.inspection_regions, g.multiview_regions) == (1, 1)
    kinds = {e.kind for e in _required(g)}
    assert "gvg" in kinds and "tangent" in kinds
    gvg = [e for e in _required(g) if e.kind == "gvg"]
    assert all(set(e.objects) == {"a", "b"} for e in gvg)
    # The GVG replaces the facing parts of the S_min loops: less boundary-following.
    shapes = shapes_of(list(m.objects))
    loops = sum(s.buffer(m.sensor.r_min).exterior.length for s in shapes)
    boundary = sum(e.cost for e in _required(g) if e.kind == "boundary")
    assert boundary < 0.9 * loops


def test_removing_the_gvg_edges_leaves_a_hole():
    """The GVG edges are load-bearing: without them coverage is not complete."""
    m = mission_from([circle("a", (40.0, 40.0), 8.0), square("b", (75.0, 40.0), 14.0)])
    g = build_graph(m, graph="paper")
    rest = [e.waypoints for e in _required(g) if e.kind != "gvg"]
    assert coverage(m.objects, m.sensor, rest).overall_pct < 99.0


def test_three_objects_meet_at_a_gvg_junction():
    objs = [circle("a", (40.0, 40.0), 8.0), circle("b", (70.0, 40.0), 8.0), circle("c", (55.0, 66.0), 8.0)]
    m = mission_from(objs)
    g = build_graph(m, graph="paper")
    check_all(m, g, whole=True)
    gvg = [e for e in _required(g) if e.kind == "gvg"]
    degree: dict[int, int] = {}
    for e in gvg:
        degree[e.u] = degree.get(e.u, 0) + 1
        degree[e.v] = degree.get(e.v, 0) + 1
    assert max(degree.values()) >= 3
    pairs = {frozenset(e.objects) for e in gvg}
    assert {frozenset("ab"), frozenset("bc"), frozenset("ac")} <= pairs


def test_far_apart_objects_are_separate_inspection_regions():
    m = mission_from([circle("a", (40.0, 40.0), 8.0), circle("b", (140.0, 40.0), 8.0)])
    g = build_graph(m)
    check_all(m, g)
    assert (g.inspection_regions, g.multiview_regions) == (2, 0)
    assert {e.kind for e in _required(g)} == {"boundary"}


def test_objects_exactly_two_r_min_apart():
    a = square("a", (40.0, 40.0), 20.0)
    b = translated(a, 30.0, 0.0, "b")  # gap 10 = 2 r_min
    c = circle("c", (55.0, 70.0), 10.0)  # gap to a and b: sqrt(15^2+20^2) - ... > 10
    m = mission_from([a, b, c])
    g = build_graph(m)
    check_all(m, g)


def test_circles_exactly_two_r_min_apart_pinch_the_gvg():
    a = circle("a", (40.0, 40.0), 8.0)
    b = circle("b", (float(50.0 + 16.0 / np.cos(np.pi / 128)), 40.0), 8.0)
    m = mission_from([a, b, ellipse("e", (53.0, 75.0), (10.0, 4.0), 10.0)])
    shapes = shapes_of(list(m.objects))
    assert shapes[0].distance(shapes[1]) == pytest.approx(10.0, abs=1e-6)  # exactly 2 r_min
    g = build_graph(m)
    check_all(m, g)


def test_canonical_set_and_depot_vertex():
    m = mission_from(CANONICAL)
    g = build_graph(m)
    check_all(m, g)


def test_build_is_deterministic_and_timings_name_the_steps():
    m = mission_from(CANONICAL)
    g1 = build_graph(m)
    ticks = iter(range(1000))
    g2, timings = build_graph_timed(m, lambda: float(next(ticks)))
    assert g1 == g2
    assert {"gvg", "connectivity", "multiview_regions", "inspection_regions"} <= set(timings)
    assert all(t == 1.0 for t in timings.values())


def _shared_build_fields() -> list[Mission]:
    fields = [load(ROOT / "missions" / "dense.toml"), load(ROOT / "missions" / "sparse.toml")]
    for seed in (3, 11):  # dense random fields with close pairs, polygons and ellipses
        fields.append(random_mission(random.Random(seed), 9, tight=True))
    fields.append(random_mission(random.Random(7104), 4, tight=True, r_min=5.0, r_max=50.0))
    return fields


@pytest.mark.parametrize("order", ["listed", "reversed"])
def test_covers_built_together_are_the_graphs_built_alone(order):
    """MissionGraphs shares the steps and the candidates' coverage among the covers that
    planner.cover_choice tries: each cover's graph must be exactly build_graph's, whichever is
    built first, and only the first build runs the shared steps."""
    from planner.graph import GRAPH_STEPS, MissionGraphs

    names = list(COVER_VARIANTS) if order == "listed" else list(reversed(COVER_VARIANTS))
    for m in _shared_build_fields():
        graphs = MissionGraphs(m, tuple(COVER_VARIANTS))
        assert graphs.steps() == GRAPH_STEPS
        for i, name in enumerate(names):
            ticks = iter(range(1000))
            g, timings = graphs.build(name, lambda: float(next(ticks)))  # type: ignore[arg-type]
            assert g == build_graph(m, cover=name), (m.name, name)
            ran = GRAPH_STEPS if i == 0 else ("boundary", "connectivity", "assemble")
            assert tuple(timings) == ran and graphs.steps() == ran[-3:]
        with pytest.raises(ValueError, match="not one of"):
            MissionGraphs(m, ("standard",)).build("fine")


# ---- the cover graph (planner.cover, beyond the paper) -----------------------------


def _required_length(g: InspectionGraph) -> float:
    return sum(e.cost for e in _required(g))


def _loops_length(m: Mission) -> float:
    return sum(s.buffer(m.sensor.r_min, quad_segs=32).exterior.length for s in shapes_of(list(m.objects)))


@pytest.mark.parametrize("name", ["dense", "sparse"])
def test_cover_is_no_longer_than_the_paper_edges_or_the_loops(name):
    """The paper's E_R and the S_min loops are both covers out of the candidates, so the
    minimum cover is no longer than either (up to the solver's optimality gap, MIP_GAP)."""
    from planner.cover import MIP_GAP

    m = load(ROOT / "missions" / f"{name}.toml")
    cover, paper = build_graph(m), build_graph(m, graph="paper")
    check_all(m, cover)
    assert _required_length(cover) <= _required_length(paper) * (1 + MIP_GAP)
    assert _required_length(cover) <= _loops_length(m) * (1 + MIP_GAP)


def test_cover_on_a_tight_pair_needs_less_than_two_loops():
    """Two squares 12 apart (r_max 25): from each S_min curve the facing side of the other is in
    view, so the cover drives less than the two loops and still inspects everything."""
    m = mission_from([square("a", (40.0, 40.0), 16.0), square("b", (68.0, 40.0), 16.0)])
    g = build_graph(m)
    check_all(m, g)
    assert _required_length(g) < 0.95 * _loops_length(m)
    assert any(set(e.objects) == {"a", "b"} for e in _required(g))


def test_paper_graph_is_unchanged_by_the_option():
    m = mission_from(CANONICAL)
    assert build_graph(m, graph="paper") == build_graph_timed(m, lambda: 0.0, graph="paper")[0]


def _field_failure(k: int, m: Mission, g: InspectionGraph, *, whole: bool = False) -> tuple[int, int, str] | None:
    """None when field ``k``'s graph passes the structure, band and coverage checks, else (k, objects,
    why): the property tests collect these, so one run names every failing field."""
    try:
        check_structure(m, g)
        check_required_geometry(m, g, whole=whole)
        check_coverage(m, g)
    except AssertionError as exc:
        return k, len(m.objects), str(exc)[:300]
    return None


def _small_dense_field_failure(args: tuple[str, str, int]) -> tuple[int, int, str] | None:
    """Field ``k`` of :func:`test_small_dense_random_fields_with_both_graphs`: None, or why it fails."""
    graph, cover, k = args
    bands = [(5.0, 25.0), (5.0, 8.0), (2.0, 30.0), (5.0, 50.0)]
    rng = random.Random(7100 + k)
    r_min, r_max = bands[k % len(bands)]
    m = random_mission(rng, rng.randint(2, 5), tight=True, r_min=r_min, r_max=r_max)
    return _field_failure(k, m, build_graph(m, graph=graph, cover=cover), whole=graph == "paper")


@pytest.mark.parametrize(("graph", "cover"), [("cover", name) for name in COVER_VARIANTS] + [("paper", "standard")])
def test_small_dense_random_fields_with_both_graphs(graph, cover, cores):
    """200 small dense fields (2-5 objects, each placed 2 r_min (1.03..1.15) from an earlier one;
    default, narrow, wide and very wide bands), with the cover graph (each of the covers the
    routing chooses among) and the paper's: E_R inspects 100% with no intrusion, required
    polylines keep the band, the depot reaches every vertex.  (On every core: ``cores``.)"""
    failures = [f for f in cores(_small_dense_field_failure, [(graph, cover, k) for k in range(200)]) if f]
    # Known, reported: in field 129 (depot 8.9 from a circle of radius 11.6) every straight
    # segment from the depot to a vertex of the paper's graph meets an object, so the depot is
    # isolated; the cover graph has more S_min vertices and one of them is in sight.
    known = {129} if graph == "paper" else set()
    assert {k for k, _, _ in failures} == known, failures


# ---- shipped missions -----------------------------------------------------------


@pytest.mark.parametrize("path", SHIPPED_MISSIONS, ids=[p.stem for p in SHIPPED_MISSIONS])
def test_shipped_missions_are_fully_inspected(path):
    m = load(path)
    g = build_graph(m)
    check_all(m, g, complete=len(g.vertices) < 200)


# ---- seeded random fields ---------------------------------------------------------


BANDS = [(5.0, 25.0), (5.0, 25.0), (5.0, 8.0), (2.0, 30.0), (5.0, 50.0)]


RANDOM_FIELDS = 200
CHUNKS = 8
"""Parametrized chunks of the random fields: each stays well inside the per-test timeout (300 s) on a loaded machine."""


def _random_specs(count: int, seed: int) -> list[tuple[int, int, int]]:
    """(index, number of objects, field seed) of each random mission, cheap to list."""
    rng = random.Random(seed)
    specs = []
    for k in range(count):
        n = rng.randint(1, 30)
        specs.append((k, n, rng.getrandbits(32)))
    return specs


def _random_field(k: int, n: int, field_seed: int) -> Mission:
    r_min, r_max = BANDS[k % len(BANDS)]
    return random_mission(random.Random(field_seed), n, tight=k % 2 == 0, r_min=r_min, r_max=r_max)


def _random_field_failure(spec: tuple[int, int, int]) -> tuple[int, int, str] | None:
    """Field ``spec`` of :func:`_random_specs` for :func:`test_random_fields`: None, or why it fails."""
    k, n, field_seed = spec
    m = _random_field(k, n, field_seed)
    return _field_failure(k, m, build_graph(m))


def test_random_specs_span_the_issue_range():
    specs = _random_specs(RANDOM_FIELDS, seed=20061)
    assert len(specs) >= 200
    assert {n for _, n, _ in specs} == set(range(1, 31))


@pytest.mark.parametrize("chunk", range(CHUNKS))
def test_random_fields(chunk, cores):
    """200 seeded random missions in all (1-30 circles, ellipses and convex polygons; half of
    them with gaps near 2 r_min; narrow, default and wide sensor bands), an eighth per chunk:
    the graph builds, E_R inspects 100%, required polylines keep the band, E_R ∪ E_C is connected.
    (On every core: ``cores``.)"""
    specs = _random_specs(RANDOM_FIELDS, 20061)[chunk::CHUNKS]
    failures = [f for f in cores(_random_field_failure, specs) if f]
    assert not failures, failures


def test_driven_waypoints_run_from_the_start_vertex():
    from planner.graph import Edge, driven_waypoints

    e = Edge(id=0, u=3, v=5, required=True, kind="boundary", cost=2.0, objects=("a",),
             waypoints=((0.0, 0.0), (1.0, 0.0), (1.0, 1.0)))
    assert driven_waypoints(e, 3) == [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0)]
    assert driven_waypoints(e, 5) == [(1.0, 1.0), (1.0, 0.0), (0.0, 0.0)]
    loop = Edge(id=1, u=4, v=4, required=True, kind="boundary", cost=3.0, objects=("a",),
                waypoints=((0.0, 0.0), (1.0, 0.0), (0.0, 0.0)))
    assert driven_waypoints(loop, 4) == list(loop.waypoints)  # a self-loop is driven as stored
    assert e.waypoints[0] == (0.0, 0.0)  # the edge is not changed
