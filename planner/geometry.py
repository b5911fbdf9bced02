"""Plane geometry for the inspection graph (Williams & Burdick, ICRA 2006, Section III).

Offset curves S_min / S_max of convex objects, exterior tangent points from a
point to a convex curve, vectorised segment-versus-object tests and polyline
helpers.  Everything works on shapely 2 geometry arrays and numpy so that the
graph of a 100-object site builds in well under a second.

Offset curves are *outer* polylines: the buffer distance is raised by the
chord sag of the round joins (at most 7e-4 with ``QUAD_SEGS`` = 32) so that
every point of the polyline, not only its vertices, is at least the nominal
distance from the object.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
import shapely
from shapely import STRtree
from shapely.geometry import Polygon

from planner.mission import SiteObject
from planner.shapes import CURVE_SEGMENTS

__all__ = [
    "QUAD_SEGS",
    "offset_region",
    "offset_ring",
    "ring_feet",
    "tangent_indices",
    "segments_cross",
    "segments_cross_objects",
    "segment_hits",
    "segments_near",
    "polyline_length",
    "resample",
    "ring_slice",
    "unwrap_ring_run",
]

QUAD_SEGS = 32
"""Buffer segments per quarter circle."""

def _chord(quad_segs: int) -> float:
    # GEOS splits a round join into round(angle / q) chords, q = pi / (2 quad_segs),
    # so a chord spans at most 1.5 q: its sag is 1 - cos(0.75 q).
    return 1.0 / math.cos(0.75 * math.pi / (2 * quad_segs))


_CHORD = _chord(QUAD_SEGS)


def offset_region(shape: Polygon, distance: float, *, quad_segs: int = QUAD_SEGS) -> Polygon:
    """The closed region within ``distance`` of ``shape`` (a slightly outer polygon)."""
    return shapely.buffer(shape, distance * _chord(quad_segs), quad_segs=quad_segs)


def offset_ring(shape: Polygon, distance: float, *, spacing: float | None = None) -> np.ndarray:
    """The offset curve of ``shape`` at ``distance`` as an ``(n, 2)`` array.

    Counter-clockwise, not closed (the last vertex is not repeated).  Every
    point of the closed polyline is at least ``distance`` from ``shape``.  With
    ``spacing``, long chords are subdivided so no gap exceeds it.
    """
    region = shapely.buffer(shape, distance * _CHORD, quad_segs=QUAD_SEGS)
    ring = shapely.geometry.polygon.orient(region, sign=1.0).exterior
    if spacing is not None:
        ring = shapely.segmentize(ring, spacing)
    return np.asarray(ring.coords)[:-1]


def ring_feet(shape: Polygon, ring: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest boundary points of ``shape`` (feet) and unit outward normals for ring points."""
    boundary = shape.exterior
    pts = shapely.points(ring)
    along = shapely.line_locate_point(boundary, pts)
    feet = shapely.get_coordinates(shapely.line_interpolate_point(boundary, along))
    d = ring - feet
    norm = np.hypot(d[:, 0], d[:, 1])
    norm[norm == 0.0] = 1.0
    return feet, d / norm[:, None]


def tangent_indices(point: Sequence[float], ring: np.ndarray) -> tuple[int, int] | None:
    """Indices of the two exterior tangent points from ``point`` to a convex CCW ring.

    Returns ``None`` when the point is not outside the ring.  The first index
    is where the part of the curve visible from the point begins (walking
    counter-clockwise), the second where it ends.
    """
    px, py = float(point[0]), float(point[1])
    a = ring
    b = np.roll(ring, -1, axis=0)
    # Edge i (a_i -> b_i) is visible from p when p is strictly on its right (outside).
    cross = (b[:, 0] - a[:, 0]) * (py - a[:, 1]) - (b[:, 1] - a[:, 1]) * (px - a[:, 0])
    scale = np.hypot(b[:, 0] - a[:, 0], b[:, 1] - a[:, 1]) * max(1.0, math.hypot(px, py))
    visible = cross < -1e-12 * scale
    if not visible.any() or visible.all():
        return None
    prev = np.roll(visible, 1)
    starts = np.flatnonzero(visible & ~prev)
    ends = np.flatnonzero(~visible & prev)
    if len(starts) != 1 or len(ends) != 1:
        # Numerical noise on nearly collinear edges: take the longest visible run.
        n = len(visible)
        best, best_len = None, -1
        for s in starts:
            k = s
            while visible[k % n]:
                k += 1
            if k - s > best_len:
                best, best_len = (int(s), int(k % n)), k - s
        return best
    return int(starts[0]), int(ends[0])


