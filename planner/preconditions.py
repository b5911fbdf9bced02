"""Geometric preconditions of the method on a site (Section II, relied on by Section III).

Williams & Burdick, ICRA 2006, Section II: objects are convex, any two are at
least 2*r_min apart, and the depot lies in free space at least r_min from every
object.  Each check raises one ``MissionError`` naming the source, the object
id or the field, and what is wrong; the first violation found (in file order)
is reported.  Circles and ellipses are measured by their circumscribed polygons
(:mod:`planner.shapes`).
"""

from __future__ import annotations

from typing import Any

from planner.errors import MissionError
from planner.schema import SHAPE_FIELDS, Mission, SiteObject

__all__ = ["check_mission", "check_objects", "check_spacing", "check_new_objects"]

# Relative slack on the spacing rules, so that a value exactly at the limit
# (written by hand, or by a generator) passes despite rounding.
_REL_TOL = 1e-9


def check_new_objects(mission: Mission, objects: list[SiteObject], source: str = "<objects>") -> None:
    """Check that ``objects`` can be added to ``mission``.

    Raises ``MissionError`` when a new id duplicates an existing one, when a
    new object overlaps or is closer than 2*r_min to an existing or another
    new object, or when it comes closer than r_min to the depot.
    """
    existing = {o.id for o in mission.objects}
    for obj in objects:
        if obj.id in existing:
            raise MissionError(f"{source}: object {obj.id!r}: id already used by an object of the mission")
    check_objects(objects, source)
    combined = list(mission.objects) + list(objects)
    n_old = len(mission.objects)
    r_min = mission.sensor.r_min
    geoms = _shapes(combined)
    check_spacing(combined, 2.0 * r_min, source, what=f"2*r_min = {2.0 * r_min:.2f}", skip_below=n_old, geoms=geoms)
    _check_depot(mission.depot.position, objects, r_min, source, geoms=geoms[n_old:])


def _label(obj: SiteObject) -> str:
    return f"object {obj.id!r}"


def check_mission(mission: Mission, source: str) -> None:
    """Every precondition on a whole mission: sensor band, objects alone, spacing, depot."""
    r_min, r_max = mission.sensor.r_min, mission.sensor.r_max
    if not r_min < r_max:
        raise MissionError(f"{source}: [sensor]: r_min = {r_min:g} must be less than r_max = {r_max:g}")
    if not mission.objects:
        raise MissionError(f"{source}: no objects: give at least one [[objects]] entry")
    check_objects(mission.objects, source)
    geoms = _shapes(mission.objects)
    check_spacing(mission.objects, 2.0 * r_min, source, what=f"2*r_min = {2.0 * r_min:.2f}", geoms=geoms)
    _check_depot(mission.depot.position, mission.objects, r_min, source, geoms=geoms)


def check_objects(objects: list[SiteObject], source: str) -> None:
    """Each object on its own: non-empty unique id, exactly one shape, a simple convex polygon."""
    seen: dict[str, int] = {}
    for i, obj in enumerate(objects):
        if not obj.id.strip():
            raise MissionError(f"{source}: object #{i + 1}: id must not be empty")
        if obj.id in seen:
            raise MissionError(
                f"{source}: duplicate object id {obj.id!r} (objects #{seen[obj.id] + 1} and #{i + 1})"
            )
        seen[obj.id] = i
        given = [name for name in SHAPE_FIELDS if getattr(obj, name) is not None]
        if not given:
            raise MissionError(f"{source}: {_label(obj)}: no shape; give exactly one of circle, polygon, ellipse")
        if len(given) > 1:
            raise MissionError(
                f"{source}: {_label(obj)}: has {len(given)} shapes ({', '.join(given)}); give exactly one"
            )
        if obj.polygon is not None:
            _check_polygon(obj, source)


def _fmt_pt(p: tuple[float, float]) -> str:
    return f"({p[0]:g}, {p[1]:g})"


