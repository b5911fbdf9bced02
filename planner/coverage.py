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

Which function
--------------
- :func:`coverage`: percentages overall and per object, uncovered pieces, intrusions.
- :func:`path_intrusions`: intrusions only (no sensor needed).
- :func:`inspected_intervals`: the inspected boundary as arc-length intervals.
- :func:`inspected_at`: is this boundary point inspected?
- :func:`boundary_samples` / :func:`covered_mask`: booleans on fixed boundary samples.
- :func:`covered_fraction`, :func:`already_inspected`: does one path set already
  inspect what another one would (plan revision with new objects, Section V)?
"""

from __future__ import annotations

import math
from typing import Mapping, NamedTuple, Sequence

import msgspec
import numpy as np
import shapely

from planner.errors import PlannerError
from planner.mission import Sensor, SiteObject
from planner.shapes import shape_of

__all__ = [
    "DEFAULT_TOLERANCE",
    "RADIAL_SLACK",
    "Intrusion",
    "CoverageReport",
    "coverage",
    "path_intrusions",
    "inspected_intervals",
    "inspected_at",
    "boundary_samples",
    "covered_mask",
    "inspected_mask",
    "covered_fraction",
    "already_inspected",
    "interval_shortfall",
    "inspected_intervals_each",
]

DEFAULT_TOLERANCE = 0.02
"""Lateral tolerance as a fraction of r_min: gaps up to 2*tolerance*r_min are closed."""

RADIAL_SLACK = 1e-3
"""Relative widening of the sensor band [r_min, r_max] at both ends."""

_SHRINK = 1e-6
"""Objects are shrunk by this fraction of their size for intrusion and sight tests."""

_MAX_PIECE_FRACTION = 1.0 / 32.0
"""A piece is at most this fraction of the object's perimeter, so its projection is the short arc."""

Point = tuple[float, float]
Segment = tuple[Point, Point]


class Intrusion(msgspec.Struct, frozen=True):
    """A path piece that enters an object: ``paths[path_index]`` enters ``object_id`` at ``point``."""

    path_index: int
    object_id: str
    point: Point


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


# ---------------------------------------------------------------------------
# Objects and paths
# ---------------------------------------------------------------------------


