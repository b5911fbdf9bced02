"""Boundary coverage check: the sensor model of Section II, used as the oracle.

Williams & Burdick (ICRA 2006), Section II: a boundary point ``p`` of an object
with outward normal ``n`` is *inspected* when some path point ``q`` lies on the
normal ray at ``p`` with ``r_min <= |q - p| <= r_max`` and the sight line
``p-q`` crosses no object.  At a polygon corner any direction in the normal
cone counts.

How it is computed (exactly, not by sampling the boundary)
----------------------------------------------------------
Objects are convex polygons (``planner.shapes.shape_of``; circles and ellipses
are circumscribed 128-gons).  For a convex polygon ``P`` and a point ``q``
outside it, "``q`` lies on the normal ray (or in the normal cone) at ``p``" is
the same as "``p`` is the point of ``P`` nearest to ``q``", and then
``|q - p| = dist(q, P)``.  So every path point inspects at most one boundary
point of each object, its projection, and the inspected boundary of ``P`` is the
projection of the path points that are in ``P``'s band and can see their
projection.  Paths are polylines and are used as continuous segments (a long
straight edge with two waypoints counts along its whole length).

Each path segment near ``P`` is cut into pieces of at most ``spacing``.  A piece
whose points are all in the band (``dist`` is convex along a segment: its
maximum is at an end and its minimum is bounded below by the end tangents) and
whose two end sight lines are clear is *accepted*: its projection, the boundary
arc between the projections of its ends, is inspected.  A piece wholly out of
the band, or with both sight lines blocked, is rejected; any other piece is
halved, down to ``tolerance * r_min / 8``, and what is still undecided is
dropped (so the check errs on the side of "not inspected").  Inspected arcs are
kept as arc-length intervals, so percentages are by boundary length, exact up
to that resolution.

Tolerances (documented, deliberate)
-----------------------------------
- Radial: the band is ``[r_min * (1 - RADIAL_SLACK), r_max * (1 + RADIAL_SLACK)]``
  with ``RADIAL_SLACK = 1e-3``, so polylines on S_min built from polygon
  offsets (round joins drawn as chords) count.  The graph builder keeps required
  polylines at least ``r_min * (1 - 1e-3)`` from every object, the same figure.
- Lateral: ``tolerance`` is a fraction of ``r_min`` (default 0.02).  Gaps in an
  object's inspected boundary no longer than ``2 * tolerance * r_min`` are
  counted as inspected: this is the polylines meeting at a vertex, floating
  point, and bisection limits, not a real hole.  It never extends the end of an
  inspected stretch, so partial coverage is not inflated.
- Sight lines are tested against objects shrunk by ``1e-6`` of their size, so a
  sight line or a path that only grazes an object is not blocked / is no
  intrusion.  Occlusion is tested at the piece ends only: a shadow thinner than
  a piece between two visible ends is missed.

Intrusions: a path segment (or a single-waypoint path) meeting the interior of an
object shrunk by ``1e-6`` of its size is reported, one ``Intrusion`` per run of
consecutive segments of one path inside one object, at its entry point.

Modules
-------
The sensor model lives here; its parts are :mod:`planner.projection` (convex
objects prepared for projection), :mod:`planner.intervals` (arc-length interval
algebra) and :mod:`planner.intrusions` (paths entering objects).  This module
is the public API and re-exports what callers need:

- :func:`coverage`: percentages overall and per object, uncovered pieces, intrusions.
- :func:`path_intrusions`: intrusions only (no sensor needed).
- :func:`inspected_intervals` / :func:`inspected_intervals_each`: the inspected
  boundary as arc-length intervals, of one or several path sets.
- :func:`interval_shortfall`: what of one interval set another misses (plan revision, Section V).
"""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

import msgspec
import numpy as np
import shapely

