"""Compiled kernels of the greedy path spanner (``planner.spanner.path_spanner_edges``).

Kept apart so that numba is imported only when a site-scale network needs a spanner
(``planner.spanner`` is imported by every graph build).

The greedy keeps an edge ``(a, b)``, cheapest first, unless the edges kept so far hold a
path from ``a`` to ``b`` within ``stretch * cost(a, b)``.  Whether such a path exists
(:func:`reaches`) is exact, and it can only become true as edges are added.  So the
edges can be taken in batches: every edge of a batch is first checked against the
edges kept before the batch, on every core at once (:func:`check`); an edge dominated
then is dominated for the sequential greedy too, and only the others are checked
again, in order, against what the batch has kept so far (:func:`commit`).  The kept
set is the sequential greedy's, edge for edge, whatever the batch size.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["setup", "check", "commit", "scratch"]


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
def reaches(a, b, bound, start, fill, nbr, nbc, x, y, g, touched, hk, hv, mark, done_g):  # pragma: no cover - compiled
    """Whether the kept edges join ``a`` to ``b`` within ``bound``: two kept edges (or one)
    first, cheap and it settles many, then a best-first search from ``a`` (the vertex
    nearest to ``b`` first), pruned where the cost so far plus the straight distance to
    ``b`` passes the bound.  Nodes are expanded again when reached more cheaply, so the
    search finds a path whenever one exists (edge costs are at least the straight
    distance); any path found is real.  Leaves the work arrays as it found them."""
    s0 = a
    s1 = b
    if fill[s0] > fill[s1]:
        s0, s1 = s1, s0
    for k in range(start[s0], start[s0] + fill[s0]):
        if nbc[k] < mark[nbr[k]]:
            mark[nbr[k]] = nbc[k]
    two = mark[s1] <= bound
    if not two:
        for k in range(start[s1], start[s1] + fill[s1]):
            if mark[nbr[k]] + nbc[k] <= bound:
                two = True
                break
    for k in range(start[s0], start[s0] + fill[s0]):
        mark[nbr[k]] = np.inf
    if two:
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
