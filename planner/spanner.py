"""A (1 + delta) spanner of the routing network, for all-pairs shortest paths at site scale.

Section III of Williams & Burdick (ICRA 2006) joins every pair of graph
vertices by a straight connectivity edge, so that shortest paths over
E_R ∪ E_C (Section IV) are the obstacle-avoiding travel distances.  At 1,000
objects that is 580,000 edges, and Dijkstra from every vertex scans them all
from each of the 3,800 sources.  Most long connectivity edges run past other
vertices that lie almost on the segment: dropping them changes the distances
very little, and this module bounds how little.

Greedy by cost, an edge ``(a, b)`` is dropped only when two edges already kept,
``(a, c)`` and ``(c, b)``, join its ends with ``cost(a, c) + cost(c, b) <=
stretch * cost(a, b)``.  Kept edges are never dropped later, so every dropped
edge has a two-edge replacement made of kept edges, and replacing each dropped
edge of any walk by its replacement gives a walk of kept edges at most
``stretch`` times as long.  Hence, for every vertex pair,

    d_G(x, y) <= d_spanner(x, y) <= stretch * d_G(x, y)

with no compounding (a replacement never uses a dropped edge).  The kept
network is a subgraph, so its shortest paths are real walks of the original
network and their lengths are the sums of real edge costs.

``path_spanner_edges`` is the classical greedy spanner: an edge is dropped
when *any* path of kept edges joins its ends within ``stretch * cost(a, b)``
(a bound holding for the same reason: the replacement is made of kept edges
only).  It needs vertex positions: each check is a best-first search from
``a`` (the vertex nearest to ``b`` first), pruned where the cost so far plus
the straight distance to ``b`` passes the bound, so it only looks inside a
thin ellipse with foci ``a`` and ``b`` (at 1.01 its minor axis is 0.14 of the
edge).  A dropped edge is always backed by a path found, never by the
estimate, so the bound does not depend on the estimate being a lower bound.
On the generated 1,000-object field (6,369 vertices, 1,346,514 free pairs) it
keeps 65,644 edges, against about 400,000 for the two-hop rule, and the
all-pairs Dijkstra over them takes a third of the time.
"""

from __future__ import annotations

import numpy as np

__all__ = ["spanner_edges", "path_spanner_edges", "SPANNER_STRETCH", "SPANNER_MIN_EDGES"]

SPANNER_STRETCH = 1.01
"""Distance bound on site-scale networks: d <= d_spanner <= 1.01 d (issue 10 allows 1 %)."""

SPANNER_MIN_EDGES = 200_000
"""From this many edges on, shortest paths run over the spanner.  Measured on the
generated fields (``benchmarks/planning.py --scale``): 300 objects have 93,000
edges (exact Dijkstra about 1 s), 1,000 objects 579,000 (exact about 60 s; the
spanner keeps 32 % of them and takes 0.4 s, Dijkstra over it about 13 s)."""


def _greedy(order, u, v, c, n, stretch):  # pragma: no cover - compiled by numba, tested through spanner_edges
    deg = np.zeros(n, dtype=np.int64)
    for e in order:
        deg[u[e]] += 1
        deg[v[e]] += 1
    start = np.zeros(n + 1, dtype=np.int64)
    for i in range(n):
        start[i + 1] = start[i] + deg[i]
    fill = np.zeros(n, dtype=np.int64)
    nbr = np.empty(start[n], dtype=np.int64)
    nbc = np.empty(start[n])
    mark = np.full(n, np.inf)
    keep = np.zeros(len(u), dtype=np.bool_)
    for e in order:
        a = u[e]
        b = v[e]
        if a == b:
            continue
        # the endpoint with fewer kept edges is marked, the other scanned
        if fill[a] > fill[b]:
            a, b = b, a
        for k in range(start[a], start[a] + fill[a]):
            mark[nbr[k]] = nbc[k]
        bound = stretch * c[e]
        covered = mark[b] <= bound  # a kept parallel edge
        for k in range(start[b], start[b] + fill[b]):
            if mark[nbr[k]] + nbc[k] <= bound:
                covered = True
                break
        for k in range(start[a], start[a] + fill[a]):
            mark[nbr[k]] = np.inf
        if covered:
            continue
        keep[e] = True
        nbr[start[a] + fill[a]] = b
        nbc[start[a] + fill[a]] = c[e]
        fill[a] += 1
        nbr[start[b] + fill[b]] = a
        nbc[start[b] + fill[b]] = c[e]
        fill[b] += 1
    return keep


