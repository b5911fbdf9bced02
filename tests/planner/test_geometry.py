"""Offset curves, tangent points, segment tests and polyline helpers (planner.geometry)."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest
import shapely

from planner.geometry import (
    offset_region,
    offset_ring,
    polyline_length,
    resample,
    ring_feet,
    ring_slice,
    segments_cross,
    segments_cross_objects,
    segments_near,
    tangent_indices,
)
from planner.shapes import shape_of
from tests.common import circle, ellipse, regular_polygon, square, triangle

SHAPES = [
    square("s", (0.0, 0.0), 10.0),
    circle("c", (0.0, 0.0), 6.0),
    ellipse("e", (0.0, 0.0), (9.0, 3.0), 35.0),
    triangle("t", (0.0, 0.0), 7.0),
]


@pytest.mark.parametrize("obj", SHAPES, ids=lambda o: o.id)
@pytest.mark.parametrize("r", [0.5, 5.0, 25.0])
def test_offset_ring_is_at_least_r_and_barely_more(obj, r):
    shape = shape_of(obj)
    ring = offset_ring(shape, r, spacing=r / 3)
    closed = shapely.LineString(np.vstack([ring, ring[:1]]))
    # Every point of the polyline (chords included) is at least r away...
    dense = shapely.points(resample(np.vstack([ring, ring[:1]]), r / 50))
    d = shapely.distance(dense, shape)
    assert d.min() >= r * (1 - 1e-9)
    assert d.max() <= r * (1 + 1e-3)
    assert closed.distance(shape) >= r * (1 - 1e-9)
    # ... counter-clockwise, not closed, and no gap longer than the spacing.
    assert shapely.Polygon(ring).exterior.is_ccw
    assert not np.allclose(ring[0], ring[-1])
    assert np.hypot(*np.diff(np.vstack([ring, ring[:1]]), axis=0).T).max() <= r / 3 * (1 + 1e-9)
    assert offset_region(shape, r).contains(shapely.Polygon(ring).buffer(-1e-6))


def test_ring_feet_are_nearest_points_with_unit_outward_normals():
    shape = shape_of(SHAPES[2])
    ring = offset_ring(shape, 4.0)
    feet, normal = ring_feet(shape, ring)
    assert np.allclose(np.hypot(*normal.T), 1.0)
    assert np.allclose(shapely.distance(shapely.points(feet), shape.exterior), 0.0, atol=1e-9)
    assert np.allclose(np.hypot(*(ring - feet).T), shapely.distance(shapely.points(ring), shape))
    # Outward: a small step along the normal moves away from the object.
    assert (shapely.distance(shapely.points(feet + 0.01 * normal), shape) > 0.009).all()


@pytest.mark.parametrize("obj", SHAPES, ids=lambda o: o.id)
def test_tangent_points_touch_without_entering(obj):
    shape = shape_of(obj)
    ring = offset_ring(shape, 3.0)
    region = shapely.Polygon(ring)
    rng = random.Random(7)
    for _ in range(20):
        ang = rng.uniform(0, 2 * math.pi)
        dist = rng.uniform(16.0, 60.0)
        p = np.array([dist * math.cos(ang), dist * math.sin(ang)])
        t = tangent_indices(p, ring)
        assert t is not None
        a, b = t
        assert a != b
        for i in (a, b):
            seg = shapely.LineString([p, ring[i]])
            # The segment touches the convex curve but does not cut into it.
            assert seg.intersection(region).length <= 1e-6
            # The whole curve is on one side of the tangent line.
            d = ring[i] - p
            side = d[0] * (ring[:, 1] - p[1]) - d[1] * (ring[:, 0] - p[0])
            assert (side >= -1e-7 * dist).all() or (side <= 1e-7 * dist).all()
    assert tangent_indices((0.0, 0.0), ring) is None  # inside: no tangents


def test_segments_cross_objects_matches_shapely_on_random_segments():
    objs = [
        circle("c", (0.0, 0.0), 6.0),
        ellipse("e", (30.0, 0.0), (9.0, 3.0), 35.0),
        regular_polygon("p", (0.0, 30.0), 7.0, 5, 0.3),
        square("s", (30.0, 30.0), 8.0),
    ]
    shapes = [shape_of(o) for o in objs]
    rng = np.random.default_rng(3)
    starts = rng.uniform(-15, 45, size=(4000, 2))
    ends = starts + rng.normal(0, 15, size=(4000, 2))
    got = segments_cross_objects(starts, ends, objs, shapes)
    lines = shapely.linestrings(np.stack([starts, ends], axis=1))
    want = np.zeros(len(lines), dtype=bool)
    want[shapely.STRtree(shapes).query(lines, predicate="intersects")[0]] = True
    assert got.any() and not got.all()
    assert (got == want).all()
    assert (segments_cross(starts, ends, shapely.STRtree(shapes)) == want).all()
    # A segment running along a polygon side touches it: blocked.
    s = shapes[3]
    x0, y0, x1, y1 = s.bounds
    assert segments_cross_objects(np.array([[x0 - 5, y0]]), np.array([[x1 + 5, y0]]), objs, shapes)[0]
    assert not segments_cross_objects(np.array([[x0 - 5, y0 - 0.01]]), np.array([[x1 + 5, y0 - 0.01]]), objs, shapes)[0]


def test_segments_near():
    shapes = [shape_of(square("s", (0.0, 0.0), 2.0))]
    tree = shapely.STRtree(shapes)
    starts = np.array([[-5.0, 2.0], [-5.0, 3.5]])
    ends = np.array([[5.0, 2.0], [5.0, 3.5]])
    assert segments_near(starts, ends, tree, 2.0).tolist() == [True, False]


def test_polyline_helpers():
    pts = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 4.0]])
    assert polyline_length(pts) == pytest.approx(7.0)
    assert polyline_length(pts[:1]) == 0.0
    r = resample(pts, 0.5)
    assert r[0] == pytest.approx(pts[0]) and r[-1] == pytest.approx(pts[-1])
    assert polyline_length(r) == pytest.approx(7.0)
    assert np.hypot(*np.diff(r, axis=0).T).max() <= 0.5 + 1e-12
    ring = np.arange(10.0)[:, None].repeat(2, axis=1)
    assert ring_slice(ring, 8, 2)[:, 0].tolist() == [8, 9, 0, 1, 2]
    assert ring_slice(ring, 3, 3)[:, 0].tolist() == [3, 4, 5, 6, 7, 8, 9, 0, 1, 2, 3]
