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

import contextlib
import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np

__all__ = ["spanner_edges", "path_spanner_edges", "SPANNER_STRETCH", "SPANNER_MIN_EDGES"]

SPANNER_STRETCH = 1.01
"""Distance bound on site-scale networks: d <= d_spanner <= 1.01 d (issue 10 allows 1 %)."""

PATH_BATCH = 32_768
"""Edges of the path spanner checked at once on every core (``planner.site_kernels``: the
kept set is the sequential greedy's whatever the batch).  Measured on 2 cores, 2026-12-24: the
3,000-object field's 7.1 million free pairs in 47 s instead of 72 s sequentially, the
1,000-object field's 1.7 million in 5.8 s instead of 7.5 s (8,192 and 131,072: slower)."""

SPANNER_MIN_EDGES = 200_000
"""From this many edges on, shortest paths run over the spanner.  Measured on the
generated fields (``benchmarks/planning.py --scale``): 300 objects have 93,000
edges (exact Dijkstra about 1 s), 1,000 objects 579,000 (exact about 60 s; the
spanner keeps 32 % of them and takes 0.4 s, Dijkstra over it about 13 s)."""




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
    u = np.ascontiguousarray(u, dtype=np.int64)
    v = np.ascontiguousarray(v, dtype=np.int64)
    cost = np.ascontiguousarray(cost, dtype=np.float64)
    if not len(u):
        return np.zeros(0, dtype=bool)
    from planner import site_kernels as kern  # numba: compiled on the first site-scale network

    # cheapest first, lowest id on ties (deterministic)
    order = np.lexsort((np.arange(len(u)), cost)).astype(np.int64)
    return kern.two_hop(order, u, v, cost, int(n_vertices), float(stretch))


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
    The edges are checked in batches of ``PATH_BATCH`` on every core
    (``planner.site_kernels``); the kept set is the sequential greedy's.
    """
    u = np.ascontiguousarray(u, dtype=np.int64)
    v = np.ascontiguousarray(v, dtype=np.int64)
    cost = np.ascontiguousarray(cost, dtype=np.float64)
    xy = np.asarray(xy, dtype=np.float64)
    forced = np.zeros(len(u), dtype=bool) if forced is None else np.ascontiguousarray(forced, dtype=np.bool_)
    if not len(u):
        return np.zeros(0, dtype=bool)
    from planner import site_kernels as kern  # numba: compiled on the first site-scale network

    order = np.lexsort((np.arange(len(u)), cost)).astype(np.int64)
    x, y = np.ascontiguousarray(xy[:, 0]), np.ascontiguousarray(xy[:, 1])
    n = int(n_vertices)
    start, fill, nbr, nbc, keep = kern.setup(u, v, cost, n, forced)
    workers = max(1, min(os.cpu_count() or 1, len(order) // PATH_BATCH))
    work = [kern.scratch(n, int(start[n])) for _ in range(workers)]
    graph = (u, v, cost, float(stretch), forced, x, y, start, fill, nbr, nbc)
    with ThreadPoolExecutor(workers) if workers > 1 else contextlib.nullcontext() as pool:
        for lo in range(0, len(order), PATH_BATCH):
            hi = min(lo + PATH_BATCH, len(order))
            dominated = np.zeros(hi - lo, dtype=np.bool_)
            if pool is not None:  # the kept edges are read only here: every core checks a share
                cuts = np.linspace(lo, hi, workers + 1).astype(int)
                list(pool.map(lambda w: kern.check(order, cuts[w], cuts[w + 1], *graph, dominated[cuts[w] - lo:], *work[w]),
                              range(workers)))
            kern.commit(order, lo, hi, *graph, keep, dominated, *work[0])
    return keep