def _cross(o: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def _segments_cross(p1, p2, p3, p4, eps: float) -> bool:
    """Closed segments p1p2 and p3p4 intersect (touching counts)."""
    d1, d2 = _cross(p3, p4, p1), _cross(p3, p4, p2)
    d3, d4 = _cross(p1, p2, p3), _cross(p1, p2, p4)
    if ((d1 > eps and d2 < -eps) or (d1 < -eps and d2 > eps)) and (
        (d3 > eps and d4 < -eps) or (d3 < -eps and d4 > eps)
    ):
        return True

    def on(p, q, r, d):  # r on segment pq, given collinearity measure d
        return abs(d) <= eps and min(p[0], q[0]) - eps <= r[0] <= max(p[0], q[0]) + eps and (
            min(p[1], q[1]) - eps <= r[1] <= max(p[1], q[1]) + eps
        )

    return on(p3, p4, p1, d1) or on(p3, p4, p2, d2) or on(p1, p2, p3, d3) or on(p1, p2, p4, d4)


def _edge_pairs_near(pts: list[tuple[float, float]], eps: float) -> list[tuple[int, int]]:
    """Non-adjacent edge pairs (i < j) of the closed polygon whose bounding boxes,
    grown by eps, meet; sorted by (i, j).  An STRtree keeps this O(n log n), so a
    polygon with many vertices is checked in a moment."""
    import numpy as np
    import shapely

    n = len(pts)
    P = np.asarray(pts, dtype=float)
    Q = np.roll(P, -1, axis=0)
    lo, hi = np.minimum(P, Q) - eps, np.maximum(P, Q) + eps
    boxes = shapely.box(lo[:, 0], lo[:, 1], hi[:, 0], hi[:, 1])
    a, b = shapely.STRtree(boxes).query(boxes)
    keep = (b >= a + 2) & ~((a == 0) & (b == n - 1))
    a, b = a[keep], b[keep]
    order = np.lexsort((b, a))
    return [(int(a[k]), int(b[k])) for k in order]


def _check_polygon(obj: SiteObject, source: str) -> None:
    raw = list(obj.polygon or [])
    # Indices refer to the file's vertex list; repeated consecutive vertices
    # (and a closing vertex equal to the first) are tolerated and skipped.
    idx: list[int] = []
    for i, p in enumerate(raw):
        if idx and tuple(raw[idx[-1]]) == tuple(p):
            continue
        idx.append(i)
    while len(idx) > 1 and tuple(raw[idx[-1]]) == tuple(raw[idx[0]]):
        idx.pop()
    distinct = len({tuple(p) for p in raw})
    label = _label(obj)
    if distinct < 3 or len(idx) < 3:
        raise MissionError(f"{source}: {label}: polygon needs at least 3 distinct vertices, got {distinct}")
    pts = [tuple(raw[i]) for i in idx]
    n = len(pts)
    scale = max(max(abs(c) for p in pts for c in p), 1.0)
    span = max(max(p[0] for p in pts) - min(p[0] for p in pts), max(p[1] for p in pts) - min(p[1] for p in pts))
    eps = 1e-12 * scale * max(span, 1.0)
    # Self-intersection: non-adjacent edges must not meet (first pair in vertex order).
    for i, j in _edge_pairs_near(pts, eps):
        a, c = pts[i], pts[j]
        if _segments_cross(a, pts[(i + 1) % n], c, pts[(j + 1) % n], eps):
            raise MissionError(
                f"{source}: {label}: polygon is self-intersecting: edge from vertex {idx[i]} {_fmt_pt(a)} "
                f"crosses edge from vertex {idx[j]} {_fmt_pt(c)}"
            )
    area2 = sum(pts[i][0] * pts[(i + 1) % n][1] - pts[(i + 1) % n][0] * pts[i][1] for i in range(n))
    if abs(area2) <= eps * span:
        raise MissionError(f"{source}: {label}: polygon has zero area (all vertices on one line)")
    sign = 1.0 if area2 > 0 else -1.0
    tol = 1e-9 * span * span
    for k in range(n):
        turn = _cross(pts[k - 1], pts[k], pts[(k + 1) % n]) * sign
        if turn < -tol:
            raise MissionError(
                f"{source}: {label}: polygon is not convex at vertex {idx[k]} {_fmt_pt(pts[k])}"
            )
        if turn <= tol:
            # Collinear here: reject a spike that doubles back on itself.
            u = (pts[k][0] - pts[k - 1][0], pts[k][1] - pts[k - 1][1])
            v = (pts[(k + 1) % n][0] - pts[k][0], pts[(k + 1) % n][1] - pts[k][1])
            if u[0] * v[0] + u[1] * v[1] < 0:
                raise MissionError(
                    f"{source}: {label}: polygon is not convex at vertex {idx[k]} {_fmt_pt(pts[k])} "
                    f"(the boundary doubles back)"
                )


def _shapes(objects: list[SiteObject]) -> list[Any]:
    from planner.shapes import shape_of  # shapely on first use: `import planner.mission` stays light for the CLI

    return [shape_of(o) for o in objects]


def check_spacing(
    objects: list[SiteObject],
    min_gap: float,
    source: str,
    *,
    what: str,
    skip_below: int = 0,
    geoms: list[Any] | None = None,
) -> None:
    """Pairwise gap >= min_gap (0: no overlap), via an STRtree of shape_of polygons.

    Pairs with both indices below ``skip_below`` are assumed already valid.
    """
    import numpy as np
    import shapely

    if len(objects) < 2:
        return
    if geoms is None:
        geoms = _shapes(objects)
    tree = shapely.STRtree(geoms)
    q_idx = np.arange(skip_below, len(geoms))
    if min_gap > 0:
        pairs = tree.query(np.asarray(geoms, dtype=object)[q_idx], predicate="dwithin", distance=min_gap)
    else:
        pairs = tree.query(np.asarray(geoms, dtype=object)[q_idx], predicate="intersects")
    a = q_idx[pairs[0]]
    b = pairs[1]
    keep = a != b
    a, b = a[keep], b[keep]
    if a.size == 0:
        return
    i = np.minimum(a, b)
    j = np.maximum(a, b)
    # Candidates in file order, so the first violation is deterministic.
    order = np.lexsort((j, i))
    limit = min_gap * (1.0 - _REL_TOL)
    for k in order:
        ii, jj = int(i[k]), int(j[k])
        if jj < skip_below:
            continue
        gi, gj = geoms[ii], geoms[jj]
        oi, oj = objects[ii], objects[jj]
        if gi.intersects(gj):
            raise MissionError(f"{source}: objects {oi.id!r} and {oj.id!r} overlap")
        d = gi.distance(gj)
        if d < limit:
            raise MissionError(
                f"{source}: object {oi.id!r} is {_fmt_gap(d, min_gap)} from {oj.id!r}; "
                f"objects must be at least {what} apart{_curve_note(d, min_gap, oi, oj)}"
            )


def _check_depot(
    position: tuple[float, float],
    objects: list[SiteObject],
    r_min: float,
    source: str,
    *,
    geoms: list[Any] | None = None,
) -> None:
    import shapely
    from shapely.geometry import Point as _P

    depot = _P(position)
    if geoms is None:
        geoms = _shapes(objects)
    tree = shapely.STRtree(geoms)
    hits = sorted(int(k) for k in tree.query(depot, predicate="dwithin", distance=r_min))
    limit = r_min * (1.0 - _REL_TOL)
    for k in hits:
        g, obj = geoms[k], objects[k]
        if g.covers(depot):
            raise MissionError(f"{source}: [depot] position {_fmt_pt(position)} is inside {_label(obj)}")
        d = g.distance(depot)
        if d < limit:
            raise MissionError(
                f"{source}: [depot] position {_fmt_pt(position)} is {_fmt_gap(d, r_min)} from {_label(obj)}; "
                f"the depot must be at least r_min = {r_min:.2f} from every object{_curve_note(d, r_min, obj)}"
            )


def _fmt_gap(d: float, limit: float) -> str:
    """Two decimals, or more when two would round up to the limit itself."""
    for digits in (2, 4, 6):
        text = f"{d:.{digits}f}"
        if float(text) < limit:
            return text
    return f"{d:.9f}"


def _curve_note(d: float, limit: float, *objs: SiteObject) -> str:
    if d > limit * 0.99 and any(o.polygon is None for o in objs):
        return " (circles and ellipses are measured by their circumscribed 128-gons, see planner.shapes)"
    return ""
