"""planner.shapes: circumscribed polygons and the one "does this path enter an object" predicate."""

from __future__ import annotations

from planner.schema import robot_ids, robot_order
from planner.shapes import enters, shape_of, shapes_of
from tests.common import CIRCLE, SQUARE, UNIT_SQUARE


def test_circles_are_circumscribed():
    poly = shape_of(CIRCLE)
    (cx, cy), r = CIRCLE.circle.center, CIRCLE.circle.radius
    assert poly.exterior.is_ccw
    assert all((x - cx) ** 2 + (y - cy) ** 2 >= r * r * (1 - 1e-12) for x, y in poly.exterior.coords)


def test_enters_is_the_interior_not_the_boundary():
    sq = shapes_of([UNIT_SQUARE])
    assert enters([(-1.0, 0.5), (2.0, 0.5)], sq)  # straight through
    assert not enters([(-1.0, 0.0), (2.0, 0.0)], sq)  # along an edge: touching
    assert not enters([(-1.0, -1.0), (0.0, 0.0)], sq)  # ends on a corner
    assert not enters([(2.0, 2.0), (3.0, 3.0)], sq)
    assert enters([(0.5, 0.5)], sq) and not enters([(1.0, 0.5)], sq)  # a point: strictly inside
    assert not enters([], sq) and not enters([(-1.0, 0.5), (2.0, 0.5)], [])
    far = shapes_of([SQUARE, CIRCLE])
    assert enters([(0.0, 30.0), (100.0, 30.0)], far)  # crosses both


def test_robot_ids_in_natural_order():
    ids = robot_ids(12)
    assert ids[0] == "r1" and ids[-1] == "r12" and len(set(ids)) == 12
    assert sorted(reversed(ids), key=robot_order) == ids  # r2 before r10
    assert sorted(["r10", "r9", "x1", "r1a"], key=robot_order) == ["r1a", "r9", "r10", "x1"]
