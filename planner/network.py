"""The routing network of the kRPP (Section IV): an undirected weighted multigraph
with a required edge subset, and its all-pairs shortest paths.

Section IV of Williams & Burdick (ICRA 2006) works on the inspection graph, but
every step only needs vertices, undirected edges with costs and the required
flag, so the planner runs on this small value type.  That is also what lets the
heuristic be measured on the standard arc-routing instances (``planner.carp``).

All-pairs shortest paths are computed once per network with
``scipy.sparse.csgraph`` (C code; from ``COMPILED_DIJKSTRA_MIN`` vertices on a
numba Dijkstra on every core) and kept as a read-only value; for each vertex
pair the cheapest of its parallel edges is remembered, so a path can be turned
back into edge ids.  On site-scale networks (``SPANNER_MIN_EDGES`` edges or
more) they run over a greedy ``SPANNER_STRETCH`` spanner (``planner.spanner``):
every distance is then within 1 % of the exact one, and is still the length of
a real walk of the network.  Site-scale inspection graphs come already thinned
(``planner.graph.CONNECT_SPANNER_MIN``, ``Network.stretch``) and are searched
exactly.
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING

import msgspec
import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import shortest_path

from planner.errors import PlannerError
from planner.spanner import SPANNER_MIN_EDGES, SPANNER_STRETCH

if TYPE_CHECKING:  # pragma: no cover
    from planner.graph import InspectionGraph

__all__ = [
    "NetEdge", "Network", "ShortestPaths", "network_from_graph", "shortest_paths", "make_network",
    "table_bytes", "MAX_TABLE_BYTES", "SPANNER_STRETCH", "SPANNER_MIN_EDGES",
]

COMPILED_DIJKSTRA_MIN = 3000
"""From this many vertices on, the all-pairs Dijkstra runs compiled (numba, a binary
heap) on every core, in blocks of rows: on the 1,000-object field (6,369 vertices,
65,644 edges) 11.6 s CPU against scipy's 14.2 s, and the wall time divided by the
cores.  Below it scipy's is as fast and numba's import and compile are not paid."""

_ROW_BLOCK = 256
"""Source rows per task of the compiled Dijkstra."""

MAX_TABLE_BYTES = 6 * 2**30
"""Default cap on the all-pairs table (``table_bytes``): 6 GiB, about 23,000 vertices."""


def table_bytes(n_vertices: int) -> int:
    """Memory of the all-pairs table of an ``n``-vertex network: float64 distances
    and int32 predecessors, 12 n^2 bytes (1.2 GB at 10,000 vertices)."""
    return 12 * n_vertices * n_vertices


class NetEdge(msgspec.Struct, frozen=True, gc=False):
    """An undirected edge ``u``-``v`` of cost ``cost`` (``id`` is its index)."""

    id: int
    u: int
    v: int
    cost: float
    required: bool


class Network(msgspec.Struct, frozen=True, dict=True):
    """Undirected multigraph: vertices ``0..n_vertices-1``, edge id == index.

    Parallel edges and self-loops are allowed.  ``stretch`` > 1 says the
    network is already a spanner of the one its distances are meant for (a
    site-scale inspection graph, ``InspectionGraph.stretch``): its shortest
    paths are within that factor of those, and are not thinned again.
    """

    n_vertices: int
    edges: tuple[NetEdge, ...]
    depot: int
    stretch: float = 1.0

    @functools.cached_property
    def required(self) -> tuple[int, ...]:
        """Ids of the required edges, ascending."""
        return tuple(e.id for e in self.edges if e.required)

    @functools.cached_property
    def _arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        m = len(self.edges)
        u = np.fromiter((e.u for e in self.edges), dtype=np.int64, count=m)
        v = np.fromiter((e.v for e in self.edges), dtype=np.int64, count=m)
        c = np.fromiter((e.cost for e in self.edges), dtype=np.float64, count=m)
        return u, v, c

    @functools.cached_property
    def _code_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per driving code 2e+d (d=0: u->v): its start vertex, end vertex and cost
        (``planner.polish.SeqContext``; built once per network, read-only)."""
        u, v, c = self._arrays
        a = np.empty(2 * len(u), dtype=np.int64)
        b = np.empty(2 * len(u), dtype=np.int64)
        a[0::2], a[1::2] = u, v
        b[0::2], b[1::2] = v, u
        cc = np.repeat(c, 2)
        for x in (a, b, cc):
            x.setflags(write=False)
        return a, b, cc


def make_network(n_vertices: int, edges, depot: int) -> Network:
    """Build and validate a Network from ``(u, v, cost, required)`` tuples.

    Raises
    ------
    PlannerError
        On a vertex out of range, a negative or non-finite cost, or a bad depot.
    """
    out = []
    for i, (u, v, cost, required) in enumerate(edges):
        out.append(NetEdge(i, int(u), int(v), float(cost), bool(required)))
    net = Network(int(n_vertices), tuple(out), int(depot))
    _validate(net)
    return net


