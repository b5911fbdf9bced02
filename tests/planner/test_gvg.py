"""GVG edges in the truncated multiview regions, and the region structure (planner.gvg, planner.regions)."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from planner.gvg import gvg_edges
from planner.regions import inspection_regions, multiview_pairs, multiview_regions, region_hulls
from planner.shapes import shape_of
from tests.common import circle, square

R_MIN, R_MAX = 5.0, 25.0


def _setup(objs):
    shapes = [shape_of(o) for o in objs]
    tree = shapely.STRtree(shapes)
    groups = inspection_regions(shapes, R_MAX)
    group_of = np.empty(len(shapes), dtype=int)
    for gi, g in enumerate(groups):
        group_of[list(g)] = gi
    hulls = region_hulls(shapes, groups, R_MIN)
    return shapes, tree, groups, group_of, hulls


def _gvg(objs, spacing=1.0):
    shapes, tree, groups, group_of, hulls = _setup(objs)
    mv = multiview_regions(shapes, groups, hulls, R_MAX)
    used = sorted({j for m in mv for j in m.objects})
    g = gvg_edges(shapes, tree, used, group_of, hulls, R_MIN, R_MAX, spacing=spacing, min_clearance=R_MIN * 1.002)
    return shapes, hulls, mv, g


def test_regions_of_chains_and_isolated_objects():
    objs = [circle("a", (0, 0), 5), circle("b", (40, 0), 5), circle("c", (80, 0), 5), circle("d", (300, 0), 5)]
    shapes, _, groups, _, hulls = _setup(objs)
    # a-b and b-c gaps are 30 <= 2 r_max: one region by chaining; d is alone.
    assert groups == [(0, 1, 2), (3,)]
    assert multiview_pairs(shapes, R_MAX).tolist() == [[0, 1], [1, 2]]
    mv = multiview_regions(shapes, groups, hulls, R_MAX)
    assert len(mv) == 2 and {m.objects for m in mv} == {(0, 1), (1, 2)}
    for m in mv:
        # Every point of M_i is within r_max of two objects and outside all of them.
        pts = shapely.points(np.asarray(m.polygon.exterior.coords))
        d = np.sort(np.stack([shapely.distance(pts, s) for s in shapes]), axis=0)
        assert (d[1] <= R_MAX * (1 + 1e-6)).all()
        assert m.truncated.within(hulls[m.region].buffer(1e-9))
        assert m.truncated.area < m.polygon.area


def test_gvg_of_two_circles_is_their_bisector_inside_the_hull():
    objs = [circle("a", (0.0, 0.0), 8.0), circle("b", (36.0, 0.0), 8.0)]
    shapes, hulls, mv, g = _gvg(objs)
    assert len(g.chains) == 1
    c = g.chains[0]
    assert c.objects == (0, 1)
    pts = c.points
    # Equidistant from both boundaries (the bisector x = 18), within the band and the hull.
    assert np.abs(pts[:, 0] - 18.0).max() < 0.05
    da = shapely.distance(shapely.points(pts), shapes[0])
    db = shapely.distance(shapely.points(pts), shapes[1])
    assert np.abs(da - db).max() < 0.05
    assert da.min() >= R_MIN and da.max() <= R_MAX
    assert shapely.contains_xy(hulls[0].buffer(1e-9), pts[:, 0], pts[:, 1]).all()
    # Cut where it leaves the hull of the S_min curves (y = +-13): two end vertices there.
    assert sorted(g.degree.tolist()) == [1, 1]
    ends = g.nodes[g.end_nodes()]
    assert np.abs(np.abs(ends[:, 1]) - 13.0).max() < 1.0


def test_gvg_is_cut_at_r_max():
    # Gap 44: the bisector is 22 from each object; only the middle of it is within r_max... all of it
    # lies between the hull lines, so the r_max circle is what cuts it.
    objs = [circle("a", (0.0, 0.0), 8.0), circle("b", (60.0, 0.0), 8.0)]
    shapes, _, _, g = _gvg(objs)
    assert len(g.chains) == 1
    d = shapely.distance(shapely.points(g.chains[0].points), shapes[0])
    assert d.max() <= R_MAX
    ends = g.nodes[g.end_nodes()]
    assert shapely.distance(shapely.points(ends), shapes[0]) == pytest.approx([R_MAX, R_MAX], abs=1.0)


def test_three_objects_make_a_junction():
    objs = [circle("a", (0.0, 0.0), 8.0), circle("b", (30.0, 0.0), 8.0), circle("c", (15.0, 26.0), 8.0)]
    shapes, _, _, g = _gvg(objs)
    assert g.degree.max() == 3
    assert {c.objects for c in g.chains} == {(0, 1), (0, 2), (1, 2)}
    j = int(np.argmax(g.degree))
    d = [float(shapes[k].distance(shapely.Point(g.nodes[j]))) for k in range(3)]
    assert max(d) - min(d) < 0.1  # the junction is equidistant from the three


def test_no_gvg_without_a_neighbour():
    shapes, hulls, mv, g = _gvg([square("a", (0.0, 0.0), 10.0), square("b", (200.0, 0.0), 10.0)])
    assert mv == [] and g.chains == ()
