"""Object shapes as shapely polygons (Section II: convex objects in the plane).

Circles and ellipses become *circumscribed* polygons: the polygon contains the
true curve, so any point at least r from the polygon is at least r from the
true object, and the stand-off constraint of the sensor model can only be
over-satisfied.  The chord-to-arc gap is bounded by ``SAGITTA`` times the
radius, small against any sensor band.
"""

from __future__ import annotations

import math

import numpy as np
import shapely
from shapely.geometry import LineString, Point, Polygon

from planner.schema import SiteObject

__all__ = ["CURVE_SEGMENTS", "shape_of", "shapes_of", "enters"]

CURVE_SEGMENTS = 128
"""Vertices used for a circle or an ellipse; the relative sagitta is 1 - cos(pi/128) = 3e-4."""

_ANGLES = np.linspace(0.0, 2.0 * math.pi, CURVE_SEGMENTS, endpoint=False)


def _circumscribed_ellipse(cx: float, cy: float, a: float, b: float, angle_deg: float) -> Polygon:
    # Tangent polygon of the unit circle scaled affinely: an affine map keeps
    # tangency, so the polygon circumscribes the ellipse too.
    scale = 1.0 / math.cos(math.pi / CURVE_SEGMENTS)
    th = math.radians(angle_deg)
    c, s = math.cos(th), math.sin(th)
    t = _ANGLES
    x, y = a * scale * np.cos(t), b * scale * np.sin(t)
    return Polygon(np.column_stack((cx + c * x - s * y, cy + s * x + c * y)))


def shape_of(obj: SiteObject) -> Polygon:
    """The object's region as a counter-clockwise shapely Polygon.

    Assumes exactly one shape field is set (``mission.load`` checks this).
    """
    if obj.circle is not None:
        (cx, cy), r = obj.circle.center, obj.circle.radius
        poly = _circumscribed_ellipse(cx, cy, r, r, 0.0)
    elif obj.ellipse is not None:
        (cx, cy), (a, b) = obj.ellipse.center, obj.ellipse.axes
        poly = _circumscribed_ellipse(cx, cy, a, b, obj.ellipse.angle)
    elif obj.polygon is not None:
        poly = Polygon(obj.polygon)
    else:
        raise ValueError(f"object {obj.id!r} has no shape")
    return shapely.geometry.polygon.orient(poly, sign=1.0)


def shapes_of(objects: list[SiteObject]) -> list[Polygon]:
    """``shape_of`` for each object, in order."""
    return [shape_of(o) for o in objects]


def enters(points, shapes) -> bool:
    """Whether the polyline ``points`` meets the interior of one of ``shapes``
    (Section II: robots stay in free space).  Touching a boundary is allowed; a
    single point enters when it lies strictly inside; no points, no shapes: False.

    The runtime predicate of replanning (a kept leg after ``add-object``); the
    oracle over whole runs, with its shrink tolerance, is ``planner.intrusions``."""
    if len(points) == 0 or not shapes:
        return False
    geom = LineString(points) if len(points) >= 2 else Point(points[0])
    return any(geom.intersects(sh) and not geom.touches(sh) for sh in shapes)

