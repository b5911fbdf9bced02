"""Connectivity edges of Section III at site scale.

Williams & Burdick (ICRA 2006), Section III, joins every pair of graph
vertices by a straight connectivity edge and drops each one that meets an
object, so that shortest paths over E_R ∪ E_C give the obstacle-avoiding
travel distance between any two vertices.  Testing all V^2 / 2 segments costs
minutes at 1,000 objects (V ≈ 3,800, 7 million segments).  This module finds
the same free segments without testing each one.

Per source vertex the objects are projected onto an angular z-buffer of
bearing bins (compiled with numba, one source at a time, blocks of sources
on every core: 16 s instead of 79 s for the vectorised numpy version on the
3,000-object field's 21,793 vertices and 7.1 million free pairs, 2026-12-24):
a target whose bin is only reached by objects farther than it is free; one beyond an object whose inner disk (or, for a near object, whose
polygon) covers its whole bin is blocked; only the rest (about one pair in
ten) is tested exactly, against just the objects whose bearing interval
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
import os
from concurrent.futures import ThreadPoolExecutor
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


def _scan(xy, s0, s1, cen, inner, outer, verts, bins, pad, rel):  # pragma: no cover - compiled by numba
    """The z-buffer of :func:`free_pairs` for sources ``s0 <= i < s1``, one source at a time.

    Returns the free pairs ``(fu, fv)``, the open pairs ``(ou, ov)`` left to the exact test,
    and their candidate blockers ``(cp, co)`` (index into the open pairs, object)."""
    n = xy.shape[0]
    n_obj = cen.shape[0]
    m = verts.shape[1]
    two_pi = 2.0 * math.pi
    width = two_pi / bins
    fu = np.empty(1024, dtype=np.int64)
    fv = np.empty(1024, dtype=np.int64)
    ou = np.empty(256, dtype=np.int64)
    ov = np.empty(256, dtype=np.int64)
    cp = np.empty(256, dtype=np.int64)
    co = np.empty(256, dtype=np.int64)
    nf = 0
    no = 0
    nc = 0
    maybe = np.empty(bins)
    block = np.empty(bins)
    start = np.empty(bins + 1, dtype=np.int64)
    fill = np.empty(bins, dtype=np.int64)
    k0 = np.empty(n_obj, dtype=np.int64)
    k1 = np.empty(n_obj, dtype=np.int64)
    near = np.empty(n_obj)
    members = np.empty(16 * n_obj + bins, dtype=np.int64)
    exact = np.empty(n_obj, dtype=np.int64)
    for i in range(s0, s1):
        sx = xy[i, 0]
        sy = xy[i, 1]
        maybe[:] = np.inf
        block[:] = np.inf
        start[:] = 0
        for o in range(n_obj):
            dx = cen[o, 0] - sx
            dy = cen[o, 1] - sy
            d = math.hypot(dx, dy)
            phi = math.atan2(dy, dx)
            if d >= 2.0 * outer[o]:
                bo = math.asin(outer[o] / d)
                bi = math.asin(min(inner[o] / d, 1.0))
                lo = phi - bo
                hi = phi + bo
                nv = d - outer[o]
                bval = d
                blo = phi - bi
                bhi = phi + bi
            else:  # near: the exact bearing extent from the polygon's vertices
                amin = np.inf
                amax = -np.inf
                dmax = 0.0
                dmin = np.inf
                for q in range(m):
                    rx = verts[o, q, 0] - sx
                    ry = verts[o, q, 1] - sy
                    a = math.atan2(ry, rx) - phi
                    a = (a + math.pi) % two_pi - math.pi
                    amin = min(amin, a)
                    amax = max(amax, a)
                    dmax = max(dmax, math.hypot(rx, ry))
                    # distance to the side from this vertex to the next (the padding repeats the first)
                    q2 = q + 1 if q + 1 < m else 0
                    ex = verts[o, q2, 0] - verts[o, q, 0]
                    ey = verts[o, q2, 1] - verts[o, q, 1]
                    ee = ex * ex + ey * ey
                    t = 0.0 if ee == 0.0 else min(max(-(rx * ex + ry * ey) / ee, 0.0), 1.0)
                    dmin = min(dmin, math.hypot(verts[o, q, 0] + t * ex - sx, verts[o, q, 1] + t * ey - sy))
                lo = phi + amin
                hi = phi + amax
                nv = dmin * (1.0 - rel)
                bval = dmax * (1.0 + rel)
                blo = lo
                bhi = hi
            a0 = int(math.floor((lo + math.pi) / width - pad))
            a1 = int(math.floor((hi + math.pi) / width + pad))
            k0[o] = a0
            k1[o] = a1
            near[o] = nv
            for k in range(a0, a1 + 1):
                b = k % bins
                if nv < maybe[b]:
                    maybe[b] = nv
                start[b + 1] += 1
            b0 = int(math.ceil((blo + math.pi) / width + pad))
            b1 = int(math.floor((bhi + math.pi) / width - pad)) - 1
            for k in range(b0, b1 + 1):
                b = k % bins
                if bval < block[b]:
                    block[b] = bval
        for b in range(bins):
            start[b + 1] += start[b]
        if start[bins] > len(members):
            members = np.empty(2 * start[bins], dtype=np.int64)
        if nf + n - i > len(fu):  # room for every target of this source
            grown = max(2 * len(fu), nf + n - i)
            fu2 = np.empty(grown, dtype=np.int64)
            fv2 = np.empty(grown, dtype=np.int64)
            fu2[:nf] = fu[:nf]
            fv2[:nf] = fv[:nf]
            fu = fu2
            fv = fv2
        if no + n - i > len(ou):
            grown = max(2 * len(ou), no + n - i)
            ou2 = np.empty(grown, dtype=np.int64)
            ov2 = np.empty(grown, dtype=np.int64)
            ou2[:no] = ou[:no]
            ov2[:no] = ov[:no]
            ou = ou2
            ov = ov2
        fill[:] = 0
        for o in range(n_obj):
            for k in range(k0[o], k1[o] + 1):
                b = k % bins
                members[start[b] + fill[b]] = o
                fill[b] += 1
        for j in range(i + 1, n):
            tx = xy[j, 0] - sx
            ty = xy[j, 1] - sy
            r = math.hypot(tx, ty)
            k = int(math.floor((math.atan2(ty, tx) + math.pi) / width)) % bins
            if r < maybe[k] * (1.0 - rel):
                fu[nf] = i
                fv[nf] = j
                nf += 1
                continue
            if r > block[k] * (1.0 + rel):
                continue
            blocked = False
            ne = 0
            tt = tx * tx + ty * ty
            for e in range(start[k], start[k + 1]):
                o = members[e]
                if near[o] > r * (1.0 + rel):
                    continue
                if tt == 0.0:
                    t = 0.0
                else:
                    t = min(max(((cen[o, 0] - sx) * tx + (cen[o, 1] - sy) * ty) / tt, 0.0), 1.0)
                gap = math.hypot(sx + t * tx - cen[o, 0], sy + t * ty - cen[o, 1])
                if gap < inner[o]:
                    blocked = True
                    break
                if gap <= outer[o]:
                    exact[ne] = o
                    ne += 1
            if blocked:
                continue
            if ne == 0:
                fu[nf] = i
                fv[nf] = j
                nf += 1
                continue
            ou[no] = i
            ov[no] = j
            if nc + ne > len(cp):
                grown = max(2 * len(cp), nc + ne)
                cp2 = np.empty(grown, dtype=np.int64)
                co2 = np.empty(grown, dtype=np.int64)
                cp2[:nc] = cp[:nc]
                co2[:nc] = co[:nc]
                cp = cp2
                co = co2
            for q in range(ne):
                cp[nc + q] = no
                co[nc + q] = exact[q]
            nc += ne
            no += 1
    return fu[:nf], fv[:nf], ou[:no], ov[:no], cp[:nc], co[:nc]


_compiled_scan = None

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
    global _compiled_scan
    if _compiled_scan is None:
        from numba import njit  # loaded only for sites large enough to need the z-buffer

        _compiled_scan = njit(cache=True, nogil=True)(_scan)
    xy = np.ascontiguousarray(xy)

    def scan(block: tuple[int, int]) -> tuple[np.ndarray, ...]:
        return _compiled_scan(xy, block[0], block[1], cen, inner, outer, verts, _BINS, _PAD, _REL)

    blocks = [(s, min(s + _SCAN_BLOCK, n - 1)) for s in range(0, n - 1, _SCAN_BLOCK)]
    workers = min(os.cpu_count() or 1, len(blocks))
    if workers <= 1:
        parts = [scan(b) for b in blocks]
    else:  # the compiled scan releases the GIL (nogil): threads run it in parallel
        with ThreadPoolExecutor(workers) as pool:
            parts = list(pool.map(scan, blocks))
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
