"""Connectivity edges of Section III at site scale.

Williams & Burdick (ICRA 2006), Section III, joins every pair of graph
vertices by a straight connectivity edge and drops each one that meets an
object, so that shortest paths over E_R ∪ E_C give the obstacle-avoiding
travel distance between any two vertices.  Testing all V^2 / 2 segments costs
minutes at 1,000 objects (V ≈ 3,800, 7 million segments).  This module finds
the same free segments without testing each one.

Per source vertex the objects are projected onto an angular z-buffer of
bearing bins (``planner.site_kernels.zbuffer_scan``, one source at a time, blocks of sources
on every core: 16 s instead of 79 s for the vectorised numpy version on the
3,000-object field's 21,793 vertices and 7.1 million free pairs, 2026-12-24):
a target whose bin is only reached by objects farther than it is free; one
beyond an object whose inner disk (or, for a near object, whose polygon)
covers its whole bin is blocked; only the rest (about one pair in ten) is
tested exactly, against just the objects whose bearing interval
covers its bin, with the exact test of
``planner.geometry.segments_cross_objects``.  The result is the same set of
pairs.

Why every free pair is kept (measured on a generated 1,000-object field,
3,811 vertices, 575,031 free pairs, median length 730 m): a subgraph whose
shortest paths stay within 1 % of these needs most of them.  Greedy by
length, a 1 % spanner keeps 158,084 (27 %), and seeding one with the
shortest edge of 16 bearing cones per vertex then adding the pairs it fails
keeps 389,047.  Long straight corridors between sparse objects cannot be
replaced by chains through vertices that sit on the objects' S_min curves.
So distances stay exact, and the all-pairs shortest paths grow with V times
the number of free pairs.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
import shapely
from shapely.geometry import Polygon

from planner.geometry import segment_hits
from planner.mission import SiteObject
from planner.shapes import CURVE_SEGMENTS

__all__ = ["free_pairs"]

_BINS = 1024
"""Bearing bins of the per-source z-buffer (measured: fewer bins leave more
targets to the exact test, more cost more per object)."""

_PAD = 1e-6
"""Bin slack against rounding, in bins (about 1.5e-9 rad)."""

_REL = 1e-9
"""Relative distance slack: within it a target is tested exactly."""


def _object_bounds(objects: Sequence[SiteObject], shapes: Sequence[Polygon]):
    """Per object: centre, a radius whose disk lies inside the true object,
    one whose disk contains its polygon, and the polygon's vertices (padded)."""
    arr = np.asarray(shapes, dtype=object)
    cen = shapely.get_coordinates(shapely.centroid(arr))
    curved = np.array([o.circle is not None or o.ellipse is not None for o in objects])
    # Circles and ellipses are circumscribed polygons: the true curve is the
    # polygon scaled by cos(pi / CURVE_SEGMENTS) about the centre.
    shrink = np.where(curved, math.cos(math.pi / CURVE_SEGMENTS), 1.0)
    inner = shapely.distance(shapely.points(cen), shapely.get_exterior_ring(arr)) * shrink * (1.0 - _REL)
    rings = [np.asarray(s.exterior.coords)[:-1] for s in shapes]
    m = max(len(r) for r in rings)
    verts = np.stack([np.vstack([r, np.repeat(r[:1], m - len(r), axis=0)]) for r in rings])
    outer = np.hypot(*(verts - cen[:, None, :]).transpose(2, 0, 1)).max(axis=1) * (1.0 + _REL)
    return cen, inner, outer, verts


_SCAN_BLOCK = 64
"""Source vertices per call of the compiled scan (the calls run on every core)."""


def free_pairs(
    xy: np.ndarray, objects: Sequence[SiteObject], shapes: Sequence[Polygon],
) -> tuple[np.ndarray, np.ndarray]:
    """All vertex pairs ``i < j`` whose straight segment meets no object (Section III).

    Parameters
    ----------
    xy : ``(V, 2)`` vertex positions, all in free space.
    objects, shapes : the mission's objects and their polygons (``planner.shapes``).

    Returns
    -------
    (iu, iv) : int arrays, ``iu < iv``, in row-major order: the same pairs as
    ``~segments_cross_objects`` over ``numpy.triu_indices(V, 1)``.
    """
    xy = np.asarray(xy, dtype=float)
    n = len(xy)
    if n < 2:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    if not len(objects):
        return np.triu_indices(n, 1)
    cen, inner, outer, verts = _object_bounds(objects, shapes)
    from planner.site_kernels import on_every_core, zbuffer_scan  # numba: compiled on the first site that needs it

    xy = np.ascontiguousarray(xy)

    def scan(block: tuple[int, int]) -> tuple[np.ndarray, ...]:
        return zbuffer_scan(xy, block[0], block[1], cen, inner, outer, verts, _BINS, _PAD, _REL)

    parts = on_every_core(scan, [(s, min(s + _SCAN_BLOCK, n - 1)) for s in range(0, n - 1, _SCAN_BLOCK)])
    free_u = [p[0] for p in parts]
    free_v = [p[1] for p in parts]
    open_u = [p[2] for p in parts]
    open_v = [p[3] for p in parts]
    base = np.cumsum([0] + [len(p[2]) for p in parts])
    cand_pair = [p[4] + base[i] for i, p in enumerate(parts)]
    cand_obj = [p[5] for p in parts]
    n_open = int(base[-1])
    fu, fv = np.concatenate(free_u), np.concatenate(free_v)
    if n_open:
        ou, ov = np.concatenate(open_u), np.concatenate(open_v)
        pair, j = np.concatenate(cand_pair), np.concatenate(cand_obj)
        blocked = np.zeros(n_open, dtype=bool)
        order = np.argsort(j, kind="stable")
        cuts = np.flatnonzero(np.diff(j[order])) + 1
        for group in np.split(order, cuts):
            jj = int(j[group[0]])
            g = pair[group]
            blocked[g[segment_hits(objects[jj], shapes[jj], xy[ou[g]], xy[ov[g]])]] = True
        fu = np.concatenate([fu, ou[~blocked]])
        fv = np.concatenate([fv, ov[~blocked]])
    order = np.lexsort((fv, fu))
    return fu[order], fv[order]