def _validate(net: Network) -> None:
    """The first bad edge (by index) is reported; vectorised over the edges."""
    n = net.n_vertices
    if n < 1:
        raise PlannerError(f"network has {n} vertices; need at least 1")
    if not 0 <= net.depot < n:
        raise PlannerError(f"depot {net.depot} is not a vertex (0..{n - 1})")
    m = len(net.edges)
    ids = np.fromiter((e.id for e in net.edges), dtype=np.int64, count=m)
    u, v, c = net._arrays
    checks = (ids != np.arange(m), (u < 0) | (u >= n) | (v < 0) | (v >= n), ~(np.isfinite(c) & (c >= 0)))
    bad = np.flatnonzero(np.logical_or.reduce(checks)) if m else []
    if len(bad) == 0:
        return
    i = int(bad[0])
    e = net.edges[i]
    if checks[0][i]:
        raise PlannerError(f"edge at index {i} has id {e.id}; edge ids must equal their index")
    if checks[1][i]:
        raise PlannerError(f"edge {i} ({e.u}, {e.v}) has an endpoint outside 0..{n - 1}")
    raise PlannerError(f"edge {i} has cost {e.cost}; costs must be finite and >= 0")


def network_from_graph(graph: InspectionGraph) -> Network:
    """The routing network of an inspection graph (Section III -> IV).

    Vertex and edge ids are kept, so tours map straight back to the graph's
    edges and their waypoints.
    """
    net = Network(
        len(graph.vertices),
        tuple(NetEdge(e.id, e.u, e.v, float(e.cost), bool(e.required)) for e in graph.edges),
        graph.depot,
        float(graph.stretch),
    )
    _validate(net)
    return net


class ShortestPaths:
    """All-pairs shortest paths of a Network; read-only after construction.

    Attributes
    ----------
    dist : numpy.ndarray
        ``(n, n)`` float distances, ``inf`` where unreachable.
    stretch : float
        ``1.0`` when the distances are exact; otherwise the proven bound
        ``exact <= dist <= stretch * exact`` (paths still follow real edges,
        and ``dist`` is the sum of their costs).  ``exact`` is the distance
        the network stands for: over its own edges, or, for a network that is
        already a spanner (``Network.stretch``), over the complete
        connectivity of Section III that it thins.
    """

    __slots__ = ("dist", "stretch", "_pred", "_pair_keys", "_pair_edge", "_n", "_net")

    def __init__(self, net: Network, dist: np.ndarray, pred: np.ndarray, pair_keys: np.ndarray, pair_edge: np.ndarray,
                 stretch: float = 1.0):
        self.dist = dist
        self.stretch = stretch
        self.dist.setflags(write=False)
        self._pred = pred
        self._pred.setflags(write=False)
        self._pair_keys = pair_keys
        self._pair_edge = pair_edge
        self._n = net.n_vertices
        self._net = net

    def distance(self, a: int, b: int) -> float:
        """Shortest-path distance from ``a`` to ``b`` (``inf`` if unreachable)."""
        return float(self.dist[a, b])

    def cheapest_edge(self, a: int, b: int) -> int:
        """Id of the cheapest edge between ``a`` and ``b`` (``-1`` if none) among
        the edges the paths run over (all of them unless ``stretch > 1``)."""
        lo, hi = (a, b) if a < b else (b, a)
        key = lo * self._n + hi
        i = int(np.searchsorted(self._pair_keys, key))
        if i < len(self._pair_keys) and self._pair_keys[i] == key:
            return int(self._pair_edge[i])
        return -1

    def path_vertices(self, a: int, b: int) -> list[int]:
        """Vertices of the cheapest ``a`` -> ``b`` path, both ends included."""
        if a == b:
            return [a]
        if not np.isfinite(self.dist[a, b]):
            raise PlannerError(f"vertex {b} is unreachable from vertex {a}")
        row = self._pred[a]
        out = [b]
        x = b
        while x != a:
            x = int(row[x])
            out.append(x)
        out.reverse()
        return out

    def path_edges(self, a: int, b: int) -> list[tuple[int, int, int]]:
        """The cheapest ``a`` -> ``b`` path as ``[(edge_id, from_v, to_v), ...]`` (empty if a == b)."""
        vs = self.path_vertices(a, b)
        return [(self.cheapest_edge(x, y), x, y) for x, y in zip(vs, vs[1:])]


