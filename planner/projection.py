"""Projection onto convex objects: the geometric core of the sensor model (Section II).

Williams & Burdick (ICRA 2006), Section II: a boundary point ``p`` with outward
normal ``n`` is seen from ``q`` when ``q`` lies on the normal ray at ``p`` (at a
corner, in its normal cone).  For a convex polygon ``P`` and ``q`` outside it
that is the same as "``p`` is the point of ``P`` nearest to ``q``", so the
coverage check (:mod:`planner.coverage`) and the intrusion test
(:mod:`planner.intrusions`) work on objects prepared here once: CCW vertices,
edges, normals, arc lengths, and a copy shrunk by ``SHRINK`` of the object's
size for sight and intrusion tests.
"""

from __future__ import annotations

import math
from typing import Sequence

import msgspec
import numpy as np
import shapely

from planner.errors import PlannerError
from planner.schema import SiteObject
from planner.shapes import shape_of

__all__ = ["SHRINK", "ConvexBoundary", "prepare_object", "prepare_objects", "prepare_paths", "clear_prepared"]

SHRINK = 1e-6
"""Objects are shrunk by this fraction of their size for intrusion and sight tests."""

Point = tuple[float, float]


class ConvexBoundary:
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
        shrunk = poly.buffer(-SHRINK * size, join_style="mitre")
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


_PREPARED: dict[bytes, ConvexBoundary] = {}
"""Memo of prepared objects keyed by their encoding.  A prepared object is
immutable (read-only arrays, shapely geometries), so sharing one between calls
is invisible to callers; revision and the simulator check the same objects
thousands of times."""

_PREPARED_MAX = 4096


def prepare_object(obj: SiteObject) -> ConvexBoundary:
    """The prepared (immutable, shared) form of ``obj``."""
    key = msgspec.json.encode(obj)
    got = _PREPARED.get(key)
    if got is None:
        got = ConvexBoundary(obj)
        for name in ("V", "E", "L", "L2", "N", "c", "cum", "center"):
            getattr(got, name).setflags(write=False)
        if len(_PREPARED) >= _PREPARED_MAX:
            _PREPARED.clear()
        _PREPARED[key] = got
    return got


def prepare_objects(objects: Sequence[SiteObject]) -> list[ConvexBoundary]:
    """``prepare_object`` of each object, in order; ``PlannerError`` on a duplicate id."""
    seen: set[str] = set()
    out = []
    for obj in objects:
        if obj.id in seen:
            raise PlannerError(f"object id {obj.id!r} appears twice")
        seen.add(obj.id)
        out.append(prepare_object(obj))
    return out


def prepare_paths(paths: Sequence[Sequence[Point]]) -> list[np.ndarray]:
    """Each polyline as an n x 2 float array; ``PlannerError`` names a bad path and waypoint."""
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


def clear_prepared() -> None:
    """Forget every prepared object (benchmarks time cold calls)."""
    _PREPARED.clear()
