"""The 1 % spanner under site-scale shortest paths: d <= d_spanner <= stretch * d, real walks."""

from __future__ import annotations

import math
import random
from pathlib import Path

import networkx as nx
import numpy as np
import pytest

from planner.errors import PlannerError
from planner.graph import build_graph
from planner.mission import load
from planner.network import SPANNER_STRETCH, make_network, network_from_graph, shortest_paths
from planner.spanner import path_spanner_edges, spanner_edges

MISSIONS = Path(__file__).resolve().parents[2] / "missions"


def _geometric(seed: int, n: int = 90, blocked: float = 0.3):
    """Straight edges between random points (a share of the pairs 'blocked'),
    plus a spanning path of curved required edges costing more than their chord."""
    rng = random.Random(seed)
    pts = [(rng.uniform(0, 100), rng.uniform(0, 100)) for _ in range(n)]
    edges = [(i - 1, i, 1.3 * math.dist(pts[i - 1], pts[i]), True) for i in range(1, n)]
    edges += [(i, j, math.dist(pts[i], pts[j]), False)
              for i in range(n) for j in range(i + 1, n) if rng.random() > blocked]
    return make_network(n, edges, 0)


def _check_bound(net, stretch):
    exact = shortest_paths(net, stretch=1.0)
    approx = shortest_paths(net, stretch=stretch)
    assert exact.stretch == 1.0 and approx.stretch == stretch
    d, a = exact.dist, approx.dist
    assert np.array_equal(np.isinf(d), np.isinf(a))
    fin = np.isfinite(d)
    assert np.all(a[fin] >= d[fin] * (1 - 1e-12))
    assert np.all(a[fin] <= stretch * d[fin] * (1 + 1e-12))
    # paths follow real edges and dist is the sum of their costs
    rng = random.Random(len(net.edges))
    for _ in range(80):
        x, y = rng.randrange(net.n_vertices), rng.randrange(net.n_vertices)
        if not fin[x, y]:
            continue
        cur, total = x, 0.0
        for eid, p, q in approx.path_edges(x, y):
            e = net.edges[eid]
            assert p == cur and {p, q} == {e.u, e.v}
            cur, total = q, total + e.cost
        assert cur == y and total == pytest.approx(a[x, y], rel=1e-9, abs=1e-9)
    return d, a


@pytest.mark.parametrize("seed,stretch", [(0, 1.01), (1, 1.01), (2, 1.1), (3, 1.5)])
def test_spanner_distances_within_stretch_of_exact(seed, stretch):
    net = _geometric(seed)
    u, v, c = net._arrays
    keep = spanner_edges(net.n_vertices, u, v, c, stretch)
    assert 0 < keep.sum() < len(keep)  # it drops edges, so the bound is tested
    d, a = _check_bound(net, stretch)
    if stretch >= 1.1:
        assert np.any(a > d * (1 + 1e-9))  # and the bound is not trivially met


def test_every_dropped_edge_has_a_kept_two_hop_replacement():
    net = _geometric(5, n=60, blocked=0.2)
    u, v, c = net._arrays
    s = 1.05
    keep = spanner_edges(net.n_vertices, u, v, c, s)
    kept = np.full((net.n_vertices, net.n_vertices), np.inf)
    for x, y, w in zip(u[keep], v[keep], c[keep]):
        kept[x, y] = kept[y, x] = min(kept[x, y], w)
    for e in np.flatnonzero(~keep):
        x, y = int(u[e]), int(v[e])
        if x == y:
            continue
        best = min(kept[x, y], float(np.min(kept[x] + kept[:, y])))
        assert best <= s * c[e] * (1 + 1e-12), f"edge {e} dropped without a replacement"


def test_kept_network_stays_connected_and_parallel_duplicates_go():
    # a path 0-1-2 and a long parallel pair: the cheaper parallel edge is kept
    net = make_network(3, [(0, 1, 1.0, False), (1, 2, 1.0, False), (0, 2, 2.0, False),
                           (0, 1, 1.0, True), (2, 2, 0.5, False)], 0)
    u, v, c = net._arrays
    keep = spanner_edges(3, u, v, c, 1.01)
    assert keep.tolist() == [True, True, False, False, False]
    sp = shortest_paths(net, stretch=1.01)
    assert sp.distance(0, 2) == 2.0 and sp.cheapest_edge(0, 2) == -1


def test_small_networks_stay_exact_by_default_and_stretch_below_one_is_refused():
    net = _geometric(7, n=40)
    assert shortest_paths(net).stretch == 1.0
    with pytest.raises(PlannerError, match="stretch 0.9 is below 1"):
        shortest_paths(net, stretch=0.9)


@pytest.mark.parametrize("name", ["dense", "field-120"])
def test_spanner_bound_on_shipped_sites(name):
    net = network_from_graph(build_graph(load(MISSIONS / f"{name}.toml")))
    u, v, c = net._arrays
    assert spanner_edges(net.n_vertices, u, v, c, SPANNER_STRETCH).sum() < len(u)
    _check_bound(net, SPANNER_STRETCH)


def _geometric_xy(seed: int, n: int = 90, blocked: float = 0.3):
    """``_geometric`` with its points: curved required edges (1.3x their chord), straight free pairs."""
    rng = random.Random(seed)
    pts = [(rng.uniform(0, 100), rng.uniform(0, 100)) for _ in range(n)]
    net = _geometric(seed, n, blocked)
    return net, np.array(pts)