from planner.errors import PlannerError
from planner.intervals import complement, covered_length, interval_shortfall, merge, merge_sorted
from planner.intrusions import Intrusion, find_intrusions, path_intrusions
from planner.projection import ConvexBoundary, prepare_objects, prepare_paths
from planner.schema import Sensor, SiteObject

__all__ = [
    "DEFAULT_TOLERANCE",
    "RADIAL_SLACK",
    "Intrusion",
    "CoverageReport",
    "coverage",
    "path_intrusions",
    "inspected_intervals",
    "inspected_intervals_each",
    "inspected_intervals_of_unions",
    "interval_shortfall",
]

DEFAULT_TOLERANCE = 0.02
"""Lateral tolerance as a fraction of r_min: gaps up to 2*tolerance*r_min are closed."""

RADIAL_SLACK = 1e-3
"""Relative widening of the sensor band [r_min, r_max] at both ends."""

_MAX_PIECE_FRACTION = 1.0 / 32.0
"""A piece is at most this fraction of the object's perimeter, so its projection is the short arc."""

Point = tuple[float, float]
Segment = tuple[Point, Point]


class CoverageReport(msgspec.Struct, frozen=True):
    """Result of :func:`coverage`.

    ``overall_pct`` and ``per_object`` are percentages (0..100) of boundary
    length.  ``uncovered`` maps the id of every object that is not fully
    inspected (and only those) to its uninspected boundary, as a list of
    segments along the object's polygon.
    """

    overall_pct: float
    per_object: dict[str, float]
    uncovered: dict[str, list[tuple[tuple[float, float], tuple[float, float]]]]
    intrusions: list[Intrusion]


def _check_sensor(sensor: Sensor) -> tuple[float, float]:
    r_min, r_max = float(sensor.r_min), float(sensor.r_max)
    if not (math.isfinite(r_min) and math.isfinite(r_max) and 0.0 < r_min < r_max):
        raise PlannerError(f"sensor: need 0 < r_min < r_max, got r_min={r_min}, r_max={r_max}")
    return r_min, r_max


def _check_options(r_min: float, spacing: float | None, tolerance: float) -> tuple[float, float]:
    if spacing is None:
        spacing = r_min / 4.0
    if not (math.isfinite(spacing) and spacing > 0.0):
        raise PlannerError(f"spacing must be a positive number, got {spacing}")
    if not (math.isfinite(tolerance) and tolerance >= 0.0):
        raise PlannerError(f"tolerance must be a non-negative number, got {tolerance}")
    return float(spacing), float(tolerance) * r_min


# ---------------------------------------------------------------------------
# The inspected arcs of each object
# ---------------------------------------------------------------------------


