"""Step 2 of the kRPP heuristic, Section IV-A.2: connect a group of required
edges to the robot's start vertex with the MST method of Easton & Burdick.

The connected components of the group's edges plus the start vertex form a
complete graph weighted by the shortest-path distance between components; the
shortest paths along its minimum spanning tree are added to the group.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from planner.errors import PlannerError
from planner.network import Network, ShortestPaths

__all__ = ["connect", "components", "component_distances"]


def components(net: Network, edges: Sequence[int], extra: Sequence[int] = ()) -> list[list[int]]:
    """Vertex sets of the connected components of ``edges`` (plus isolated ``extra`` vertices)."""
    parent: dict[int, int] = {}

    def find(x: int) -> int:
        root = x
        while parent[root] != root:
            root = parent[root]
        while parent[x] != root:
            parent[x], x = root, parent[x]
        return root

    for x in extra:
        parent.setdefault(int(x), int(x))
    for eid in edges:
        e = net.edges[eid]
        parent.setdefault(e.u, e.u)
        parent.setdefault(e.v, e.v)
        ru, rv = find(e.u), find(e.v)
        if ru != rv:
            parent[max(ru, rv)] = min(ru, rv)
    comps: dict[int, list[int]] = {}
    for x in sorted(parent):
        comps.setdefault(find(x), []).append(x)
    return list(comps.values())


def component_distances(sp: ShortestPaths, comps: Sequence[Sequence[int]]) -> np.ndarray:
    """``(c, c)`` shortest-path distances between vertex sets (nearest members)."""
    arrs = [np.asarray(cv, dtype=np.int64) for cv in comps]
    verts = np.concatenate(arrs)
    offsets = np.cumsum([0] + [len(a) for a in arrs[:-1]])
    sub = sp.dist[np.ix_(verts, verts)]
    return np.minimum.reduceat(np.minimum.reduceat(sub, offsets, axis=0), offsets, axis=1)


def connect(net: Network, sp: ShortestPaths, group: Sequence[int], start: int) -> list[int]:
    """The group's edges plus the MST connection to ``start`` (Section IV-A.2).

    Parameters
    ----------
    net, sp : Network, ShortestPaths
    group : sequence of int
        Required edge ids of one robot.
    start : int
        The robot's start vertex.

    Returns
    -------
    list of int
        A multiset of edge ids (the group first, then the connecting paths)
        whose edges form one connected graph containing ``start``.

    Raises
    ------
    PlannerError
        If part of the group cannot be reached from ``start``.
    """
    out = [int(e) for e in group]
    if not out:
        return out
    comps = components(net, out, extra=[start])
    c = len(comps)
    if c == 1:
        return out
    # component-to-component distance and the vertex pair that realises it
    arrs = [np.asarray(cv, dtype=np.int64) for cv in comps]
    w = component_distances(sp, comps)

    def pair(i: int, j: int) -> tuple[int, int]:
        s = sp.dist[np.ix_(arrs[i], arrs[j])]
        a, b = divmod(int(np.argmin(s)), s.shape[1])
        return int(arrs[i][a]), int(arrs[j][b])

    # Prim on the dense component graph (zero distances are real edges here)
    in_tree = np.zeros(c, dtype=bool)
    in_tree[0] = True
    best = w[0].copy()
    parent = np.zeros(c, dtype=np.int64)
    for _ in range(c - 1):
        cand = np.where(in_tree, np.inf, best)
        j = int(np.argmin(cand))
        if not np.isfinite(cand[j]):
            raise PlannerError(f"required edges of the group are unreachable from start vertex {start}")
        in_tree[j] = True
        i = int(parent[j])
        a, b = pair(i, j)
        out.extend(eid for eid, _, _ in sp.path_edges(a, b))
        upd = (~in_tree) & (w[j] < best)
        best[upd] = w[j][upd]
        parent[upd] = j
    return out