def segments_cross(starts: np.ndarray, ends: np.ndarray, tree: STRtree) -> np.ndarray:
    """Boolean mask: segment i (starts[i] -> ends[i]) intersects some geometry of ``tree``."""
    n = len(starts)
    if n == 0:
        return np.zeros(0, dtype=bool)
    lines = shapely.linestrings(np.stack([starts, ends], axis=1))
    hit = np.zeros(n, dtype=bool)
    idx = tree.query(lines, predicate="intersects")
    hit[idx[0]] = True
    return hit


def _origin_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from the origin to each segment a_i b_i."""
    d = b - a
    dd = (d * d).sum(axis=1)
    dd[dd == 0.0] = 1.0
    t = np.clip(-(a * d).sum(axis=1) / dd, 0.0, 1.0)
    p = a + t[:, None] * d
    return np.hypot(p[:, 0], p[:, 1])


def _polygon_hits(a: np.ndarray, b: np.ndarray, verts: np.ndarray) -> np.ndarray:
    """Separating-axis test of segments a_i b_i against one closed convex CCW polygon.

    Touching counts as a hit (a robot must not graze an object); the tolerance
    only absorbs rounding."""
    nxt = np.roll(verts, -1, axis=0)
    normal = np.column_stack([nxt[:, 1] - verts[:, 1], verts[:, 0] - nxt[:, 0]])  # outward for CCW
    c = (normal * verts).sum(axis=1)
    pa = a @ normal.T - c  # (n_seg, m) > 0: outside edge line
    pb = b @ normal.T - c
    tol = 1e-9 * np.abs(c).max(initial=1.0)
    separated = ((pa > tol) & (pb > tol)).any(axis=1)
    d = b - a
    side = d[:, :1] * (verts[None, :, 1] - a[:, 1:2]) - d[:, 1:2] * (verts[None, :, 0] - a[:, :1])
    stol = 1e-9 * np.hypot(d[:, 0], d[:, 1])[:, None] * (1.0 + np.abs(verts).max())
    separated |= (side > stol).all(axis=1) | (side < -stol).all(axis=1)
    return ~separated


def segments_cross_objects(
    starts: np.ndarray, ends: np.ndarray, objects: Sequence[SiteObject], shapes: Sequence[Polygon]
) -> np.ndarray:
    """Boolean mask: segment i (starts[i] -> ends[i]) meets some (closed) object.

    Same answer as ``shapely.intersects`` against ``shapes`` (up to rounding),
    but vectorised per object: a bounding-box filter,
    then an exact test in numpy (circles and ellipses through their inscribed
    and circumscribed curves, polygons by separating axes); only the rare
    segments that pass between the true curve and its circumscribed polygon
    go to shapely.
    """
    starts = np.asarray(starts, dtype=float)
    ends = np.asarray(ends, dtype=float)
    hit = np.zeros(len(starts), dtype=bool)
    if len(starts) == 0:
        return hit
    lo = np.minimum(starts, ends)
    hi = np.maximum(starts, ends)
    for obj, shape in zip(objects, shapes):
        x0, y0, x1, y1 = shape.bounds
        cand = np.flatnonzero(~hit & (lo[:, 0] <= x1) & (hi[:, 0] >= x0) & (lo[:, 1] <= y1) & (hi[:, 1] >= y0))
        if len(cand):
            hit[cand[segment_hits(obj, shape, starts[cand], ends[cand])]] = True
    return hit


def segment_hits(obj: SiteObject, shape: Polygon, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Boolean mask: segment a_i b_i meets the (closed) object ``obj`` of polygon ``shape``,
    by the exact test of ``segments_cross_objects``."""
    if obj.circle is None and obj.ellipse is None:
        return _polygon_hits(a, b, np.asarray(shape.exterior.coords)[:-1])
    if obj.circle is not None:
        (cx, cy), ax, ay, th = obj.circle.center, obj.circle.radius, obj.circle.radius, 0.0
    else:
        (cx, cy), (ax, ay), th = obj.ellipse.center, obj.ellipse.axes, math.radians(obj.ellipse.angle)
    co, si = math.cos(th), math.sin(th)

    def local(p: np.ndarray) -> np.ndarray:
        x, y = p[:, 0] - cx, p[:, 1] - cy
        return np.column_stack([(co * x + si * y) / ax, (-si * x + co * y) / ay])

    d = _origin_distance(local(a), local(b))
    inside = d < 1.0
    unsure = ~inside & (d <= _OUTER * (1.0 + 1e-9))
    if unsure.any():
        lines = shapely.linestrings(np.stack([a[unsure], b[unsure]], axis=1))
        inside[unsure] = shapely.intersects(lines, shape)
    return inside