def _segments(paths: list[np.ndarray], labels: Sequence[int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Non-degenerate segments of all paths: endpoints A, B (S x 2 each) and the label of their path."""
    keep = [(arr, label) for arr, label in zip(paths, labels) if len(arr) >= 2]
    if not keep:
        return np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0, dtype=int)
    # all paths end to end, in order; a pair of consecutive points is a segment unless it
    # joins two paths (the last point of one and the first of the next) or repeats a point
    pts = np.concatenate([arr for arr, _ in keep])
    n = np.array([len(arr) for arr, _ in keep])
    a, b = pts[:-1], pts[1:]
    ok = np.any(a != b, axis=1)
    ok[np.cumsum(n)[:-1] - 1] = False
    lab = np.repeat(np.array([label for _, label in keep]), n)[:-1]
    return a[ok], b[ok], lab[ok]


def _point_segment_distance(c: np.ndarray, A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Distance from point c to each segment A[i]-B[i]."""
    D = B - A
    L2 = np.einsum("ij,ij->i", D, D)
    t = np.clip(np.einsum("ij,ij->i", c - A, D) / np.where(L2 > 0.0, L2, 1.0), 0.0, 1.0)
    F = A + t[:, None] * D - c
    return np.hypot(F[:, 0], F[:, 1])


def _clip_to_disc(
    A: np.ndarray, B: np.ndarray, lab: np.ndarray, c: np.ndarray, rho: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The parts of segments A-B inside the disc (c, rho); segments missing it are dropped.

    No point outside the disc around an object's vertices of radius
    (circumradius + r_max) can be in its band, so long segments (two-waypoint
    edges across a field) are only subdivided where it matters.
    """
    if not len(A):
        return A, B, lab
    D = B - A
    F = A - c
    qa = np.einsum("ij,ij->i", D, D)
    qb = 2.0 * np.einsum("ij,ij->i", F, D)
    qc = np.einsum("ij,ij->i", F, F) - rho * rho
    disc = qb * qb - 4.0 * qa * qc
    hit = disc >= 0.0
    root = np.sqrt(np.where(hit, disc, 0.0))
    t0 = np.clip((-qb - root) / (2.0 * qa), 0.0, 1.0)
    t1 = np.clip((-qb + root) / (2.0 * qa), 0.0, 1.0)
    keep = hit & (t1 > t0)
    # a hair of margin so that rounding never cuts a point that is in the band
    t0 = np.maximum(0.0, t0[keep] - 1e-9)
    t1 = np.minimum(1.0, t1[keep] + 1e-9)
    Ak, Dk = A[keep], D[keep]
    return Ak + t0[:, None] * Dk, Ak + t1[:, None] * Dk, lab[keep]


def _neighbours(objs: list[ConvexBoundary], reach: float) -> list[list[int]]:
    """For each object, the other objects within ``reach``: the only ones that can block its sight lines."""
    polys = np.asarray([o.poly for o in objs], dtype=object)
    tree = shapely.STRtree(polys)
    src, dst = tree.query(polys, predicate="dwithin", distance=reach)
    nb: list[list[int]] = [[] for _ in objs]
    for i, j in zip(src.tolist(), dst.tolist()):
        if i != j:
            nb[i].append(j)
    return nb


def _visible(obj: ConvexBoundary, others: list[ConvexBoundary], P: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """Whether each sight line P[i]-Q[i] misses every (shrunk) object in ``others``."""
    vis = np.ones(len(P), dtype=bool)
    if not others or not len(P):
        return vis
    lo = np.minimum(P, Q)
    hi = np.maximum(P, Q)
    for other in others:
        minx, miny, maxx, maxy = other.bounds
        cand = np.nonzero(vis & (lo[:, 0] <= maxx) & (hi[:, 0] >= minx) & (lo[:, 1] <= maxy) & (hi[:, 1] >= miny))[0]
        if len(cand):
            near = _point_segment_distance(other.center, P[cand], Q[cand]) <= other.radius
            cand = cand[near]
        if not len(cand):
            continue
        lines = shapely.linestrings(np.stack([P[cand], Q[cand]], axis=1))
        vis[cand[shapely.intersects(lines, other.shrunk)]] = False
    return vis


class _Eval(NamedTuple):
    d: np.ndarray
    s: np.ndarray
    g: np.ndarray  # unit gradient of the distance (q - p)/d, 0 inside
    vis: np.ndarray


def _evaluate(obj: ConvexBoundary, others: list[ConvexBoundary], X: np.ndarray, r_lo: float, r_hi: float) -> _Eval:
    d, s, p = obj.project(X)
    safe = np.where(d > 0.0, d, 1.0)
    g = np.where((d > 0.0)[:, None], (X - p) / safe[:, None], 0.0)
    vis = np.zeros(len(X), dtype=bool)
    band = (d >= r_lo) & (d <= r_hi)
    idx = np.nonzero(band)[0]
    vis[idx] = _visible(obj, others, p[idx], X[idx])
    return _Eval(d=d, s=s, g=g, vis=vis)


def _take(ev: _Eval, idx: np.ndarray) -> _Eval:
    return _Eval(d=ev.d[idx], s=ev.s[idx], g=ev.g[idx], vis=ev.vis[idx])


def _cat(a: _Eval, b: _Eval) -> _Eval:
    return _Eval(
        d=np.concatenate([a.d, b.d]),
        s=np.concatenate([a.s, b.s]),
        g=np.concatenate([a.g, b.g]),
        vis=np.concatenate([a.vis, b.vis]),
    )


def _object_arcs(
    obj: ConvexBoundary,
    others: list[ConvexBoundary],
    A: np.ndarray,
    B: np.ndarray,
    lab: np.ndarray,
    r_lo: float,
    r_hi: float,
    spacing: float,
    resolution: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Arc-length intervals (K x 2, start <= end, unmerged) of obj inspected by segments A-B,
    with the label of the segment each comes from."""
    if not len(A):
        return np.zeros((0, 2)), np.zeros(0, dtype=int)
    h = min(spacing, obj.perimeter * _MAX_PIECE_FRACTION)
    D = B - A
    seg_len = np.hypot(D[:, 0], D[:, 1])
    n = np.maximum(1, np.ceil(seg_len / h).astype(int))
    # the n+1 subdivision points of each segment, evaluated once
    seg_of_pt = np.repeat(np.arange(len(A)), n + 1)
    first = np.concatenate([[0], np.cumsum(n + 1)[:-1]])
    k = np.arange(len(seg_of_pt)) - first[seg_of_pt]
    X = A[seg_of_pt] + (k / n[seg_of_pt])[:, None] * D[seg_of_pt]
    ev = _evaluate(obj, others, X, r_lo, r_hi)
    ia = np.nonzero(k < n[seg_of_pt])[0]
    ib = ia + 1
    Xa, Xb = X[ia], X[ib]
    la = lab[seg_of_pt[ia]]
    ea, eb = _take(ev, ia), _take(ev, ib)

    accepted: list[np.ndarray] = []
    accepted_lab: list[np.ndarray] = []
    depth_limit = max(1, int(math.ceil(math.log2(max(h / resolution, 2.0)))))
    for depth in range(depth_limit + 1):
        if not len(Xa):
            break
        ell = np.hypot(*(Xb - Xa).T)
        u = (Xb - Xa) / np.where(ell > 0.0, ell, 1.0)[:, None]
        ga = np.einsum("ij,ij->i", u, ea.g)
        gb = np.einsum("ij,ij->i", u, eb.g)
        da, db = ea.d, eb.d
        dmax = np.maximum(da, db)  # the maximum of a convex function on a segment is at an end
        # lower bound of the minimum: the 1-Lipschitz bound and the tangent lines at the ends
        lip = 0.5 * (da + db - ell)
        denom = ga - gb
        interior = (ga < 0.0) & (gb > 0.0) & (denom < 0.0)
        t0 = np.where(interior, (db - da - gb * ell) / np.where(interior, denom, -1.0), 0.0)
        tang = np.where(interior, da + ga * t0, np.where(ga >= 0.0, da, db))
        dmin_lb = np.maximum(lip, tang)
        in_band = (dmin_lb >= r_lo) & (dmax <= r_hi)
        out = (dmax < r_lo) | (dmin_lb > r_hi)
        accept = in_band & ea.vis & eb.vis
        reject = out | (in_band & ~ea.vis & ~eb.vis)
        if np.any(accept):
            accepted.append(np.column_stack([ea.s[accept], eb.s[accept]]))
            accepted_lab.append(la[accept])
        undecided = np.nonzero(~accept & ~reject)[0]
        if depth == depth_limit or not len(undecided):
            break
        Xa, Xb = Xa[undecided], Xb[undecided]
        la = np.concatenate([la[undecided], la[undecided]])
        ea, eb = _take(ea, undecided), _take(eb, undecided)
        Xm = 0.5 * (Xa + Xb)
        em = _evaluate(obj, others, Xm, r_lo, r_hi)
        Xa, Xb = np.concatenate([Xa, Xm]), np.concatenate([Xm, Xb])
        ea, eb = _cat(ea, em), _cat(em, eb)

    if not accepted:
        return np.zeros((0, 2)), np.zeros(0, dtype=int)
    S = np.concatenate(accepted)
    labs = np.concatenate(accepted_lab)
    lo = np.minimum(S[:, 0], S[:, 1])
    hi = np.maximum(S[:, 0], S[:, 1])
    L = obj.perimeter
    wrap = (hi - lo) > 0.5 * L  # the short way round passes arc position 0
    plain = np.column_stack([lo[~wrap], hi[~wrap]])
    w_hi = np.column_stack([hi[wrap], np.full(int(wrap.sum()), L)])
    w_lo = np.column_stack([np.zeros(int(wrap.sum())), lo[wrap]])
    return np.concatenate([plain, w_hi, w_lo]), np.concatenate([labs[~wrap], labs[wrap], labs[wrap]])


class _Scene:
    """Objects, band and options, prepared once for several path sets."""

    def __init__(self, objs: list[ConvexBoundary], sensor: Sensor, spacing: float | None, tolerance: float) -> None:
        r_min, r_max = _check_sensor(sensor)
        self.spacing, self.tol = _check_options(r_min, spacing, tolerance)
        self.objs = objs
        self.r_lo = r_min * (1.0 - RADIAL_SLACK)
        self.r_hi = r_max * (1.0 + RADIAL_SLACK)
        self.resolution = max(self.tol, 1e-6 * r_min) / 8.0
        self._nb: list[list[int]] | None = None
        self._reach = None

    def arcs(self, paths: Sequence[Sequence[Point]]) -> list[list[tuple[float, float]]]:
        """Merged inspected arc-length intervals of each object."""
        return self.arcs_of_groups([paths])[0]

    def arcs_of_groups(self, groups: Sequence[Sequence[Sequence[Point]]],
                       unions: Sequence[Sequence[int]] | None = None) -> list[list[list[tuple[float, float]]]]:
        """``arcs`` of several path sets at once: result[group][object] -> intervals.

        With ``unions``: result[u][object] -> the intervals of the path sets ``unions[u]`` taken
        together (each segment's intervals are its own, so this is ``arcs`` of their paths)."""
        objs = self.objs
        n_out = len(groups) if unions is None else len(unions)
        arrs: list[np.ndarray] = []
        labels: list[int] = []
        for g, paths in enumerate(groups):
            got = prepare_paths(paths)
            arrs.extend(got)
            labels.extend([g] * len(got))
        A, B, lab = _segments(arrs, labels)
        result: list[list[list[tuple[float, float]]]] = [[[] for _ in objs] for _ in range(n_out)]
        if not objs or not len(A):
            return result
        if unions is not None:  # each path set's unions, as CSR rows: a raw interval goes to each
            of_group: list[list[int]] = [[] for _ in groups]
            for u, members in enumerate(unions):
                for g in members:
                    of_group[g].append(u)
            u_count = np.array([len(x) for x in of_group], dtype=np.int64)
            u_start = np.concatenate(([0], np.cumsum(u_count)[:-1]))
            u_ids = np.array([u for x in of_group for u in x], dtype=np.int64)
        if self._nb is None:
            self._nb = _neighbours(objs, self.r_hi)
            boxes = shapely.box(*np.asarray([o.bounds for o in objs]).T)
            self._reach = shapely.buffer(boxes, self.r_hi, join_style="mitre")
        seg_tree = shapely.STRtree(shapely.linestrings(np.stack([A, B], axis=1)))
        oi, si = seg_tree.query(self._reach)  # (object, segment) pairs whose boxes meet
        order = np.lexsort((si, oi))
        oi, si = oi[order], si[order]
        cuts = np.nonzero(np.diff(oi))[0] + 1
        for start, stop in zip(np.concatenate([[0], cuts]), np.concatenate([cuts, [len(oi)]])):
            if stop <= start:
                continue
            i = int(oi[start])
            obj = objs[i]
            segs = si[start:stop]
            a, b, la = _clip_to_disc(A[segs], B[segs], lab[segs], obj.center, obj.radius + self.r_hi)
            if not len(a):
                continue
            others = [objs[j] for j in self._nb[i]]
            iv, ivlab = _object_arcs(obj, others, a, b, la, self.r_lo, self.r_hi, self.spacing, self.resolution)
            if unions is not None:
                rep = u_count[ivlab]
                row = np.repeat(np.arange(len(ivlab)), rep)
                nth = np.arange(len(row)) - np.repeat(np.cumsum(rep) - rep, rep)
                iv, ivlab = iv[row], u_ids[u_start[ivlab[row]] + nth]
            if not len(iv):  # nothing of this object inspected: no intervals
                continue
            if unions is None and len(groups) == 1:
                result[0][i] = merge(iv, obj.perimeter, 2.0 * self.tol)
                continue
            # every path set's intervals clipped and sorted in one pass (by set, then start, end),
            # each set merged in plain Python: merge's result, without its per-call sort
            L = obj.perimeter
            ivc = np.clip(iv, 0.0, L)
            order = np.lexsort((ivc[:, 1], ivc[:, 0], ivlab))
            labs = ivlab[order].tolist()
            rows = ivc[order].tolist()
            lo = 0
            for hi in np.concatenate((np.flatnonzero(np.diff(ivlab[order])) + 1, [len(labs)])).tolist():
                result[labs[lo]][i] = merge_sorted(rows[lo:hi], L, 2.0 * self.tol)
                lo = hi
        return result


def _arcs(
    objs: list[ConvexBoundary],
    sensor: Sensor,
    paths: Sequence[Sequence[Point]],
    spacing: float | None,
    tolerance: float,
) -> list[list[tuple[float, float]]]:
    """Merged inspected arc-length intervals of each object."""
    return _Scene(objs, sensor, spacing, tolerance).arcs(paths)


# ---------------------------------------------------------------------------
# Public API
# ---------------------------------------------------------------------------


def inspected_intervals(
    objects: Sequence[SiteObject],
    sensor: Sensor,
    paths: Sequence[Sequence[Point]],
    *,
    spacing: float | None = None,
    tolerance: float = DEFAULT_TOLERANCE,
) -> dict[str, list[tuple[float, float]]]:
    """The inspected boundary of each object as arc-length intervals (Section II).

    Arc length runs counter-clockwise along ``shape_of(obj).exterior`` from its
    first vertex.  The intervals are sorted and disjoint within
    ``[0, perimeter]``; a stretch across the first vertex appears as two
    intervals ``(a, perimeter)`` and ``(0, b)``.  Zero-length intervals are
    corners seen only through their normal cone.

    Parameters
    ----------
    objects : sequence of SiteObject
        Convex objects with unique ids.
    sensor : Sensor
        The band ``[r_min, r_max]``.
    paths : sequence of polylines
        Each a sequence of (x, y) waypoints, used as continuous segments.
    spacing : float, optional
        Initial piece length along the paths (default ``r_min / 4``, and at most
        1/32 of the object's perimeter).
    tolerance : float
        Lateral tolerance as a fraction of r_min (module docstring).

    Raises
    ------
    PlannerError
        Duplicate ids, non-convex or empty shapes, a bad sensor band, non-finite
        waypoints, a non-positive spacing or a negative tolerance.
    """
    objs = prepare_objects(objects)
    arcs = _arcs(objs, sensor, paths, spacing, tolerance)
    return {o.id: a for o, a in zip(objs, arcs)}


def inspected_intervals_each(
    objects: Sequence[SiteObject],
    sensor: Sensor,
    path_sets: Sequence[Sequence[Sequence[Point]]],
    *,
    spacing: float | None = None,
    tolerance: float = DEFAULT_TOLERANCE,
) -> list[dict[str, list[tuple[float, float]]]]:
    """:func:`inspected_intervals` of several path sets in one pass.

    ``result[k]`` is what ``inspected_intervals(objects, sensor, path_sets[k])``
    returns.  The objects are prepared and the segments indexed once, so
    asking what each of many edges inspects costs about one call.
    """
    scene = _Scene(prepare_objects(objects), sensor, spacing, tolerance)
    out: list[dict[str, list[tuple[float, float]]]] = []
    for arcs in scene.arcs_of_groups(path_sets):
        out.append({o.id: a for o, a in zip(scene.objs, arcs)})
    return out


def inspected_intervals_of_unions(
    objects: Sequence[SiteObject],
    sensor: Sensor,
    path_sets: Sequence[Sequence[Sequence[Point]]],
    unions: Sequence[Sequence[int]],
    *,
    spacing: float | None = None,
    tolerance: float = DEFAULT_TOLERANCE,
) -> list[dict[str, list[tuple[float, float]]]]:
    """:func:`inspected_intervals` of unions of path sets, each segment evaluated once.

    ``result[u]`` is what ``inspected_intervals`` returns for the paths of
    ``path_sets[g]`` for every g in ``unions[u]``: what a segment inspects does
    not depend on the path it belongs to, so each segment's intervals are
    computed once and merged into every union it is in.  (``planner.cover``:
    the pieces of one curve under several ways of cutting it.)
    """
    scene = _Scene(prepare_objects(objects), sensor, spacing, tolerance)
    return [{o.id: a for o, a in zip(scene.objs, arcs)} for arcs in scene.arcs_of_groups(path_sets, unions)]


def coverage(
    objects: Sequence[SiteObject],
    sensor: Sensor,
    paths: Sequence[Sequence[Point]],
    *,
    spacing: float | None = None,
    tolerance: float = DEFAULT_TOLERANCE,
) -> CoverageReport:
    """How much of the objects' boundary the paths inspect, and which paths enter an object.

    The sensor model of Section II (see the module docstring for the exact
    rule and its tolerances).  Percentages are by boundary length of the
    objects' polygons (``planner.shapes.shape_of``); with no objects the
    coverage is vacuously 100%.

    Parameters
    ----------
    objects : sequence of SiteObject
    sensor : Sensor
    paths : sequence of polylines
        Sequences of (x, y) waypoints; consecutive waypoints are joined by
        straight segments.
    spacing : float, optional
        See :func:`inspected_intervals`.
    tolerance : float
        Fraction of r_min; gaps up to ``2 * tolerance * r_min`` are closed.

    Returns
    -------
    CoverageReport

    Raises
    ------
    PlannerError
        As :func:`inspected_intervals`.
    """
    objs = prepare_objects(objects)
    arcs = _arcs(objs, sensor, paths, spacing, tolerance)
    per_object: dict[str, float] = {}
    uncovered: dict[str, list[Segment]] = {}
    total = 0.0
    done = 0.0
    for obj, iv in zip(objs, arcs):
        L = obj.perimeter
        got = covered_length(iv, L)
        total += L
        done += got
        per_object[obj.id] = 100.0 if got >= L else 100.0 * got / L
        if got < L:
            pieces: list[Segment] = []
            for a, b in complement(iv, L):
                pts = obj.ring_points(a, b)
                for p, q in zip(pts[:-1], pts[1:]):
                    if np.any(p != q):
                        pieces.append(((float(p[0]), float(p[1])), (float(q[0]), float(q[1]))))
            uncovered[obj.id] = pieces
    overall = 100.0 if done >= total else 100.0 * done / total
    return CoverageReport(
        overall_pct=overall,
        per_object=per_object,
        uncovered=uncovered,
        intrusions=find_intrusions(objs, prepare_paths(paths)),
    )
