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
"""

from __future__ import annotations

import numpy as np

__all__ = ["spanner_edges"]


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


_compiled = None


def spanner_edges(n_vertices: int, u: np.ndarray, v: np.ndarray, cost: np.ndarray, stretch: float) -> np.ndarray:
    """Which edges a greedy two-hop ``stretch`` spanner keeps (Section IV's shortest paths).

    Parameters
    ----------
    n_vertices : number of vertices; ``u``, ``v`` index them.
    u, v, cost : the undirected edges (parallel edges and self-loops allowed; a
        self-loop is never kept).
    stretch : ``>= 1``; every dropped edge ``(a, b)`` has kept edges ``(a, c)``,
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