def _path_greedy(order, u, v, c, n, stretch, x, y, forced):  # pragma: no cover - compiled by numba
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
    g = np.full(n, np.inf)
    touched = np.empty(n, dtype=np.int64)
    hk = np.empty(start[n] + 1)
    hv = np.empty(start[n] + 1, dtype=np.int64)
    mark = np.full(n, np.inf)
    done_g = np.full(n, np.inf)
    for e in range(len(u)):
        if forced[e] and u[e] != v[e]:
            a = u[e]
            b = v[e]
            keep[e] = True
            nbr[start[a] + fill[a]] = b
            nbc[start[a] + fill[a]] = c[e]
            fill[a] += 1
            nbr[start[b] + fill[b]] = a
            nbc[start[b] + fill[b]] = c[e]
            fill[b] += 1
    for e in order:
        a = u[e]
        b = v[e]
        if a == b or forced[e]:
            continue
        bound = stretch * c[e]
        # two kept edges (or one) first: cheap, and it settles most edges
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
            continue
        bx = x[b]
        by = y[b]
        # best-first search from a towards b (nearest to b first), pruned where
        # cost so far + straight distance to b passes the bound; any path found is real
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
        if found:
            continue
        keep[e] = True
        nbr[start[a] + fill[a]] = b
        nbc[start[a] + fill[a]] = c[e]
        fill[a] += 1
        nbr[start[b] + fill[b]] = a
        nbc[start[b] + fill[b]] = c[e]
        fill[b] += 1
    return keep


_compiled = None
_compiled_path = None


def spanner_edges(n_vertices: int, u: np.ndarray, v: np.ndarray, cost: np.ndarray, stretch: float) -> np.ndarray:
    """Which edges a greedy two-hop ``stretch`` spanner keeps (Section IV's shortest paths).

    Parameters
    ----------
    n_vertices : number of vertices
    ``u``, ``v`` index them.
    u, v, cost : the undirected edges (parallel edges and self-loops allowed
    a
        self-loop is never kept).
    stretch : ``>= 1``
    every dropped edge ``(a, b)`` has kept edges ``(a, c)``,
        ``(c, b)`` with ``cost(a, c) + cost(c, b) <= stretch * cost(a, b)``.

    Returns
    -------
    Boolean mask over the edges.  Shortest-path distances over the kept edges
    are within ``[d, stretch * d]`` of those over all edges (module docstring).
    """
    global _compiled
    if _compiled is None:
        from numba import njit  # loaded only for networks large enough to need a spanner

        _compiled = njit(cache=True, nogil=True)(_greedy)
    u = np.ascontiguousarray(u, dtype=np.int64)
    v = np.ascontiguousarray(v, dtype=np.int64)
    cost = np.ascontiguousarray(cost, dtype=np.float64)
    if not len(u):
        return np.zeros(0, dtype=bool)
    # cheapest first, lowest id on ties (deterministic)
    order = np.lexsort((np.arange(len(u)), cost)).astype(np.int64)
    return _compiled(order, u, v, cost, int(n_vertices), float(stretch))


def path_spanner_edges(
    n_vertices: int, u: np.ndarray, v: np.ndarray, cost: np.ndarray, stretch: float, xy: np.ndarray,
    forced: np.ndarray | None = None,
) -> np.ndarray:
    """Which edges the greedy path ``stretch`` spanner keeps (module docstring).

    Parameters
    ----------
    n_vertices, u, v, cost, stretch : as ``spanner_edges``.
    xy : ``(n_vertices, 2)`` vertex positions
    the search is fastest when
        every edge costs at least the straight distance between its ends (a
        polyline does), and correct either way.
    forced : optional boolean mask of edges that are always kept (required
        edges
        a self-loop is never kept).

    Returns
    -------
    Boolean mask over the edges.  Every dropped edge ``(a, b)`` has a path of
    kept edges from ``a`` to ``b`` costing at most ``stretch * cost(a, b)``,
    so shortest-path distances over the kept edges are within ``[d, stretch * d]``.
    """
    global _compiled_path
    if _compiled_path is None:
        from numba import njit

        _compiled_path = njit(cache=True, nogil=True)(_path_greedy)
    u = np.ascontiguousarray(u, dtype=np.int64)
    v = np.ascontiguousarray(v, dtype=np.int64)
    cost = np.ascontiguousarray(cost, dtype=np.float64)
    xy = np.asarray(xy, dtype=np.float64)
    forced = np.zeros(len(u), dtype=bool) if forced is None else np.ascontiguousarray(forced, dtype=np.bool_)
    if not len(u):
        return np.zeros(0, dtype=bool)
    order = np.lexsort((np.arange(len(u)), cost)).astype(np.int64)
    return _compiled_path(order, u, v, cost, int(n_vertices), float(stretch),
                          np.ascontiguousarray(xy[:, 0]), np.ascontiguousarray(xy[:, 1]), forced)
