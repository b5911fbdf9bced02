"""Compiled (numba) kernels of site-scale networks: the connectivity z-buffer of
``planner.visibility.free_pairs``, the greedy spanners of ``planner.spanner`` and the
all-pairs Dijkstra of ``planner.network``.

Kept apart so that numba is imported, and these compiled (then cached), only when a site
needs them: ``planner.visibility``, ``planner.spanner`` and ``planner.network`` are imported
by every graph build.

The greedy path spanner keeps an edge ``(a, b)``, cheapest first, unless the edges kept so far hold a
path from ``a`` to ``b`` within ``stretch * cost(a, b)``.  Whether such a path exists
(:func:`reaches`) is exact, and it can only become true as edges are added.  So the
edges can be taken in batches: every edge of a batch is first checked against the
edges kept before the batch, on every core at once (:func:`check`); an edge dominated
then is dominated for the sequential greedy too, and only the others are checked
again, in order, against what the batch has kept so far (:func:`commit`).  The kept
set is the sequential greedy's, edge for edge, whatever the batch size.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import TypeVar

import numpy as np
from numba import njit

T = TypeVar("T")
R = TypeVar("R")

__all__ = ["on_every_core", "zbuffer_scan", "dijkstra_rows", "two_hop", "setup", "check", "commit", "scratch"]


def on_every_core(call: Callable[[T], R], blocks: Sequence[T]) -> list[R]:
    """``[call(b) for b in blocks]``, on a thread per core: the kernels release the GIL (nogil)."""
    workers = min(os.cpu_count() or 1, len(blocks))
    if workers <= 1:
        return [call(b) for b in blocks]
    with ThreadPoolExecutor(workers) as pool:
        return list(pool.map(call, blocks))


@njit(cache=True, nogil=True)
def _room(a, b, used, need):  # pragma: no cover - compiled
    """``a`` and ``b`` (int64, their first ``used`` entries kept) with room for ``need`` entries."""
    if need <= len(a):
        return a, b
    size = max(2 * len(a), need)
    a2 = np.empty(size, dtype=np.int64)
    b2 = np.empty(size, dtype=np.int64)
    a2[:used] = a[:used]
    b2[:used] = b[:used]
    return a2, b2


@njit(cache=True, nogil=True)
def zbuffer_scan(xy, s0, s1, cen, inner, outer, verts, bins, pad, rel):  # pragma: no cover - compiled
    """The z-buffer of ``planner.visibility.free_pairs`` for sources ``s0 <= i < s1``, one source at a time.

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
        fu, fv = _room(fu, fv, nf, nf + n - i)  # room for every target of this source
        ou, ov = _room(ou, ov, no, no + n - i)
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
            cp, co = _room(cp, co, nc, nc + ne)
            for q in range(ne):
                cp[nc + q] = no
                co[nc + q] = exact[q]
            nc += ne
            no += 1
    return fu[:nf], fv[:nf], ou[:no], ov[:no], cp[:nc], co[:nc]


@njit(cache=True, nogil=True)
def _add(e, u, v, c, start, fill, nbr, nbc):  # pragma: no cover - compiled
    a = u[e]
    b = v[e]
    nbr[start[a] + fill[a]] = b
    nbc[start[a] + fill[a]] = c[e]
    fill[a] += 1
    nbr[start[b] + fill[b]] = a
    nbc[start[b] + fill[b]] = c[e]
    fill[b] += 1


@njit(cache=True, nogil=True)
def setup(u, v, c, n, forced):  # pragma: no cover - compiled
    """Adjacency with room for every edge, the forced edges in it: ``(start, fill, nbr, nbc, keep)``."""
    deg = np.zeros(n, dtype=np.int64)
    for e in range(len(u)):
        deg[u[e]] += 1
        deg[v[e]] += 1
    start = np.zeros(n + 1, dtype=np.int64)
    for i in range(n):
        start[i + 1] = start[i] + deg[i]
    fill = np.zeros(n, dtype=np.int64)
    nbr = np.empty(start[n], dtype=np.int64)
    nbc = np.empty(start[n])
    keep = np.zeros(len(u), dtype=np.bool_)
    for e in range(len(u)):
        if forced[e] and u[e] != v[e]:
            keep[e] = True
            _add(e, u, v, c, start, fill, nbr, nbc)
    return start, fill, nbr, nbc, keep


