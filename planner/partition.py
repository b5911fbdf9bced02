"""Step 1 of the kRPP heuristic, Section IV-A.1: partition the required edges
into k groups by farthest-point clustering.

The distance between two edges is the shortest-path distance through G between
their nearest endpoints.  The first representative f_1 is the required edge
farthest from the depot; each next f_i maximises the sum of its distances to
the representatives already chosen.  Every other edge joins the group of its
nearest representative.  Representatives may be fixed from outside (plan
revision, Section V, uses this).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from planner.errors import PlannerError
from planner.network import Network, ShortestPaths

__all__ = ["partition", "edge_distances", "depot_distances"]


def _ends(net: Network, edges: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
    u, v, _ = net._arrays
    idx = np.asarray(edges, dtype=np.int64)
    return u[idx], v[idx]


def edge_distances(net: Network, sp: ShortestPaths, a: Sequence[int], b: Sequence[int]) -> np.ndarray:
    """``(len(a), len(b))`` matrix of nearest-endpoint shortest-path distances."""
    au, av = _ends(net, a)
    bu, bv = _ends(net, b)
    d = sp.dist
    return np.minimum(
        np.minimum(d[np.ix_(au, bu)], d[np.ix_(au, bv)]),
        np.minimum(d[np.ix_(av, bu)], d[np.ix_(av, bv)]),
    )


def depot_distances(net: Network, sp: ShortestPaths, edges: Sequence[int], depot: int) -> np.ndarray:
    """Distance from ``depot`` to the nearest endpoint of each edge."""
    u, v = _ends(net, edges)
    return np.minimum(sp.dist[depot, u], sp.dist[depot, v])


def _finite(x: np.ndarray) -> np.ndarray:
    """Replace inf (unreachable) by a value larger than every finite one."""
    fin = np.isfinite(x)
    if fin.all():
        return x
    big = (float(x[fin].max()) if fin.any() else 0.0) * 2.0 + 1.0
    return np.where(fin, x, big)


def partition(
    net: Network,
    sp: ShortestPaths,
    required: Sequence[int],
    k: int,
    *,
    depot: int | None = None,
    representatives: Sequence[int | None] | None = None,
) -> list[list[int]]:
    """Farthest-point clustering of ``required`` into ``k`` groups (Section IV-A.1).

    Parameters
    ----------
    net, sp : Network, ShortestPaths
    required : sequence of int
        The required edge ids to split (each appears once).
    k : int
        Number of groups, >= 1.
    depot : int, optional
        Vertex f_1 is measured from (default ``net.depot``).
    representatives : sequence of (int or None), optional
        ``representatives[i]``, if given and not None, fixes group ``i``'s
        representative; the others are chosen farthest-point, in group order,
        each maximising the sum of its distances to all representatives
        chosen so far (the given ones included; f_1 farthest from ``depot``
        only when none is given).

    Returns
    -------
    list of list of int
        ``k`` groups of edge ids, each in the order of ``required`` with its
        representative first.  Groups are empty when ``k > len(required)``.
    """
    if k < 1:
        raise PlannerError(f"k = {k}; need at least one robot")
    depot = net.depot if depot is None else depot
    req = list(dict.fromkeys(int(e) for e in required))
    if len(req) != len(required):
        raise PlannerError("partition: required edge ids must be distinct")
    reps: list[int | None] = [None] * k
    if representatives is not None:
        if len(representatives) > k:
            raise PlannerError(f"{len(representatives)} representatives given for k = {k} groups")
        pos = {e: i for i, e in enumerate(req)}
        for i, r in enumerate(representatives):
            if r is None:
                continue
            if int(r) not in pos:
                raise PlannerError(f"representative {r} of group {i} is not among the required edges")
            if int(r) in reps:
                raise PlannerError(f"edge {r} is the representative of two groups")
            reps[i] = int(r)
    groups: list[list[int]] = [[] for _ in range(k)]
    if not req:
        return groups
    pos = {e: i for i, e in enumerate(req)}
    # one column of edge distances per representative: O(k |E_R|) time and memory, never |E_R|^2
    cols: dict[int, np.ndarray] = {}

    def col(j: int) -> np.ndarray:
        if j not in cols:
            cols[j] = edge_distances(net, sp, req, [req[j]])[:, 0]
        return cols[j]

    chosen = [pos[r] for r in reps if r is not None]
    taken = np.zeros(len(req), dtype=bool)
    taken[chosen] = True
    score = np.sum([col(j) for j in chosen], axis=0) if chosen else None
    for i in range(k):
        if reps[i] is not None:
            continue
        if taken.all():
            break  # more groups than edges: the rest stay empty
        if score is None:
            cand = _finite(depot_distances(net, sp, req, depot))
        else:
            cand = _finite(score)
        cand = np.where(taken, -np.inf, cand)
        j = int(np.argmax(cand))  # first maximum: lowest position on ties
        reps[i] = req[j]
        taken[j] = True
        score = col(j).copy() if score is None else score + col(j)
    rep_groups = [i for i in range(k) if reps[i] is not None]
    near = _finite(np.stack([col(pos[reps[i]]) for i in rep_groups], axis=1))
    nearest = np.argmin(near, axis=1)  # lowest group on ties
    for j, e in enumerate(req):
        groups[rep_groups[int(nearest[j])]].append(e)
    for i in rep_groups:
        r = reps[i]
        for g in groups:  # a representative always belongs to its own group
            if r in g:
                g.remove(r)
        groups[i].insert(0, r)
    return groups
