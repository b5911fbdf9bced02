"""The routing network of Section IV and its all-pairs shortest paths."""

from __future__ import annotations

import random

import networkx as nx
import pytest

from planner.errors import PlannerError
from planner.network import make_network, shortest_paths


def _random(seed, n=30, m=80):
    rng = random.Random(seed)
    edges = [(i, rng.randrange(i), rng.uniform(0.5, 10), rng.random() < 0.5) for i in range(1, n)]
    edges += [(rng.randrange(n), rng.randrange(n), rng.uniform(0.0, 10), rng.random() < 0.5) for _ in range(m)]
    return make_network(n, edges, 0)


@pytest.mark.parametrize("seed,m", [(0, 80), (1, 80), (2, 80), (3, 400), (4, 900)])
def test_distances_and_paths_match_networkx(seed, m):
    # m = 80: sparse (Dijkstra); 400, 900 on 30 vertices: dense (Floyd-Warshall)
    net = _random(seed, m=m)
    sp = shortest_paths(net)
    g = nx.MultiGraph()
    for e in net.edges:
        g.add_edge(e.u, e.v, weight=e.cost)
    ref = dict(nx.all_pairs_dijkstra_path_length(g))
    rng = random.Random(seed)
    for _ in range(60):
        a, b = rng.randrange(net.n_vertices), rng.randrange(net.n_vertices)
        assert sp.distance(a, b) == pytest.approx(ref[a][b])
        path = sp.path_edges(a, b)
        cur = a
        for eid, x, y in path:
            e = net.edges[eid]
            assert x == cur and {x, y} == {e.u, e.v}
            cur = y
        assert cur == b
        assert sum(net.edges[eid].cost for eid, _, _ in path) == pytest.approx(ref[a][b])


def test_cheapest_parallel_edge_is_used_and_zero_costs_count():
    net = make_network(3, [(0, 1, 5.0, True), (1, 0, 2.0, True), (1, 2, 0.0, False), (2, 2, 0.0, True)], 0)
    sp = shortest_paths(net)
    assert sp.path_edges(0, 2) == [(1, 0, 1), (2, 1, 2)]
    assert sp.distance(0, 2) == 2.0
    assert net.required == (0, 1, 3)


def test_unreachable_is_inf_and_path_raises():
    net = make_network(4, [(0, 1, 1.0, True), (2, 3, 1.0, True)], 0)
    sp = shortest_paths(net)
    assert sp.distance(0, 3) == float("inf")
    with pytest.raises(PlannerError, match="unreachable"):
        sp.path_edges(0, 3)


def test_invalid_networks_rejected():
    with pytest.raises(PlannerError, match="endpoint outside"):
        make_network(2, [(0, 2, 1.0, True)], 0)
    with pytest.raises(PlannerError, match="cost"):
        make_network(2, [(0, 1, -1.0, True)], 0)
    with pytest.raises(PlannerError, match="depot"):
        make_network(2, [(0, 1, 1.0, True)], 5)
    big = make_network(10**6, [(0, 1, 1.0, True)], 0)  # no vertex limit on the network itself
    with pytest.raises(PlannerError, match=r"network has 1000000 vertices: .* table needs 11175\.9 GiB, more than the 6\.0 GiB"):
        shortest_paths(big)  # n^2 table: refused before allocating it
    with pytest.raises(PlannerError, match=r"needs 0\.0 GiB, more than the 0\.0 GiB allowed"):
        shortest_paths(_random(0), max_bytes=10)


def test_dist_is_read_only():
    sp = shortest_paths(_random(0))
    with pytest.raises(ValueError):
        sp.dist[0, 1] = 0.0


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_compiled_dijkstra_matches_scipy_and_networkx(seed, monkeypatch):
    """The numba all-pairs Dijkstra of large networks (``COMPILED_DIJKSTRA_MIN``, forced
    low here, blocks of a few rows so several threads share the table): the same
    distances as scipy's, and paths that are real walks of that length."""
    import numpy as np

    import planner.network as network

    rng = random.Random(seed)
    n = 60
    # two components (the last 10 vertices apart), parallel edges, zero costs, self-loops
    edges = [(i, rng.randrange(i), rng.uniform(0.5, 10), False) for i in range(1, 50)]
    edges += [(i, rng.randrange(50, i), rng.uniform(0.5, 10), False) for i in range(51, n)]
    edges += [(a, b, rng.choice([0.0, rng.uniform(0, 10)]), rng.random() < 0.3)
              for a, b in ((rng.randrange(50), rng.randrange(50)) for _ in range(150))]
    net = make_network(n, edges, 0)
    ref = shortest_paths(net)
    monkeypatch.setattr(network, "COMPILED_DIJKSTRA_MIN", 0)
    monkeypatch.setattr(network, "_ROW_BLOCK", 7)
    sp = shortest_paths(net)
    assert np.array_equal(np.isinf(sp.dist), np.isinf(ref.dist))
    fin = np.isfinite(ref.dist)
    assert np.allclose(sp.dist[fin], ref.dist[fin], rtol=1e-12, atol=1e-12)
    g = nx.MultiGraph()
    g.add_nodes_from(range(n))
    for e in net.edges:
        g.add_edge(e.u, e.v, weight=e.cost)
    nxd = dict(nx.all_pairs_dijkstra_path_length(g))
    for a in range(0, n, 3):
        for b in range(n):
            if b not in nxd[a]:
                assert not fin[a, b]
                continue
            assert sp.distance(a, b) == pytest.approx(nxd[a][b], abs=1e-9)
            total, cur = 0.0, a
            for eid, x, y in sp.path_edges(a, b):
                e = net.edges[eid]
                assert x == cur and {x, y} == {e.u, e.v}
                total, cur = total + e.cost, y
            assert cur == b and total == pytest.approx(sp.distance(a, b), abs=1e-9)
