"""planner.cover: the common tangents between neighbouring S_min curves (bridge candidates)."""

from __future__ import annotations

import random

import numpy as np
import pytest
import shapely

from planner.cover import _bridges
from planner.coverage import coverage
from planner.geometry import offset_ring
from planner.graph import build_graph
from planner.network import network_from_graph, shortest_paths
from planner.krpp import solve
from planner.shapes import shapes_of
from tests.common import circle, ellipse, mission_from, random_mission, square


def _rings(m):
    return [offset_ring(s, m.sensor.r_min) for s in shapes_of(list(m.objects))]


def _side(p, q, pts):
    """Signed side of each point of pts to the line p->q (cross product)."""
    d = q - p
    return d[0] * (pts[:, 1] - p[1]) - d[1] * (pts[:, 0] - p[0])


@pytest.mark.parametrize("objs", [
    [circle("a", (40.0, 40.0), 8.0), circle("b", (69.0, 40.0), 8.0)],
    [square("a", (40.0, 40.0), 16.0), ellipse("b", (70.0, 44.0), (10.0, 5.0), 30.0)],
], ids=["circles", "square-ellipse"])
def test_bridges_are_the_two_outer_common_tangents(objs):
    m = mission_from(objs)
    rings = _rings(m)
    got = _bridges(shapes_of(m.objects), [(0, 1)], rings, m.sensor.r_min, m.sensor.r_max - m.sensor.r_min)
    assert len(got) == 2
    both = np.vstack(rings)
    scale = float(np.ptp(both))
    for a, ia, b, ib in got:
        assert {a, b} == {0, 1}
        p, q = rings[a][ia], rings[b][ib]
        s = _side(p, q, both) / np.hypot(*(q - p))
        # every point of both curves on one side of the tangent line
        assert s.min() >= -1e-9 * scale or s.max() <= 1e-9 * scale
        seg = shapely.LineString([p, q])
        for shp in shapes_of(list(m.objects)):
            assert seg.distance(shp) >= m.sensor.r_min * (1 - 1e-3)


def test_no_bridge_between_curves_farther_apart_than_the_reach():
    m = mission_from([circle("a", (40.0, 40.0), 5.0), circle("b", (90.0, 40.0), 5.0)])
    rings = _rings(m)
    assert _bridges(shapes_of(m.objects), [(0, 1)], rings, m.sensor.r_min, 20.0) == []
    # nor between two inspection regions
    assert _bridges(shapes_of(m.objects), [(0,), (1,)], rings, m.sensor.r_min, 100.0) == []


def test_tight_pair_cover_uses_a_bridge_and_inspects_everything():
    """Two circles 13 apart (r_min 5, r_max 25): the curve around the pair (outer arcs and
    the two common tangents) sees the facing sides from the gap's mouths."""
    m = mission_from([circle("a", (40.0, 40.0), 6.0), circle("b", (65.0, 40.0), 6.0)])
    g = build_graph(m)
    req = [e for e in g.edges if e.required]
    rep = coverage(m.objects, m.sensor, [e.waypoints for e in req])
    assert rep.overall_pct == pytest.approx(100.0) and not rep.intrusions
    shapes = shapes_of(list(m.objects))

    def on_curve_of(x: int) -> set[int]:  # objects whose S_min curve vertex x lies on
        pt = shapely.Point(g.vertices[x].x, g.vertices[x].y)
        return {j for j, s in enumerate(shapes) if abs(pt.distance(s) - m.sensor.r_min) < 1e-3 * m.sensor.r_min}

    assert any(e.kind == "tangent" and on_curve_of(e.u) and on_curve_of(e.v) and on_curve_of(e.u) != on_curve_of(e.v)
               for e in req)
    loops = sum(shapely.LinearRing(r).length for r in _rings(m))
    assert sum(e.cost for e in req) < loops


@pytest.mark.parametrize("seed", range(6))
def test_plans_on_dense_fields_cover_and_bound(seed):
    """Seeded dense fields: the cover graph's plan drives every required edge, inspects every
    boundary point, every tour starts and ends at the depot, and the longest is >= the bound."""
    m = random_mission(random.Random(900 + seed), 8 + seed, tight=True)
    g = build_graph(m)
    net = network_from_graph(g)
    plan = solve(net, shortest_paths(net), 3)
    driven = {s.edge for t in plan.tours for s in t.steps}
    assert set(net.required) <= driven
    assert all(t.start == net.depot and t.end == net.depot for t in plan.tours)
    assert plan.max_length >= plan.lower_bound - 1e-9
    rep = coverage(m.objects, m.sensor, [g.edges[e].waypoints for e in net.required])
    assert rep.overall_pct == pytest.approx(100.0) and not rep.intrusions
