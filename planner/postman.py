"""Step 3 of the kRPP heuristic, Section IV-A.3: a postman tour of one robot's
connected edge multiset by the method of Edmonds & Johnson.

The odd-degree vertices are paired by a minimum-weight perfect matching on
their shortest-path distances, the matched paths are duplicated, and an Euler
circuit is taken from the start vertex (Hierholzer, tracking each copy of an
edge separately so parallel edges and repeated traversals stay distinct).

The matching is exact at every size: Edmonds' blossom algorithm in compiled
code (``rustworkx.max_weight_matching`` with ``max_cardinality=True`` on the
integer weights ``C - d``).  The paper matches through the robot's own
subgraph G_i (its required edges and the connecting paths of Section IV-A.2);
``within="graph"`` matches through the whole network G instead (beyond the
paper: never longer, and the Chinese-postman optimum whenever the group and
the start vertex are connected).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import numpy as np
import rustworkx as rx
from scipy.optimize import linear_sum_assignment
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from planner.errors import PlannerError
from planner.network import Network, ShortestPaths
from planner.tour import Step, Tour, tour_from_steps

__all__ = ["postman_tour", "odd_vertices", "min_weight_perfect_matching", "matching_pairs", "matching_lower_bound",
           "euler_circuit", "EXACT_BOUND_LIMIT", "WEIGHT_BITS"]

EXACT_BOUND_LIMIT = 600
"""The lower bound (:mod:`planner.bounds`) uses the exact matching up to this
many odd vertices (about 1 s on a complete graph here: blossom is O(n^3)) and
half the optimal cycle cover (scipy, C) above; tours always match exactly."""

WEIGHT_BITS = 40
"""Non-integral distances are scaled so the largest is about 2**40 and rounded:
the matching returned is then optimal to within n * max(d) * 2**-40 (float
resolution), and exactly optimal whenever the distances are integers."""

Within = Literal["group", "graph"]


def odd_vertices(net: Network, edges: Sequence[int]) -> list[int]:
    """Vertices of odd degree in the multiset ``edges`` (ascending)."""
    deg: dict[int, int] = {}
    for eid in edges:
        e = net.edges[eid]
        deg[e.u] = deg.get(e.u, 0) + 1
        deg[e.v] = deg.get(e.v, 0) + 1
    return sorted(x for x, d in deg.items() if d % 2)


def matching_pairs(dist: np.ndarray) -> list[tuple[int, int]]:
    """Exact minimum-weight perfect matching of the square distance matrix ``dist``.

    ``inf`` entries are pairs that cannot be matched.  Returns index pairs
    ``(i, j)`` with ``i < j``, ascending.

    Raises
    ------
    PlannerError
        If no perfect matching exists (odd size, or an odd part unreachable).
    """
    n = len(dist)
    if n % 2:
        raise PlannerError(f"cannot perfectly match an odd number ({n}) of vertices")
    if n == 0:
        return []
    if n == 2:
        if not np.isfinite(dist[0, 1]):
            raise PlannerError("odd vertices lie in different connected components; no perfect matching")
        return [(0, 1)]
    iu, ju = np.triu_indices(n, 1)
    d = dist[iu, ju]
    ok = np.isfinite(d)
    iu, ju, d = iu[ok], ju[ok], d[ok]
    if len(d) and np.all(d == np.round(d)) and float(d.max()) <= 2.0**50:
        w = d.astype(np.int64)
    else:
        top = float(d.max()) if len(d) else 1.0
        scale = 2.0 ** WEIGHT_BITS / top if top > 0 else 1.0
        w = np.round(d * scale).astype(np.int64)
    # maximum-cardinality matching first, then the largest sum of C - w: the
    # minimum-weight perfect matching (the same reduction as networkx's min_weight_matching)
    big = int(w.max()) + 1 if len(w) else 1
    g = rx.PyGraph(multigraph=False)
    g.add_nodes_from(range(n))
    g.add_edges_from(list(zip(iu.tolist(), ju.tolist(), (big - w).tolist())))
    mate = rx.max_weight_matching(g, max_cardinality=True, weight_fn=int)
    pairs = sorted((min(a, b), max(a, b)) for a, b in mate)
    if 2 * len(pairs) != n:
        raise PlannerError("odd vertices lie in different connected components; no perfect matching")
    return pairs


def min_weight_perfect_matching(sp: ShortestPaths, vertices: Sequence[int]) -> list[tuple[int, int]]:
    """An exact minimum-weight perfect matching of ``vertices`` under shortest-path distance in G."""
    vs = [int(x) for x in vertices]
    if len(vs) % 2:
        raise PlannerError(f"cannot perfectly match an odd number ({len(vs)}) of vertices")
    return [(vs[a], vs[b]) for a, b in matching_pairs(sp.dist[np.ix_(vs, vs)])]


def _cycle_cover(sub: np.ndarray) -> tuple[np.ndarray, float]:
    """Optimal fixed-point-free assignment (a cycle cover) and its cost."""
    w = sub.astype(float, copy=True)
    big = float(w.max()) * (len(w) + 1) + 1.0
    np.fill_diagonal(w, big)
    rows, cols = linear_sum_assignment(w)
    return cols, float(w[rows, cols].sum())


def matching_lower_bound(sp: ShortestPaths, vertices: Sequence[int]) -> float:
    """A lower bound on the minimum perfect matching: half the optimal cycle cover.

    A perfect matching M is a cycle cover of 2-cycles of cost 2 w(M).
    """
    vs = [int(x) for x in vertices]
    if len(vs) < 2:
        return 0.0
    _, cost = _cycle_cover(sp.dist[np.ix_(vs, vs)])
    return cost / 2.0


def euler_circuit(net: Network, edges: Sequence[int], start: int) -> list[Step]:
    """Hierholzer's algorithm: an Euler circuit of the multiset ``edges`` from ``start``.

    Raises
    ------
    PlannerError
        If some vertex has odd degree, or the edges are not connected to ``start``.
    """
    if not edges:
        return []
    adj: dict[int, list[tuple[int, int]]] = {}
    for slot, eid in enumerate(edges):
        e = net.edges[eid]
        adj.setdefault(e.u, []).append((slot, e.v))
        adj.setdefault(e.v, []).append((slot, e.u))
    for x, lst in adj.items():
        if len(lst) % 2:
            raise PlannerError(f"vertex {x} has odd degree; no Euler circuit")
    if start not in adj:
        raise PlannerError(f"start vertex {start} touches none of the tour's edges")
    used = [False] * len(edges)
    ptr = {x: len(lst) for x, lst in adj.items()}  # pop from the end: no list copies
    # stack of (vertex, slot used to arrive); circuit built in reverse
    stack: list[tuple[int, int]] = [(start, -1)]
    circuit: list[tuple[int, int]] = []
    while stack:
        x, via = stack[-1]
        lst = adj[x]
        p = ptr[x]
        while p > 0 and used[lst[p - 1][0]]:
            p -= 1
        ptr[x] = p
        if p == 0:
            stack.pop()
            circuit.append((x, via))
        else:
            slot, y = lst[p - 1]
            used[slot] = True
            ptr[x] = p - 1
            stack.append((y, slot))
    if not all(used):
        raise PlannerError(f"the tour's edges are not connected to start vertex {start}")
    circuit.reverse()
    steps = []
    for (x, _), (y, slot) in zip(circuit, circuit[1:]):
        steps.append(Step(int(edges[slot]), x, y))
    return steps


def _subgraph_paths(net: Network, edges: Sequence[int], odd: Sequence[int]) -> list[tuple[int, int, list[int]]]:
    """Matched pairs of ``odd`` and their shortest paths (edge ids) inside the subgraph of ``edges``: G_i."""
    ids = sorted(set(int(e) for e in edges))
    verts = sorted({x for e in ids for x in (net.edges[e].u, net.edges[e].v)})
    local = {x: i for i, x in enumerate(verts)}
    best: dict[tuple[int, int], int] = {}  # cheapest edge per vertex pair, lowest id on ties
    for e in ids:
        ed = net.edges[e]
        if ed.u == ed.v:
            continue
        key = (min(local[ed.u], local[ed.v]), max(local[ed.u], local[ed.v]))
        if key not in best or ed.cost < net.edges[best[key]].cost:
            best[key] = e
    n = len(verts)
    rows = [a for a, _ in best]
    cols = [b for _, b in best]
    costs = [net.edges[e].cost for e in best.values()]
    # explicit zeros of a sparse matrix are edges to csgraph, so zero-cost edges are kept
    mat = csr_matrix((np.asarray(costs, dtype=float), (rows, cols)), shape=(n, n))
    src = [local[x] for x in odd]
    dist, pred = dijkstra(mat, directed=False, indices=src, return_predecessors=True)
    pairs = matching_pairs(dist[:, src])
    out = []
    for a, b in pairs:
        path = []
        x = src[b]
        while x != src[a]:
            y = int(pred[a, x])
            path.append(best[(min(x, y), max(x, y))])
            x = y
        out.append((odd[a], odd[b], path))
    return out


def postman_tour(net: Network, sp: ShortestPaths, edges: Sequence[int], start: int, *, within: Within = "graph") -> Tour:
    """Closed postman walk from ``start`` over the connected multiset ``edges`` (Section IV-A.3).

    Parameters
    ----------
    net, sp : Network, ShortestPaths
    edges : sequence of int
        Edge ids (repeats allowed) forming a connected graph containing ``start``,
        typically the output of :func:`planner.connect.connect`.
    start : int
    within : {"graph", "group"}
        Where the matched odd vertices are joined: "group" through the
        subgraph G_i of ``edges`` only (the paper), "graph" by shortest paths
        of the whole network G.

    Returns
    -------
    Tour
        A closed walk ``start`` -> ``start`` traversing every edge of ``edges``
        at least once; matched shortest paths are the duplicated traversals.
    """
    multiset = [int(e) for e in edges]
    if not multiset:
        return Tour(start, start, (), 0.0)
    odd = odd_vertices(net, multiset)
    if within == "group":
        for _, _, path in _subgraph_paths(net, multiset, odd):
            multiset.extend(path)
    else:
        for a, b in min_weight_perfect_matching(sp, odd):
            multiset.extend(eid for eid, _, _ in sp.path_edges(a, b))
    steps = euler_circuit(net, multiset, start)
    return tour_from_steps(net, start, start, steps)