_OUTER = 1.0 / math.cos(math.pi / CURVE_SEGMENTS)
"""Circumscribed polygon of a unit circle: its vertices' radius."""


def segments_near(starts: np.ndarray, ends: np.ndarray, tree: STRtree, distance: float) -> np.ndarray:
    """Boolean mask: segment i comes within ``distance`` of some geometry of ``tree``."""
    n = len(starts)
    if n == 0:
        return np.zeros(0, dtype=bool)
    lines = shapely.linestrings(np.stack([starts, ends], axis=1))
    hit = np.zeros(n, dtype=bool)
    idx = tree.query(lines, predicate="dwithin", distance=distance)
    hit[idx[0]] = True
    return hit


def polyline_length(points: np.ndarray | Sequence[Sequence[float]]) -> float:
    """Length of an open polyline."""
    p = np.asarray(points, dtype=float)
    if len(p) < 2:
        return 0.0
    d = np.diff(p, axis=0)
    return float(np.hypot(d[:, 0], d[:, 1]).sum())


def resample(points: np.ndarray | Sequence[Sequence[float]], step: float) -> np.ndarray:
    """Points every ``step`` along an open polyline, both ends included."""
    p = np.asarray(points, dtype=float)
    if len(p) < 2:
        return p.copy()
    d = np.hypot(*np.diff(p, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(d)])
    n = max(1, int(math.ceil(s[-1] / step)))
    t = np.linspace(0.0, s[-1], n + 1)
    return np.column_stack([np.interp(t, s, p[:, 0]), np.interp(t, s, p[:, 1])])


def unwrap_ring_run(idx: np.ndarray, m: int) -> np.ndarray:
    """Sorted indices of a run of ring vertices (of a ring of ``m``) that may wrap around index 0,
    those past the wrap shifted by ``m`` so that the run is increasing (``idx`` sorted)."""
    if len(idx) > 1 and idx[-1] - idx[0] > m // 2:  # the run wraps around index 0
        return np.sort(np.where(idx < m // 2, idx + m, idx))
    return idx


def ring_slice(ring: np.ndarray, a: int, b: int) -> np.ndarray:
    """Vertices ``a, a+1, ..., b`` of a cyclic ring (counter-clockwise; whole loop if a == b)."""
    n = len(ring)
    if b <= a:
        b += n
    idx = np.arange(a, b + 1) % n
    return ring[idx]