@pytest.mark.parametrize("seed,stretch", [(0, 1.01), (1, 1.01), (2, 1.1), (4, 1.5)])
def test_path_spanner_distances_within_stretch_of_networkx(seed, stretch):
    net, xy = _geometric_xy(seed)
    u, v, c = net._arrays
    req = np.array([e.required for e in net.edges])
    keep = path_spanner_edges(net.n_vertices, u, v, c, stretch, xy, req)
    assert keep[req].all() and 0 < keep.sum() < len(keep)
    full, thin = nx.Graph(), nx.Graph()
    full.add_nodes_from(range(net.n_vertices))
    thin.add_nodes_from(range(net.n_vertices))
    for e, k in zip(net.edges, keep):
        for g in (full, thin) if k else (full,):
            if not g.has_edge(e.u, e.v) or g[e.u][e.v]["weight"] > e.cost:
                g.add_edge(e.u, e.v, weight=e.cost)
    d = dict(nx.all_pairs_dijkstra_path_length(full))
    a = dict(nx.all_pairs_dijkstra_path_length(thin))
    ratios = [a[x][y] / d[x][y] for x in d for y in d[x] if x != y]
    assert len(ratios) == sum(len(a[x]) - 1 for x in a)  # same pairs reachable
    assert min(ratios) >= 1 - 1e-12 and max(ratios) <= stretch * (1 + 1e-12)
    if stretch >= 1.1:
        assert max(ratios) > 1 + 1e-9  # the bound is not met trivially
    # sparser than the two-hop rule, which it refines
    assert keep.sum() <= spanner_edges(net.n_vertices, u, v, c, stretch).sum()


def test_path_spanner_every_dropped_edge_has_a_kept_path_and_bad_positions_only_cost_edges():
    net, xy = _geometric_xy(5, n=60, blocked=0.2)
    u, v, c = net._arrays
    s = 1.05
    for pos in (xy, xy[::-1].copy()):  # wrong positions: the estimate is no bound, the result still holds
        keep = path_spanner_edges(net.n_vertices, u, v, c, s, pos)
        g = nx.Graph()
        g.add_nodes_from(range(net.n_vertices))
        for x, y, w in zip(u[keep], v[keep], c[keep]):
            if not g.has_edge(x, y) or g[x][y]["weight"] > w:
                g.add_edge(int(x), int(y), weight=float(w))
        for e in np.flatnonzero(~keep):
            assert nx.dijkstra_path_length(g, int(u[e]), int(v[e])) <= s * c[e] * (1 + 1e-12)


def test_site_scale_graph_is_a_spanner_of_the_complete_free_pair_graph(monkeypatch):
    """The graph's thinned connectivity (``CONNECT_SPANNER_MIN``, forced low here):
    same vertices and required edges, far fewer edges, every distance within
    ``stretch`` of the complete graph's, and shortest paths report that stretch."""
    import planner.graph as graph_mod

    mission = load(MISSIONS / "dense.toml")
    full = build_graph(mission)
    monkeypatch.setattr(graph_mod, "CONNECT_SPANNER_MIN", 0)
    thin = build_graph(mission)
    assert full.stretch == 1.0 and thin.stretch == SPANNER_STRETCH
    assert full.vertices == thin.vertices
    req = [e for e in full.edges if e.required]
    assert [e for e in thin.edges if e.required] == req
    assert len(thin.edges) < 0.5 * len(full.edges)
    ends = {(e.u, e.v) for e in full.edges if not e.required}
    assert all((e.u, e.v) in ends for e in thin.edges if not e.required)  # a subset of the free pairs
    exact = shortest_paths(network_from_graph(full))
    approx = shortest_paths(network_from_graph(thin))
    assert exact.stretch == 1.0 and approx.stretch == SPANNER_STRETCH
    d, a = exact.dist, approx.dist
    assert np.array_equal(np.isinf(d), np.isinf(a))
    fin = np.isfinite(d)
    assert np.all(a[fin] >= d[fin] * (1 - 1e-12)) and np.all(a[fin] <= SPANNER_STRETCH * d[fin] * (1 + 1e-12))


@pytest.mark.parametrize("batch", [1 << 40, 64, 7])
def test_path_spanner_is_the_sequential_greedy_whatever_the_batch(batch, monkeypatch):
    """Cheapest first, an edge is kept exactly when the edges kept before it hold no path
    within the stretch (checked here with networkx); the batches checked on every core
    (``planner.site_kernels``) keep that same set."""
    import planner.spanner as spanner_module

    monkeypatch.setattr(spanner_module, "PATH_BATCH", batch)
    net, xy = _geometric_xy(6, n=50, blocked=0.4)
    u, v, c = net._arrays
    req = np.array([e.required for e in net.edges])
    s = 1.05
    keep = path_spanner_edges(net.n_vertices, u, v, c, s, xy, req)
    g = nx.Graph()
    g.add_nodes_from(range(net.n_vertices))

    def add(e):
        if not g.has_edge(int(u[e]), int(v[e])) or g[int(u[e])][int(v[e])]["weight"] > c[e]:
            g.add_edge(int(u[e]), int(v[e]), weight=float(c[e]))

    for e in np.flatnonzero(req):
        add(e)
    for e in np.lexsort((np.arange(len(u)), c)):
        if req[e] or u[e] == v[e]:
            continue
        try:
            joined = nx.dijkstra_path_length(g, int(u[e]), int(v[e])) <= s * c[e]
        except nx.NetworkXNoPath:
            joined = False
        assert keep[e] == (not joined), (e, batch)
        if keep[e]:
            add(e)