def scratch(n: int, edges: int):
    """One search's work arrays (one set per thread): ``(g, touched, hk, hv, mark, done_g)``."""
    return (np.full(n, np.inf), np.empty(n, dtype=np.int64), np.empty(edges + 1), np.empty(edges + 1, dtype=np.int64),
            np.full(n, np.inf), np.full(n, np.inf))


@njit(cache=True, nogil=True)
def _two_edges(a, b, bound, start, fill, nbr, nbc, mark):  # pragma: no cover - compiled
    """Whether one kept edge, or two through a common neighbour, join ``a`` to ``b`` within
    ``bound``: the end with fewer kept edges is marked (its cheapest edge to each neighbour),
    the other scanned.  Leaves ``mark`` as it found it (all inf)."""
    if fill[a] > fill[b]:
        a, b = b, a
    for k in range(start[a], start[a] + fill[a]):
        if nbc[k] < mark[nbr[k]]:
            mark[nbr[k]] = nbc[k]
    two = mark[b] <= bound
    if not two:
        for k in range(start[b], start[b] + fill[b]):
            if mark[nbr[k]] + nbc[k] <= bound:
                two = True
                break
    for k in range(start[a], start[a] + fill[a]):
        mark[nbr[k]] = np.inf
    return two


@njit(cache=True, nogil=True)
def reaches(a, b, bound, start, fill, nbr, nbc, x, y, g, touched, hk, hv, mark, done_g):  # pragma: no cover - compiled
    """Whether the kept edges join ``a`` to ``b`` within ``bound``: two kept edges (or one,
    :func:`_two_edges`) first, cheap and it settles many, then a best-first search from ``a`` (the vertex
    nearest to ``b`` first), pruned where the cost so far plus the straight distance to
    ``b`` passes the bound.  Nodes are expanded again when reached more cheaply, so the
    search finds a path whenever one exists (edge costs are at least the straight
    distance); any path found is real.  Leaves the work arrays as it found them."""
    if _two_edges(a, b, bound, start, fill, nbr, nbc, mark):
        return True
    bx = x[b]
    by = y[b]
    nt = 0
    g[a] = 0.0
    touched[nt] = a
    nt += 1
    hn = 1
    hk[0] = 0.0
    hv[0] = a
    found = False
    while hn > 0:
        p = hv[0]
        hn -= 1
        if hn > 0:  # sift down the last item from the root
            kk = hk[hn]
            vv = hv[hn]
            i = 0
            while True:
                l = 2 * i + 1
                if l >= hn:
                    break
                r = l + 1
                m = l
                if r < hn and hk[r] < hk[l]:
                    m = r
                if hk[m] < kk:
                    hk[i] = hk[m]
                    hv[i] = hv[m]
                    i = m
                else:
                    break
            hk[i] = kk
            hv[i] = vv
        if p == b:
            found = True
            break
        gp = g[p]
        if done_g[p] <= gp:
            continue  # already expanded at this cost
        done_g[p] = gp
        for k in range(start[p], start[p] + fill[p]):
            q = nbr[k]
            nd = gp + nbc[k]
            if nd < g[q]:
                rem = bound - nd
                if rem < 0.0:
                    continue
                dx = x[q] - bx
                dy = y[q] - by
                h2 = dx * dx + dy * dy
                if h2 > rem * rem:
                    continue
                fq = np.sqrt(h2)
                if g[q] == np.inf:
                    touched[nt] = q
                    nt += 1
                g[q] = nd
                i = hn
                hn += 1
                while i > 0:
                    par = (i - 1) // 2
                    if hk[par] > fq:
                        hk[i] = hk[par]
                        hv[i] = hv[par]
                        i = par
                    else:
                        break
                hk[i] = fq
                hv[i] = q
    for t in range(nt):
        g[touched[t]] = np.inf
        done_g[touched[t]] = np.inf
    return found