def shortest_paths(net: Network, *, max_bytes: int | None = None, stretch: float | None = None) -> ShortestPaths:
    """All-pairs shortest paths of ``net`` (Dijkstra or Floyd-Warshall in C, computed once).

    Self-loops never shorten a path and are ignored; of parallel edges only the
    cheapest one counts (and is the one a path is recovered through).

    ``stretch`` > 1 runs them over a greedy spanner of ``net``
    (``planner.spanner``): each distance is then at most ``stretch`` times the
    exact one, and never below it.  ``None`` (the default) means exact below
    ``SPANNER_MIN_EDGES`` edges and ``SPANNER_STRETCH`` from there on; on a
    network that is already a spanner (``net.stretch > 1``, the site-scale
    inspection graphs) it means exact over its edges.  ``1.0`` is always
    exact over the edges of ``net``.  The result's ``stretch`` is the bound
    against the distances ``net`` stands for: ``net.stretch`` times this one.

    Raises
    ------
    PlannerError
        Before allocating anything, when the table (``table_bytes``) would
        exceed ``max_bytes`` (default ``MAX_TABLE_BYTES``).
    """
    n = net.n_vertices
    need = table_bytes(n)
    max_bytes = MAX_TABLE_BYTES if max_bytes is None else max_bytes
    if need > max_bytes:
        raise PlannerError(
            f"network has {n} vertices: its all-pairs shortest-path table needs {need / 2**30:.1f} GiB, "
            f"more than the {max_bytes / 2**30:.1f} GiB allowed; split the site into smaller missions"
        )
    u, v, c = net._arrays
    if stretch is None:
        stretch = SPANNER_STRETCH if len(u) >= SPANNER_MIN_EDGES and net.stretch == 1.0 else 1.0
    if stretch < 1.0:
        raise PlannerError(f"stretch {stretch} is below 1; distances can only be exact (1) or bounded above")
    ids = np.arange(len(u), dtype=np.int64)
    keep = u != v
    if stretch > 1.0:
        from planner.spanner import spanner_edges  # numba: compiled on the first site-scale network

        keep &= spanner_edges(n, u, v, c, stretch)
    u, v, c, ids = u[keep], v[keep], c[keep], ids[keep]
    lo = np.minimum(u, v)
    hi = np.maximum(u, v)
    keys = lo * n + hi
    # cheapest edge per pair, lowest id on ties (lexsort: last key is primary)
    order = np.lexsort((ids, c, keys))
    keys_s = keys[order]
    first = np.ones(len(keys_s), dtype=bool)
    first[1:] = keys_s[1:] != keys_s[:-1]
    sel = order[first]
    pair_keys = keys[sel]
    pair_edge = ids[sel]
    # both directions stored, searched as directed: measured 35 % faster than
    # csgraph's directed=False, which walks the matrix and its transpose
    rows = np.concatenate([lo[sel], hi[sel]])
    cols = np.concatenate([hi[sel], lo[sel]])
    mat = csr_matrix((np.concatenate([c[sel], c[sel]]), (rows, cols)), shape=(n, n))
    if len(sel):
        # Dijkstra costs ~ n*m, Floyd-Warshall ~ n^3 with a smaller constant:
        # measured here FW wins above m ~ n^2 / 8 (1500 vertices, 1e6 edges: 2.1 s vs 7.3 s)
        method = "FW" if len(sel) > n * n / 8 else "D"
        if method == "D" and n >= COMPILED_DIJKSTRA_MIN:
            dist, pred = _compiled_all_pairs(mat)
        else:
            dist, pred = shortest_path(mat, method=method, directed=True, return_predecessors=True)
    else:
        dist = np.full((n, n), np.inf)
        np.fill_diagonal(dist, 0.0)
        pred = np.full((n, n), -9999, dtype=np.int32)
    return ShortestPaths(net, np.ascontiguousarray(dist), pred, pair_keys, pair_edge, float(stretch) * net.stretch)


def _compiled_all_pairs(mat: csr_matrix) -> tuple[np.ndarray, np.ndarray]:
    """All-pairs Dijkstra of ``mat`` (directed CSR, both directions stored) on every core:
    the same distances as ``scipy.sparse.csgraph.shortest_path`` (predecessors may differ on ties)."""
    from planner.site_kernels import dijkstra_rows, on_every_core  # numba: loaded only for networks that need it

    n = mat.shape[0]
    indptr = mat.indptr.astype(np.int64)
    indices = mat.indices.astype(np.int32)
    data = np.ascontiguousarray(mat.data, dtype=np.float64)
    dist = np.empty((n, n))
    pred = np.empty((n, n), dtype=np.int32)
    blocks = [(s, min(n, s + _ROW_BLOCK)) for s in range(0, n, _ROW_BLOCK)]
    on_every_core(lambda b: dijkstra_rows(indptr, indices, data, b[0], b[1], dist, pred), blocks)
    return dist, pred
