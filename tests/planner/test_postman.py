"""Section IV-A.3: Edmonds-Johnson postman tours, exact matching, Euler circuits."""

from __future__ import annotations

import random

import networkx as nx
import numpy as np
import pytest

from planner.errors import PlannerError
from planner.network import make_network, shortest_paths
from planner.postman import euler_circuit, matching_pairs, min_weight_perfect_matching, odd_vertices, postman_tour
from planner.tour import tour_problems
from tests.planner.krpp_support import cpp_networkx, random_network


def _random_net(seed: int, n: int = 9, extra: int = 8):
    return random_network(seed, n, extra)  # every edge required; parallels and self-loops allowed


def _brute_matching(d: np.ndarray, vs: list[int]) -> float:
    if not vs:
        return 0.0
    a, rest = vs[0], vs[1:]
    return min(d[a, b] + _brute_matching(d, rest[:i] + rest[i + 1 :]) for i, b in enumerate(rest))


@pytest.mark.parametrize("seed", range(6))
def test_matching_is_minimum_and_perfect(seed):
    net = _random_net(seed)
    sp = shortest_paths(net)
    rng = random.Random(seed)
    vs = rng.sample(range(net.n_vertices), 8)
    pairs = min_weight_perfect_matching(sp, vs)
    assert sorted(x for p in pairs for x in p) == sorted(vs)
    got = sum(sp.dist[a, b] for a, b in pairs)
    assert got == pytest.approx(_brute_matching(sp.dist, vs))


def test_odd_count_matching_rejected():
    net = _random_net(0)
    with pytest.raises(PlannerError, match="odd number"):
        min_weight_perfect_matching(shortest_paths(net), [0, 1, 2])


@pytest.mark.parametrize("seed", range(5))
def test_postman_tour_is_closed_walk_covering_every_edge(seed):
    net = _random_net(seed)
    sp = shortest_paths(net)
    edges = list(range(len(net.edges)))
    start = seed % net.n_vertices
    tour = postman_tour(net, sp, edges, start)
    assert tour_problems(net, tour) == []
    assert tour.start == tour.end == start
    driven = [s.edge for s in tour.steps]
    for e in edges:
        assert e in driven
    opt = cpp_networkx(net)  # Edmonds-Johnson optimum computed independently with networkx
    assert tour.length == pytest.approx(opt)


def test_euler_circuit_tracks_parallel_copies():
    net = make_network(2, [(0, 1, 1.0, True), (0, 1, 2.0, True), (0, 1, 3.0, True), (1, 0, 4.0, True)], 0)
    steps = euler_circuit(net, [0, 1, 2, 3], 0)
    assert sorted(s.edge for s in steps) == [0, 1, 2, 3]
    assert steps[0].start == 0 and steps[-1].end == 0
    for a, b in zip(steps, steps[1:]):
        assert a.end == b.start


def test_euler_circuit_rejects_odd_and_disconnected():
    net = make_network(4, [(0, 1, 1.0, True), (2, 3, 1.0, True)], 0)
    with pytest.raises(PlannerError, match="odd degree"):
        euler_circuit(net, [0], 0)
    with pytest.raises(PlannerError, match="not connected"):
        euler_circuit(net, [0, 0, 1, 1], 0)


def test_odd_vertices_counts_self_loop_twice():
    net = make_network(2, [(0, 0, 5.0, True), (0, 1, 1.0, True)], 0)
    assert odd_vertices(net, [0, 1]) == [0, 1]
    assert odd_vertices(net, [0]) == []


def _nx_matching_cost(d: np.ndarray) -> float:
    g = nx.Graph()
    n = len(d)
    for i in range(n):
        for j in range(i + 1, n):
            if np.isfinite(d[i, j]):
                g.add_edge(i, j, weight=float(d[i, j]))
    m = nx.min_weight_matching(g)
    assert 2 * len(m) == n
    return float(sum(d[a, b] for a, b in m))


def _random_metric(rng: np.random.Generator, n: int, kind: str) -> np.ndarray:
    if kind == "ties":  # small integer grid: many equal distances and coincident points (zeros)
        p = rng.integers(0, 4, size=(n, 2)).astype(float)
        return np.abs(p[:, None] - p[None]).sum(-1)
    p = rng.random((n, 2)) * 100.0
    d = np.sqrt(((p[:, None] - p[None]) ** 2).sum(-1))
    if kind == "blocks":  # two components with an even number of vertices each: cross pairs unreachable
        half = 2 * (n // 4)
        d[:half, half:] = d[half:, :half] = np.inf
    return d


@pytest.mark.parametrize("kind", ["euclid", "ties", "blocks"])
@pytest.mark.parametrize("seed", range(4))
def test_exact_matching_equals_networkx(kind, seed):
    rng = np.random.default_rng(seed)
    for n in (4, 10, 24, 40):
        d = _random_metric(rng, n, kind)
        pairs = matching_pairs(d)
        assert sorted(x for p in pairs for x in p) == list(range(n))
        got = float(sum(d[a, b] for a, b in pairs))
        assert got == pytest.approx(_nx_matching_cost(d), rel=1e-12, abs=1e-9)


def test_exact_matching_beyond_the_old_heuristic_limit():
    """At 200 vertices (the old code switched to a 2-opt heuristic above 60) the matching is exact."""
    rng = np.random.default_rng(5)
    d = _random_metric(rng, 200, "euclid")
    got = float(sum(d[a, b] for a, b in matching_pairs(d)))
    assert got == pytest.approx(_nx_matching_cost(d), rel=1e-12)


def test_unmatchable_components_rejected():
    d = np.array([[0, 1, np.inf], [1, 0, np.inf], [np.inf, np.inf, 0]])
    with pytest.raises(PlannerError, match="odd number"):
        matching_pairs(d)
    d4 = np.full((4, 4), np.inf)
    np.fill_diagonal(d4, 0)
    d4[0, 1] = d4[1, 0] = d4[1, 2] = d4[2, 1] = d4[0, 2] = d4[2, 0] = 1.0  # vertex 3 alone
    with pytest.raises(PlannerError, match="different connected components"):
        matching_pairs(d4)


@pytest.mark.parametrize("seed", range(5))
def test_postman_within_group_uses_only_group_edges(seed):
    """The paper's postman (Section IV-A.3) duplicates only edges of G_i, and is never shorter than through G."""
    net = random_network(seed, 12, 14, p_req=0.5)
    sp = shortest_paths(net)
    group = list(range(len(net.edges)))[: net.n_vertices - 1]  # the spanning tree: connected, holds the depot
    tour_g = postman_tour(net, sp, group, net.depot, within="group")
    tour_all = postman_tour(net, sp, group, net.depot, within="graph")
    assert tour_problems(net, tour_g) == []
    assert {s.edge for s in tour_g.steps} == set(group)
    assert tour_g.length >= tour_all.length - 1e-9