class _Obj:
    """A convex object prepared for projection: CCW vertices, edges, normals, arc lengths."""

    __slots__ = ("id", "poly", "shrunk", "V", "E", "L", "L2", "N", "c", "cum", "perimeter", "bounds", "center", "radius")

    def __init__(self, obj: SiteObject) -> None:
        self.id = obj.id
        try:
            poly = shape_of(obj)
        except (ValueError, TypeError) as exc:
            raise PlannerError(f"object {obj.id!r}: {exc}") from None
        if poly.is_empty or not poly.is_valid or poly.area <= 0.0:
            raise PlannerError(f"object {obj.id!r}: its shape is not a valid polygon with positive area")
        if poly.area < poly.convex_hull.area * (1.0 - 1e-7):
            raise PlannerError(f"object {obj.id!r} is not convex; the coverage check assumes convex objects")
        coords = np.asarray(poly.exterior.coords, dtype=float)[:-1]
        # drop repeated vertices: they would give zero-length edges
        keep = np.ones(len(coords), dtype=bool)
        keep[1:] = np.any(np.abs(np.diff(coords, axis=0)) > 0.0, axis=1)
        if len(coords) > 1 and np.all(coords[-1] == coords[0]):
            keep[-1] = False
        V = coords[keep]
        E = np.roll(V, -1, axis=0) - V
        L = np.hypot(E[:, 0], E[:, 1])
        self.poly = poly
        minx, miny, maxx, maxy = poly.bounds
        size = max(maxx - minx, maxy - miny)
        shrunk = poly.buffer(-_SHRINK * size, join_style="mitre")
        self.shrunk = shrunk if not shrunk.is_empty else poly
        shapely.prepare(self.shrunk)
        self.V, self.E, self.L = V, E, L
        self.L2 = L * L
        self.N = np.column_stack([E[:, 1], -E[:, 0]]) / L[:, None]  # outward for CCW
        self.c = np.einsum("ij,ij->i", V, self.N)
        self.cum = np.concatenate([[0.0], np.cumsum(L)])
        self.perimeter = float(self.cum[-1])
        self.bounds = (minx, miny, maxx, maxy)
        self.center = V.mean(axis=0)
        self.radius = float(np.max(np.hypot(*(V - self.center).T)))

    def project(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Distance to the polygon (0 inside), arc position and foot of each point of X (n x 2).

        For a convex polygon the edge with the largest signed distance holds the
        nearest point (it is the edge in whose strip the point lies, or one of
        the two edges at the corner whose cone it is in); its neighbours are
        also tried against rounding.
        """
        m = len(self.V)
        if m <= 24 or len(X) < 64:
            return self._project_full(X)
        # Many edges (circles, ellipses): search a window around the best of
        # every stride-th edge, then check the answer with the normal cone and
        # redo the points that fail with the full search.
        stride = int(math.isqrt(m))
        coarse = np.arange(0, m, stride)
        j0 = coarse[np.argmax(X @ self.N[coarse].T - self.c[coarse], axis=1)]
        win = (j0[:, None] + np.arange(-stride, stride + 1)[None, :]) % m
        Sw = X[:, None, 0] * self.N[win, 0] + X[:, None, 1] * self.N[win, 1] - self.c[win]
        jstar = win[np.arange(len(X)), np.argmax(Sw, axis=1)]
        d, s, p, t, j = self._feet(X, jstar)
        ok = self._in_normal_cone(X, p, t, j)
        bad = np.nonzero(~ok)[0]
        if len(bad):
            d2, s2, p2 = self._project_full(X[bad])
            d[bad], s[bad], p[bad] = d2, s2, p2
        return d, s, p

    def _project_full(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        S = X @ self.N.T - self.c
        jstar = np.argmax(S, axis=1)
        inside = S[np.arange(len(X)), jstar] <= 0.0
        d, s, p, _, _ = self._feet(X, jstar)
        d[inside] = 0.0
        return d, s, p

    def _feet(self, X: np.ndarray, jstar: np.ndarray):
        """Nearest point on edges jstar-1, jstar, jstar+1: distance, arc position, foot, t, edge."""
        m = len(self.V)
        j = (jstar[:, None] + np.array([-1, 0, 1])[None, :]) % m  # n x 3 candidate edges
        v0 = self.V[j]
        e = self.E[j]
        w = X[:, None, :] - v0
        t = np.clip((w[..., 0] * e[..., 0] + w[..., 1] * e[..., 1]) / self.L2[j], 0.0, 1.0)
        r = w - t[..., None] * e  # X minus the foot
        d2 = r[..., 0] ** 2 + r[..., 1] ** 2
        k = np.argmin(d2, axis=1)
        rows = np.arange(len(X))
        jb, tb = j[rows, k], t[rows, k]
        p = X - r[rows, k]
        return np.sqrt(d2[rows, k]), self.cum[jb] + tb * self.L[jb], p, tb, jb

    def _in_normal_cone(self, X: np.ndarray, p: np.ndarray, t: np.ndarray, j: np.ndarray) -> np.ndarray:
        """Whether X - p lies (strictly outward) in the normal cone at p: then p is X's projection."""
        m = len(self.V)
        w = X - p
        on_edge = (t > 0.0) & (t < 1.0)
        ok = on_edge & (np.einsum("ij,ij->i", w, self.N[j]) > 0.0)
        # at a vertex: the vertex index, and the edges into and out of it
        v = np.where(t >= 1.0, (j + 1) % m, j)
        e_in = self.E[(v - 1) % m]
        e_out = self.E[v]
        at_vertex = ~on_edge & (np.einsum("ij,ij->i", w, e_in) >= 0.0) & (np.einsum("ij,ij->i", w, e_out) <= 0.0)
        at_vertex &= np.einsum("ij,ij->i", w, w) > 0.0
        return ok | at_vertex

    def ring_points(self, s0: float, s1: float) -> np.ndarray:
        """The boundary polyline from arc position s0 to s1 (0 <= s0 <= s1 <= perimeter)."""
        inner = np.nonzero((self.cum[1:-1] > s0) & (self.cum[1:-1] < s1))[0] + 1
        pts = [self.at(s0)] + [self.V[i] for i in inner] + [self.at(s1)]
        return np.asarray(pts)

    def at(self, s: float) -> np.ndarray:
        """The boundary point at arc position s."""
        s = min(max(s, 0.0), self.perimeter)
        j = int(np.searchsorted(self.cum, s, side="right") - 1)
        j = min(max(j, 0), len(self.V) - 1)
        t = (s - self.cum[j]) / self.L[j]
        return self.V[j] + min(max(t, 0.0), 1.0) * self.E[j]


_PREPARED: dict[bytes, _Obj] = {}
"""Memo of prepared objects keyed by their encoding.  A prepared object is
immutable (read-only arrays, shapely geometries), so sharing one between calls
is invisible to callers; revision and the simulator check the same objects
thousands of times."""

_PREPARED_MAX = 4096


def _prepared(obj: SiteObject) -> _Obj:
    key = msgspec.json.encode(obj)
    got = _PREPARED.get(key)
    if got is None:
        got = _Obj(obj)
        for name in ("V", "E", "L", "L2", "N", "c", "cum", "center"):
            getattr(got, name).setflags(write=False)
        if len(_PREPARED) >= _PREPARED_MAX:
            _PREPARED.clear()
        _PREPARED[key] = got
    return got


def _prepare_objects(objects: Sequence[SiteObject]) -> list[_Obj]:
    seen: set[str] = set()
    out = []
    for obj in objects:
        if obj.id in seen:
            raise PlannerError(f"object id {obj.id!r} appears twice")
        seen.add(obj.id)
        out.append(_prepared(obj))
    return out


def _prepare_paths(paths: Sequence[Sequence[Point]]) -> list[np.ndarray]:
    out = []
    for k, path in enumerate(paths):
        try:
            arr = np.asarray(path, dtype=float)
        except (TypeError, ValueError):
            raise PlannerError(f"path {k}: waypoints must be (x, y) pairs of numbers") from None
        if arr.size == 0:
            out.append(np.zeros((0, 2)))
            continue
        if arr.ndim != 2 or arr.shape[1] != 2:
            raise PlannerError(f"path {k}: waypoints must be (x, y) pairs, got shape {arr.shape}")
        bad = np.nonzero(~np.all(np.isfinite(arr), axis=1))[0]
        if len(bad):
            raise PlannerError(f"path {k}, waypoint {int(bad[0])}: coordinates must be finite")
        out.append(arr)
    return out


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
    As, Bs, Ls = [], [], []
    for arr, label in zip(paths, labels):
        if len(arr) >= 2:
            a, b = arr[:-1], arr[1:]
            ok = np.any(a != b, axis=1)
            As.append(a[ok])
            Bs.append(b[ok])
            Ls.append(np.full(int(ok.sum()), label))
    if not As:
        return np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0, dtype=int)
    return np.concatenate(As), np.concatenate(Bs), np.concatenate(Ls)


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


