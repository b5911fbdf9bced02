"""Step 3 of the kRPP heuristic, Section IV-A.3: a postman tour of one robot's
connected edge multiset by the method of Edmonds & Johnson.

The odd-degree vertices are paired by a minimum-weight perfect matching on
their shortest-path distances, the matched paths are duplicated, and an Euler
circuit is taken from the start vertex (Hierholzer, tracking each copy of an
edge separately so parallel edges and repeated traversals stay distinct).
"""

from __future__ import annotations

from collections.abc import Sequence

import networkx as nx
import numpy as np
from scipy.optimize import linear_sum_assignment

from planner.errors import PlannerError
from planner.tour import Step, Tour, tour_from_steps

__all__ = ["postman_tour", "odd_vertices", "min_weight_perfect_matching", "matching_lower_bound", "euler_circuit", "EXACT_MATCHING_LIMIT"]

EXACT_MATCHING_LIMIT = 60
"""Above this many odd vertices the exact blossom matching (networkx, pure
Python, O(n^3): about 0.2 s at 60 and 1 s at 100 vertices on the project machine) is replaced
by a heuristic: the better of (a) the optimal cycle cover (assignment problem,
scipy, C) split into pairs and (b) greedy pairing, both improved by 2-opt
pair exchanges.  Half the cycle cover's cost is a lower bound on the optimum
(:func:`matching_lower_bound`), and when the cover consists of 2-cycles only
the heuristic is exact."""


def odd_vertices(net, edges: Sequence[int]) -> list[int]:
    """Vertices of odd degree in the multiset ``edges`` (ascending)."""
    deg: dict[int, int] = {}
    for eid in edges:
        e = net.edges[eid]
        deg[e.u] = deg.get(e.u, 0) + 1
        deg[e.v] = deg.get(e.v, 0) + 1
    return sorted(x for x, d in deg.items() if d % 2)


def min_weight_perfect_matching(sp, vertices: Sequence[int], *, exact_limit: int = EXACT_MATCHING_LIMIT) -> list[tuple[int, int]]:
    """A minimum-weight perfect matching of ``vertices`` under shortest-path distance.

    Exact (networkx blossom) for up to ``exact_limit`` vertices; above that a
    greedy matching improved by pair-exchange 2-opt (not guaranteed optimal).
    """
    vs = [int(x) for x in vertices]
    n = len(vs)
    if n % 2:
        raise PlannerError(f"cannot perfectly match an odd number ({n}) of vertices")
    if n == 0:
        return []
    sub = sp.dist[np.ix_(vs, vs)]
    if not np.isfinite(sub).all():
        raise PlannerError("odd vertices lie in different connected components; no perfect matching")
    if n == 2:
        return [(vs[0], vs[1])]
    if n <= exact_limit:
        g = nx.Graph()
        integral = bool(np.all(sub == np.round(sub)))
        for i in range(n):
            for j in range(i + 1, n):
                w = sub[i, j]
                g.add_edge(i, j, weight=int(w) if integral else float(w))
        m = nx.min_weight_matching(g)
        pairs = sorted((min(a, b), max(a, b)) for a, b in m)
        if len(pairs) * 2 != n:  # pragma: no cover - blossom on a complete graph is perfect
            raise PlannerError("matching is not perfect")
        return [(vs[a], vs[b]) for a, b in pairs]
    cands = [_two_opt_pairs(sub, _greedy(sub)), _two_opt_pairs(sub, _cover_pairs(sub))]
    best = min(cands, key=lambda m: sum(sub[a, b] for a, b in m))
    return [(vs[a], vs[b]) for a, b in best]


def _cycle_cover(sub: np.ndarray) -> tuple[np.ndarray, float]:
    """Optimal fixed-point-free assignment (a cycle cover) and its cost."""
    w = sub.astype(float, copy=True)
    big = float(w.max()) * (len(w) + 1) + 1.0
    np.fill_diagonal(w, big)
    rows, cols = linear_sum_assignment(w)
    return cols, float(w[rows, cols].sum())


def matching_lower_bound(sp, vertices: Sequence[int]) -> float:
    """A lower bound on the minimum perfect matching: half the optimal cycle cover.

    A perfect matching M is a cycle cover of 2-cycles of cost 2 w(M).
    """
    vs = [int(x) for x in vertices]
    if len(vs) < 2:
        return 0.0
    _, cost = _cycle_cover(sp.dist[np.ix_(vs, vs)])
    return cost / 2.0


