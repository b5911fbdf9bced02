"""Connectivity edges of Section III at site scale.

Williams & Burdick (ICRA 2006), Section III, joins every pair of graph
vertices by a straight connectivity edge and drops each one that meets an
object, so that shortest paths over E_R ∪ E_C give the obstacle-avoiding
travel distance between any two vertices.  Testing all V^2 / 2 segments costs
minutes at 1,000 objects (V ≈ 3,800, 7 million segments).  This module finds
the same free segments without testing each one.

Per source vertex the objects are projected onto an angular z-buffer of
bearing bins: a target whose bin is only reached by objects farther than it
is free; one beyond an object whose inner disk (or, for a near object, whose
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
targets to the exact test, more cost more per object; _CHUNK * _BINS <= 2^16
lets the candidate join sort 16-bit keys by radix)."""

_CHUNK = 32
"""Source vertices handled together (bounds the (chunk, V) work arrays)."""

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
    return arr, cen, inner, outer, verts


def _expand(row: np.ndarray, k0: np.ndarray, k1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Flat bins ``row * B + k mod B`` for every bin k0 <= k <= k1 of each interval, and the interval of each."""
    count = np.maximum(k1 - k0 + 1, 0)
    total = int(count.sum())
    which = np.repeat(np.arange(len(row)), count)
    k = k0[which] + (np.arange(total) - (np.cumsum(count) - count)[which])
    return row[which] * _BINS + k % _BINS, which


def _segment_point_distance(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Distance from point c_i to segment a_i b_i."""
    d = b - a
    dd = (d * d).sum(axis=1)
    dd[dd == 0.0] = 1.0
    t = np.clip(((c - a) * d).sum(axis=1) / dd, 0.0, 1.0)
    p = a + t[:, None] * d - c
    return np.hypot(p[:, 0], p[:, 1])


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
    arr, cen, inner, outer, verts = _object_bounds(objects, shapes)
    width = 2.0 * math.pi / _BINS
    free_u: list[np.ndarray] = []
    free_v: list[np.ndarray] = []
    # Targets the z-buffer leaves open, and the objects that may block each.
    open_u: list[np.ndarray] = []
    open_v: list[np.ndarray] = []
    cand_pair: list[np.ndarray] = []  # index into the open pairs
    cand_obj: list[np.ndarray] = []
    n_open = 0
    for s0 in range(0, n - 1, _CHUNK):
        s1 = min(s0 + _CHUNK, n - 1)
        src = xy[s0:s1]
        s = len(src)
        dx = cen[None, :, 0] - src[:, None, 0]
        dy = cen[None, :, 1] - src[:, None, 1]
        d = np.hypot(dx, dy)
        phi = np.arctan2(dy, dx)
        far = d >= 2.0 * outer[None, :]
        fi, fj = np.nonzero(far)
        ni, nj = np.nonzero(~far)
        fd, fphi = d[fi, fj], phi[fi, fj]
        bo = np.arcsin(outer[fj] / fd)
        bi = np.arcsin(np.minimum(inner[fj] / fd, 1.0))
        # Near objects: exact bearing extent from the polygon's vertices.
        rel = verts[nj] - src[ni][:, None, :]
        nphi = phi[ni, nj]
        ang = np.arctan2(rel[..., 1], rel[..., 0]) - nphi[:, None]
        ang = (ang + math.pi) % (2.0 * math.pi) - math.pi
        nlo, nhi = nphi + ang.min(axis=1), nphi + ang.max(axis=1)
        nmax = np.hypot(rel[..., 0], rel[..., 1]).max(axis=1) * (1.0 + _REL)
        nmin = shapely.distance(shapely.points(src[ni]), arr[nj]) if len(ni) else np.zeros(0)
        row = np.concatenate([fi, ni])
        obj = np.concatenate([fj, nj])
        # maybe[b]: nothing in bin b is nearer than this; block[b]: past this, bin b is blocked.
        lo_t = (np.concatenate([fphi - bo, nlo]) + math.pi) / width
        hi_t = (np.concatenate([fphi + bo, nhi]) + math.pi) / width
        near_val = np.concatenate([fd - outer[fj], nmin * (1.0 - _REL)])
        m_flat, m_which = _expand(row, np.floor(lo_t - _PAD).astype(np.int64), np.floor(hi_t + _PAD).astype(np.int64))
        maybe = np.full(s * _BINS, np.inf)
        np.minimum.at(maybe, m_flat, near_val[m_which])
        blo_t = np.concatenate([(fphi - bi + math.pi) / width, lo_t[len(fi):]])
        bhi_t = np.concatenate([(fphi + bi + math.pi) / width, hi_t[len(fi):]])
        b_flat, b_which = _expand(row, np.ceil(blo_t + _PAD).astype(np.int64),
                                  np.floor(bhi_t - _PAD).astype(np.int64) - 1)
        block = np.full(s * _BINS, np.inf)
        np.minimum.at(block, b_flat, np.concatenate([fd, nmax])[b_which])
        # Targets: the vertices after the first source (pairs i < j only).
        tgt = xy[s0 + 1:]
        tx = tgt[None, :, 0] - src[:, None, 0]
        ty = tgt[None, :, 1] - src[:, None, 1]
        r = np.hypot(tx, ty)
        k = np.floor((np.arctan2(ty, tx) + math.pi) / width).astype(np.int64) % _BINS
        flat = np.arange(s)[:, None] * _BINS + k
        upper = np.arange(s0 + 1, n)[None, :] > np.arange(s0, s1)[:, None]
        free = (r < maybe[flat] * (1.0 - _REL)) & upper
        unsure = ~free & upper & ~(r > block[flat] * (1.0 + _REL))
        a, b = np.nonzero(free)
        free_u.append(a + s0)
        free_v.append(b + s0 + 1)
        ui, vj = np.nonzero(unsure)
        if not len(ui):
            continue
        # Candidate blockers of an open target: the objects whose bearing
        # interval covers its bin and that can be nearer than the target.
        order = np.argsort(m_flat.astype(np.uint16) if s * _BINS <= 1 << 16 else m_flat, kind="stable")
        sf = m_flat[order]
        fk = flat[ui, vj]
        lo = np.searchsorted(sf, fk, "left")
        cnt = np.searchsorted(sf, fk, "right") - lo
        pair = np.repeat(np.arange(len(ui)), cnt)
        entry = order[np.repeat(lo, cnt) + (np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt))]
        j = obj[m_which[entry]]
        keep = near_val[m_which[entry]] <= r[ui, vj][pair] * (1.0 + _REL)
        pair, j = pair[keep], j[keep]
        # Disk tests decide most candidates here; only the rest waits for the
        # exact per-object test (kept across chunks so each object runs once).
        a, b = src[ui[pair]], xy[vj[pair] + s0 + 1]
        gap = _segment_point_distance(a, b, cen[j])
        blocked = np.zeros(len(ui), dtype=bool)
        blocked[pair[gap < inner[j]]] = True
        exact = (gap >= inner[j]) & (gap <= outer[j]) & ~blocked[pair]
        waiting = np.zeros(len(ui), dtype=bool)
        waiting[pair[exact]] = True
        done = ~blocked & ~waiting
        free_u.append(ui[done] + s0)
        free_v.append(vj[done] + s0 + 1)
        wait = np.flatnonzero(waiting)
        slot = np.full(len(ui), -1)
        slot[wait] = np.arange(len(wait)) + n_open
        open_u.append(ui[wait] + s0)
        open_v.append(vj[wait] + s0 + 1)
        cand_pair.append(slot[pair[exact]])
        cand_obj.append(j[exact])
        n_open += len(wait)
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