def _neighbours(objs: list[_Obj], reach: float) -> list[list[int]]:
    """For each object, the other objects within ``reach``: the only ones that can block its sight lines."""
    polys = np.asarray([o.poly for o in objs], dtype=object)
    tree = shapely.STRtree(polys)
    src, dst = tree.query(polys, predicate="dwithin", distance=reach)
    nb: list[list[int]] = [[] for _ in objs]
    for i, j in zip(src.tolist(), dst.tolist()):
        if i != j:
            nb[i].append(j)
    return nb


def _visible(obj: _Obj, others: list[_Obj], P: np.ndarray, Q: np.ndarray) -> np.ndarray:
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


def _evaluate(obj: _Obj, others: list[_Obj], X: np.ndarray, r_lo: float, r_hi: float) -> _Eval:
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
    obj: _Obj,
    others: list[_Obj],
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


def _merge(iv: np.ndarray, L: float, gap: float) -> list[tuple[float, float]]:
    """Union of intervals in [0, L], closing gaps <= gap (cyclically); sorted, disjoint."""
    if not len(iv):
        return []
    iv = np.clip(iv, 0.0, L)
    iv = iv[np.lexsort((iv[:, 1], iv[:, 0]))]
    reach = np.maximum.accumulate(iv[:, 1])
    new = np.concatenate([[True], iv[1:, 0] > reach[:-1] + gap])
    first = np.nonzero(new)[0]
    last = np.concatenate([first[1:] - 1, [len(iv) - 1]])
    merged = np.column_stack([iv[first, 0], reach[last]]).tolist()
    # cyclic: the gap across arc position 0
    if merged[0][0] + (L - merged[-1][1]) <= gap:
        if len(merged) == 1:
            return [(0.0, L)]
        merged[0][0] = 0.0
        merged[-1][1] = L
    return [(a, b) for a, b in merged]