def _greedy(sub: np.ndarray) -> np.ndarray:
    n = len(sub)
    iu, ju = np.triu_indices(n, 1)
    order = np.argsort(sub[iu, ju], kind="stable")
    mate = np.full(n, -1, dtype=np.int64)
    for t in order:
        a, b = int(iu[t]), int(ju[t])
        if mate[a] < 0 and mate[b] < 0:
            mate[a], mate[b] = b, a
    return mate


def _cover_pairs(sub: np.ndarray) -> np.ndarray:
    """Pairs from the optimal cycle cover: alternate edges of each cycle; odd cycles leave one vertex to greedy."""
    n = len(sub)
    succ, _ = _cycle_cover(sub)
    seen = np.zeros(n, dtype=bool)
    mate = np.full(n, -1, dtype=np.int64)
    left: list[int] = []
    for v0 in range(n):
        if seen[v0]:
            continue
        cyc = []
        v = v0
        while not seen[v]:
            seen[v] = True
            cyc.append(v)
            v = int(succ[v])
        L = len(cyc)
        best = None
        # leave out position `skip` (odd cycles) or nothing, pair the path alternately
        for skip in (range(L) if L % 2 else (None, 0)):
            if skip is None:
                order = cyc
            else:
                order = cyc[skip + 1 :] + cyc[:skip] if L % 2 else cyc[1:] + cyc[:1]
            pairs = [(order[i], order[i + 1]) for i in range(0, len(order) - 1, 2)]
            cost = sum(sub[a, b] for a, b in pairs)
            if best is None or cost < best[0]:
                best = (cost, pairs, cyc[skip] if (skip is not None and L % 2) else None)
        for a, b in best[1]:
            mate[a], mate[b] = b, a
        if best[2] is not None:
            left.append(best[2])
    if left:
        sub_left = sub[np.ix_(left, left)]
        m = _greedy(sub_left)
        for i, j in enumerate(m):
            mate[left[i]] = left[int(j)]
    return mate


def _two_opt_pairs(sub_arr: np.ndarray, mate: np.ndarray) -> list[tuple[int, int]]:
    n = len(sub_arr)
    sub = sub_arr.tolist()
    improved = True
    rounds = 0
    while improved and rounds < 50:
        improved = False
        rounds += 1
        pairs = [(a, int(mate[a])) for a in range(n) if a < mate[a]]
        for x in range(len(pairs)):
            a, b = pairs[x]
            for y in range(x + 1, len(pairs)):
                c, d = pairs[y]
                cur = sub[a][b] + sub[c][d]
                alt1 = sub[a][c] + sub[b][d]
                alt2 = sub[a][d] + sub[b][c]
                if alt1 < cur - 1e-12 and alt1 <= alt2:
                    pairs[x], pairs[y] = (a, c), (b, d)
                elif alt2 < cur - 1e-12:
                    pairs[x], pairs[y] = (a, d), (b, c)
                else:
                    continue
                a, b = pairs[x]
                improved = True
        for a, b in pairs:
            mate[a], mate[b] = b, a
    return [(a, int(mate[a])) for a in range(n) if a < mate[a]]


def euler_circuit(net, edges: Sequence[int], start: int) -> list[Step]:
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


def postman_tour(net, sp, edges: Sequence[int], start: int) -> Tour:
    """Closed postman walk from ``start`` over the connected multiset ``edges`` (Section IV-A.3).

    Parameters
    ----------
    net, sp : Network, ShortestPaths
    edges : sequence of int
        Edge ids (repeats allowed) forming a connected graph containing ``start``,
        typically the output of :func:`planner.connect.connect`.
    start : int

    Returns
    -------
    Tour
        A closed walk ``start`` -> ``start`` traversing every edge of ``edges``
        at least once; matched shortest paths are the duplicated traversals.
    """
    multiset = [int(e) for e in edges]
    if not multiset:
        return Tour(start, start, (), 0.0)
    for a, b in min_weight_perfect_matching(sp, odd_vertices(net, multiset)):
        multiset.extend(eid for eid, _, _ in sp.path_edges(a, b))
    steps = euler_circuit(net, multiset, start)
    return tour_from_steps(net, start, start, steps)
