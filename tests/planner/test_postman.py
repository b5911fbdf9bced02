"""Section IV-A.3: Edmonds-Johnson postman tours, exact matching, Euler circuits."""

from __future__ import annotations

import random

import numpy as np
import pytest

from planner.errors import PlannerError
from planner.network import make_network, shortest_paths
from planner.postman import euler_circuit, min_weight_perfect_matching, odd_vertices, postman_tour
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
    # the large-instance fallback is a perfect matching, never below the optimum
    fb = min_weight_perfect_matching(sp, vs, exact_limit=0)
    assert sorted(x for p in fb for x in p) == sorted(vs)
    assert sum(sp.dist[a, b] for a, b in fb) >= got - 1e-9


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