class _Scene:
    """Objects, band and options, prepared once for several path sets."""

    def __init__(self, objs: list[_Obj], sensor: Sensor, spacing: float | None, tolerance: float) -> None:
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

    def arcs_of_groups(self, groups: Sequence[Sequence[Sequence[Point]]]) -> list[list[list[tuple[float, float]]]]:
        """``arcs`` of several path sets at once: result[group][object] -> intervals."""
        objs = self.objs
        arrs: list[np.ndarray] = []
        labels: list[int] = []
        for g, paths in enumerate(groups):
            got = _prepare_paths(paths)
            arrs.extend(got)
            labels.extend([g] * len(got))
        A, B, lab = _segments(arrs, labels)
        result: list[list[list[tuple[float, float]]]] = [[[] for _ in objs] for _ in groups]
        if not objs or not len(A):
            return result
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
            if len(groups) == 1:
                result[0][i] = _merge(iv, obj.perimeter, 2.0 * self.tol)
                continue
            for g in np.unique(ivlab).tolist():
                result[g][i] = _merge(iv[ivlab == g], obj.perimeter, 2.0 * self.tol)
        return result


def _arcs(
    objs: list[_Obj],
    sensor: Sensor,
    paths: Sequence[Sequence[Point]],
    spacing: float | None,
    tolerance: float,
) -> list[list[tuple[float, float]]]:
    """Merged inspected arc-length intervals of each object."""
    return _Scene(objs, sensor, spacing, tolerance).arcs(paths)


def _covered_length(intervals: list[tuple[float, float]], L: float) -> float:
    if len(intervals) == 1 and intervals[0] == (0.0, L):
        return L
    return min(L, float(sum(b - a for a, b in intervals)))


def _complement(intervals: list[tuple[float, float]], L: float) -> list[tuple[float, float]]:
    out = []
    prev = 0.0
    for a, b in intervals:
        if a > prev:
            out.append((prev, a))
        prev = max(prev, b)
    if prev < L:
        out.append((prev, L))
    return out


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
    objs = _prepare_objects(objects)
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
    scene = _Scene(_prepare_objects(objects), sensor, spacing, tolerance)
    out: list[dict[str, list[tuple[float, float]]]] = []
    for arcs in scene.arcs_of_groups(path_sets):
        out.append({o.id: a for o, a in zip(scene.objs, arcs)})
    return out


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
    objs = _prepare_objects(objects)
    arcs = _arcs(objs, sensor, paths, spacing, tolerance)
    per_object: dict[str, float] = {}
    uncovered: dict[str, list[Segment]] = {}
    total = 0.0
    done = 0.0
    for obj, iv in zip(objs, arcs):
        L = obj.perimeter
        got = _covered_length(iv, L)
        total += L
        done += got
        per_object[obj.id] = 100.0 if got >= L else 100.0 * got / L
        if got < L:
            pieces: list[Segment] = []
            for a, b in _complement(iv, L):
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
        intrusions=_intrusions(objs, _prepare_paths(paths)),
    )


def inspected_at(
    objects: Sequence[SiteObject],
    sensor: Sensor,
    paths: Sequence[Sequence[Point]],
    points: Mapping[str, Sequence[Point]],
    *,
    spacing: float | None = None,
    tolerance: float = DEFAULT_TOLERANCE,
) -> dict[str, np.ndarray]:
    """Whether each given boundary point is inspected.

    ``points`` maps an object id to points on (or near: they are projected onto)
    that object's boundary.  Returns, per id in ``points``, a boolean array.

    Raises
    ------
    PlannerError
        An id in ``points`` that is not an object, or as :func:`inspected_intervals`.
    """
    objs = _prepare_objects(objects)
    index = {o.id: i for i, o in enumerate(objs)}
    for oid in points:
        if oid not in index:
            raise PlannerError(f"inspected_at: no object with id {oid!r}")
    arcs = _arcs(objs, sensor, paths, spacing, tolerance)
    out: dict[str, np.ndarray] = {}
    for oid, pts in points.items():
        obj = objs[index[oid]]
        X = np.asarray(pts, dtype=float).reshape(-1, 2)
        out[oid] = _in_intervals(obj, X, arcs[index[oid]])
    return out


def _in_intervals(obj: _Obj, X: np.ndarray, iv: list[tuple[float, float]]) -> np.ndarray:
    if not len(X):
        return np.zeros(0, dtype=bool)
    _, s, _ = obj.project(X)
    # the boundary point nearest an outside point; for points inside take the
    # nearest boundary point too (project() returns it via the same edges)
    eps = 1e-9 * obj.perimeter
    hit = np.zeros(len(X), dtype=bool)
    L = obj.perimeter
    for a, b in iv:
        hit |= (s >= a - eps) & (s <= b + eps)
        if a <= eps:
            hit |= s >= L - eps
        if b >= L - eps:
            hit |= s <= eps
    return hit