@njit(cache=True, nogil=True)
def check(order, lo, hi, u, v, c, stretch, forced, x, y, start, fill, nbr, nbc, dominated,
          g, touched, hk, hv, mark, done_g):  # pragma: no cover - compiled
    """``dominated[k - lo]`` for ``order[lo:hi]``: joined within the stretch by the edges kept
    so far (read only: several threads check parts of one batch at once)."""
    for k in range(lo, hi):
        e = order[k]
        a = u[e]
        b = v[e]
        if a == b or forced[e]:
            continue
        dominated[k - lo] = reaches(a, b, stretch * c[e], start, fill, nbr, nbc, x, y, g, touched, hk, hv, mark, done_g)


@njit(cache=True, nogil=True)
def commit(order, lo, hi, u, v, c, stretch, forced, x, y, start, fill, nbr, nbc, keep, dominated,
           g, touched, hk, hv, mark, done_g):  # pragma: no cover - compiled
    """The sequential greedy over ``order[lo:hi]``, skipping the edges ``check`` found dominated."""
    for k in range(lo, hi):
        e = order[k]
        a = u[e]
        b = v[e]
        if a == b or forced[e] or dominated[k - lo]:
            continue
        if reaches(a, b, stretch * c[e], start, fill, nbr, nbc, x, y, g, touched, hk, hv, mark, done_g):
            continue
        keep[e] = True
        _add(e, u, v, c, start, fill, nbr, nbc)


@njit(cache=True, nogil=True)
def two_hop(order, u, v, c, n, stretch):  # pragma: no cover - compiled
    """The two-hop greedy spanner of ``planner.spanner.spanner_edges``: cheapest first, an edge
    is dropped when two kept edges (or one) join its ends within ``stretch`` times its cost."""
    start, fill, nbr, nbc, keep = setup(u, v, c, n, np.zeros(len(u), dtype=np.bool_))
    mark = np.full(n, np.inf)
    for e in order:
        a = u[e]
        b = v[e]
        if a == b:
            continue
        if _two_edges(a, b, stretch * c[e], start, fill, nbr, nbc, mark):
            continue
        keep[e] = True
        _add(e, u, v, c, start, fill, nbr, nbc)
    return keep


@njit(cache=True, nogil=True)
def dijkstra_rows(indptr, indices, data, s0, s1, dist, pred):  # pragma: no cover - compiled
    """Rows s0..s1-1 of the distance and predecessor tables: Dijkstra on a binary heap with
    decrease-key (each vertex at most once in the heap, ``pos`` its slot).  Measured on the
    1,000-object field (7,101 vertices, 2 cores): 5.3-5.6 s against 9.1-9.5 s with the lazy-deletion
    heap it replaced (a push per improvement); the same distances."""
    n = len(indptr) - 1
    hk = np.empty(n)  # heap keys
    hv = np.empty(n, dtype=np.int32)  # heap vertices
    pos = np.full(n, -1, dtype=np.int64)  # heap slot of each vertex; -1: not reached, -2: settled
    for s in range(s0, s1):
        row = dist[s]
        prow = pred[s]
        for i in range(n):
            row[i] = np.inf
            prow[i] = -9999
            pos[i] = -1
        row[s] = 0.0
        hk[0] = 0.0
        hv[0] = s
        pos[s] = 0
        hn = 1
        while hn > 0:
            f = hk[0]
            p = hv[0]
            pos[p] = -2
            hn -= 1
            if hn > 0:
                kk = hk[hn]
                vv = hv[hn]
                i = 0
                while True:
                    l = 2 * i + 1
                    if l >= hn:
                        break
                    mm = l
                    if l + 1 < hn and hk[l + 1] < hk[l]:
                        mm = l + 1
                    if hk[mm] < kk:
                        hk[i] = hk[mm]
                        hv[i] = hv[mm]
                        pos[hv[i]] = i
                        i = mm
                    else:
                        break
                hk[i] = kk
                hv[i] = vv
                pos[vv] = i
            for k in range(indptr[p], indptr[p + 1]):
                q = indices[k]
                nd = f + data[k]
                if nd < row[q]:
                    row[q] = nd
                    prow[q] = p
                    i = pos[q]
                    if i == -1:
                        i = hn
                        hn += 1
                    while i > 0:
                        par = (i - 1) >> 1
                        if hk[par] > nd:
                            hk[i] = hk[par]
                            hv[i] = hv[par]
                            pos[hv[i]] = i
                            i = par
                        else:
                            break
                    hk[i] = nd
                    hv[i] = q
                    pos[q] = i