def _samples(obj: _Obj, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Midpoints of boundary pieces of length <= spacing, with their arc positions."""
    n = np.maximum(1, np.ceil(obj.L / spacing).astype(int))
    edge = np.repeat(np.arange(len(obj.L)), n)
    first = np.concatenate([[0], np.cumsum(n)[:-1]])
    k = np.arange(len(edge)) - np.repeat(first, n)
    t = (k + 0.5) / n[edge]
    X = obj.V[edge] + t[:, None] * obj.E[edge]
    s = obj.cum[edge] + t * obj.L[edge]
    return X, s


def _sample_spacing(obj: _Obj, r_min: float, spacing: float | None) -> float:
    if spacing is None:
        return min(r_min / 4.0, obj.perimeter / 400.0)
    return spacing


def boundary_samples(
    objects: Sequence[SiteObject], sensor: Sensor, *, spacing: float | None = None
) -> list[np.ndarray]:
    """The boundary sample points used by :func:`covered_mask`, per object in order (n x 2 arrays).

    Midpoints of pieces of each polygon edge no longer than ``spacing``
    (default ``min(r_min / 4, perimeter / 400)``): they depend only on the
    objects and the sensor, so masks of different paths compare sample by sample.
    """
    r_min, _ = _check_sensor(sensor)
    objs = _prepare_objects(objects)
    if spacing is not None:
        _check_options(r_min, spacing, DEFAULT_TOLERANCE)
    return [_samples(o, _sample_spacing(o, r_min, spacing))[0] for o in objs]


def covered_mask(
    objects: Sequence[SiteObject],
    sensor: Sensor,
    paths: Sequence[Sequence[Point]],
    *,
    spacing: float | None = None,
    tolerance: float = DEFAULT_TOLERANCE,
) -> list[np.ndarray]:
    """Per object (in order), whether each of its :func:`boundary_samples` is inspected by ``paths``.

    ``spacing`` here is the boundary sample spacing (see :func:`boundary_samples`).
    Plan revision (Section V, new objects) uses it: a required edge is already
    done when every sample it inspects is inspected by the executed paths.
    """
    r_min, _ = _check_sensor(sensor)
    objs = _prepare_objects(objects)
    if spacing is not None:
        _check_options(r_min, spacing, tolerance)
    arcs = _arcs(objs, sensor, paths, None, tolerance)
    out = []
    for obj, iv in zip(objs, arcs):
        X, s = _samples(obj, _sample_spacing(obj, r_min, spacing))
        hit = np.zeros(len(s), dtype=bool)
        for a, b in iv:
            hit |= (s >= a) & (s <= b)
        out.append(hit)
    return out


inspected_mask = covered_mask
"""Alias of :func:`covered_mask`."""


def interval_shortfall(
    mine: Sequence[tuple[float, float]], have: Sequence[tuple[float, float]], perimeter: float, gap: float
) -> tuple[float, float]:
    """Arc intervals of one boundary: the length of ``mine``, and the part of it
    outside ``have`` (only pieces longer than ``gap`` count).

    Intervals are arc-length ``(start, end)`` pairs in ``[0, perimeter]``, as
    :func:`inspected_intervals` returns them.
    """
    need = float(sum(b - a for a, b in mine))
    missing = 0.0
    if need > 0.0:
        holes = _complement(sorted(have), perimeter)
        for a, b in mine:
            for c, d in holes:
                lo, hi = max(a, c), min(b, d)
                if hi - lo > gap:
                    missing += hi - lo
    return need, missing


def _missing(objs: list[_Obj], mine, have, gap: float) -> tuple[float, float]:
    """Length inspected by ``mine``, and the part of it not inspected by ``have`` (pieces > gap)."""
    need = 0.0
    missing = 0.0
    for obj, m, h in zip(objs, mine, have):
        n, x = interval_shortfall(m, h, obj.perimeter, gap)
        need += n
        missing += x
    return need, missing


def covered_fraction(
    objects: Sequence[SiteObject],
    sensor: Sensor,
    paths: Sequence[Sequence[Point]],
    target: Sequence[Sequence[Point]],
    *,
    spacing: float | None = None,
    tolerance: float = DEFAULT_TOLERANCE,
) -> float:
    """Percentage of the boundary inspected by ``target`` that ``paths`` also inspect.

    Uninspected pieces no longer than ``2 * tolerance * r_min`` are ignored (the
    two path sets may end their stretches a hair apart).  100.0 when ``target``
    inspects nothing.
    """
    scene = _Scene(_prepare_objects(objects), sensor, spacing, tolerance)
    need, missing = _missing(scene.objs, scene.arcs(target), scene.arcs(paths), 2.0 * scene.tol)
    if need <= 0.0:
        return 100.0
    return max(0.0, 100.0 * (1.0 - missing / need))


def already_inspected(
    objects: Sequence[SiteObject],
    sensor: Sensor,
    paths: Sequence[Sequence[Point]],
    targets: Sequence[Sequence[Point]],
    *,
    spacing: float | None = None,
    tolerance: float = DEFAULT_TOLERANCE,
) -> list[bool]:
    """For each target polyline, whether ``paths`` already inspect all it would inspect.

    Plan revision with new objects (Section V, beyond the paper): a required
    edge of the rebuilt graph counts as done when the executed paths already
    inspect its boundary stretch.  Pass every edge's waypoints as ``targets`` in
    one call: the objects and the executed paths are prepared once.  A target
    that inspects nothing counts as done.  Uninspected pieces no longer than
    ``2 * tolerance * r_min`` are ignored, as in :func:`covered_fraction`.
    """
    scene = _Scene(_prepare_objects(objects), sensor, spacing, tolerance)
    have = scene.arcs(paths)
    gap = 2.0 * scene.tol
    mine = scene.arcs_of_groups([[t] for t in targets])
    return [_missing(scene.objs, m, have, gap)[1] <= 0.0 for m in mine]


# ---------------------------------------------------------------------------
# Intrusions
# ---------------------------------------------------------------------------


def _intrusions(objs: list[_Obj], paths: list[np.ndarray]) -> list[Intrusion]:
    if not objs:
        return []
    starts, ends, owner = [], [], []  # segment ends and (path index, segment index)
    for k, arr in enumerate(paths):
        if len(arr) == 1:
            starts.append(arr)
            ends.append(arr)
            owner.append(np.array([[k, 0]]))
        elif len(arr) >= 2:
            starts.append(arr[:-1])
            ends.append(arr[1:])
            owner.append(np.column_stack([np.full(len(arr) - 1, k), np.arange(len(arr) - 1)]))
    if not starts:
        return []
    A, B = np.concatenate(starts), np.concatenate(ends)
    own = np.concatenate(owner).tolist()
    point = np.all(A == B, axis=1)
    geoms = np.empty(len(A), dtype=object)
    geoms[point] = shapely.points(A[point])
    geoms[~point] = shapely.linestrings(np.stack([A[~point], B[~point]], axis=1))
    owner = own
    tree = shapely.STRtree(np.asarray([o.shrunk for o in objs], dtype=object))
    gi, oi = tree.query(geoms, predicate="intersects")
    hits = sorted((owner[g][0], o, owner[g][1], g) for g, o in zip(gi.tolist(), oi.tolist()))
    runs = []
    prev = None
    for k, o, j, g in hits:
        if prev is not None and prev[0] == k and prev[1] == o and prev[2] == j - 1:
            prev = (k, o, j)
            continue
        prev = (k, o, j)
        runs.append((k, j, objs[o].id, o, g))
    runs.sort()  # along each path, then by object id
    out: list[Intrusion] = []
    for k, j, _, o, g in runs:
        start = paths[k][j]
        inter = shapely.intersection(geoms[g], objs[o].shrunk)
        coords = shapely.get_coordinates(inter)
        if len(coords):
            pt = coords[np.argmin(np.hypot(*(coords - start).T))]
        else:
            pt = start
        out.append(Intrusion(path_index=k, object_id=objs[o].id, point=(float(pt[0]), float(pt[1]))))
    return out


def path_intrusions(objects: Sequence[SiteObject], paths: Sequence[Sequence[Point]]) -> list[Intrusion]:
    """Path pieces that enter an object's interior.

    One :class:`Intrusion` per run of consecutive segments of one path meeting
    one object, at the point where the run enters it.  Objects are shrunk by
    1e-6 of their size first, so a path that touches or grazes an object is no
    intrusion.  Single-waypoint paths are points.  Sorted by path index, then
    object id.

    Raises
    ------
    PlannerError
        Duplicate ids, bad shapes or non-finite waypoints.
    """
    return _intrusions(_prepare_objects(objects), _prepare_paths(paths))
