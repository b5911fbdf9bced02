"""Section IV-A.1: farthest-point partition of the required edges."""

from __future__ import annotations

import random

import numpy as np
import pytest

from planner.errors import PlannerError
from planner.network import make_network, shortest_paths
from planner.partition import depot_distances, edge_distances, partition


def _grid(n: int = 5, seed: int = 0):
    rng = random.Random(seed)
    idx = lambda r, c: r * n + c  # noqa: E731
    edges = []
    for r in range(n):
        for c in range(n):
            if c + 1 < n:
                edges.append((idx(r, c), idx(r, c + 1), rng.randint(1, 9), rng.random() < 0.7))
            if r + 1 < n:
                edges.append((idx(r, c), idx(r + 1, c), rng.randint(1, 9), rng.random() < 0.7))
    return make_network(n * n, edges, 0)


@pytest.mark.parametrize("k", [1, 2, 3, 5, 8])
def test_every_required_edge_in_exactly_one_group(k):
    net = _grid()
    sp = shortest_paths(net)
    groups = partition(net, sp, net.required, k)
    assert len(groups) == k
    flat = [e for g in groups for e in g]
    assert sorted(flat) == sorted(net.required)


def test_first_representative_is_farthest_and_others_nearest():
    net = _grid(seed=3)
    sp = shortest_paths(net)
    req = list(net.required)
    groups = partition(net, sp, req, 4)
    reps = [g[0] for g in groups]
    dd = depot_distances(net, sp, req, net.depot)
    assert dd[req.index(reps[0])] == dd.max()
    # f_2 maximises the distance to f_1 among the rest
    d1 = edge_distances(net, sp, req, [reps[0]])[:, 0]
    d1[req.index(reps[0])] = -1
    assert d1[req.index(reps[1])] == d1.max()
    # every edge is no closer to another representative than to its own
    dm = edge_distances(net, sp, req, reps)
    for gi, g in enumerate(groups):
        for e in g:
            row = dm[req.index(e)]
            assert row[gi] <= row.min() + 1e-9


def test_given_representatives_are_kept():
    net = _grid(seed=1)
    sp = shortest_paths(net)
    req = list(net.required)
    fixed = [None, req[3], None, req[0]]
    groups = partition(net, sp, req, 4, representatives=fixed)
    assert groups[1][0] == req[3] and groups[3][0] == req[0]
    assert sorted(e for g in groups for e in g) == sorted(req)
    assert len({g[0] for g in groups}) == 4


def test_more_groups_than_edges_gives_empty_groups():
    net = make_network(3, [(0, 1, 1.0, True), (1, 2, 1.0, True), (0, 2, 1.0, False)], 0)
    sp = shortest_paths(net)
    groups = partition(net, sp, net.required, 5)
    assert sorted(len(g) for g in groups) == [0, 0, 0, 1, 1]


def test_bad_arguments_rejected():
    net = _grid()
    sp = shortest_paths(net)
    req = list(net.required)
    nonreq = next(e.id for e in net.edges if not e.required)
    with pytest.raises(PlannerError, match="at least one robot"):
        partition(net, sp, req, 0)
    with pytest.raises(PlannerError, match="not among the required"):
        partition(net, sp, req, 2, representatives=[nonreq])
    with pytest.raises(PlannerError, match="two groups"):
        partition(net, sp, req, 2, representatives=[req[0], req[0]])
    assert np.isfinite(sp.dist).all()


@pytest.mark.parametrize("seed", range(3))
def test_each_next_representative_maximises_the_sum_of_distances(seed):
    """f_i, i >= 2, maximises the SUM (not the minimum) of its distances to f_1..f_{i-1}."""
    net = _grid(n=6, seed=seed)
    sp = shortest_paths(net)
    req = list(net.required)
    k = 6
    reps = [g[0] for g in partition(net, sp, req, k)]
    dm = edge_distances(net, sp, req, req)
    for i in range(1, k):
        score = dm[:, [req.index(r) for r in reps[:i]]].sum(axis=1)
        score[[req.index(r) for r in reps[:i]]] = -np.inf
        assert score[req.index(reps[i])] == pytest.approx(score.max()), i


def test_free_representatives_extend_the_given_ones():
    """With fixed representatives the free ones are chosen farthest-point from them (sum rule)."""
    net = _grid(n=6, seed=4)
    sp = shortest_paths(net)
    req = list(net.required)
    fixed = [None, req[5], None]
    reps = [g[0] for g in partition(net, sp, req, 3, representatives=fixed)]
    dm = edge_distances(net, sp, req, req)
    chosen = [req[5]]
    for i in (0, 2):
        score = dm[:, [req.index(r) for r in chosen]].sum(axis=1)
        score[[req.index(r) for r in chosen]] = -np.inf
        assert score[req.index(reps[i])] == pytest.approx(score.max()), i
        chosen.append(reps[i])


def test_distances_are_between_nearest_endpoints():
    """Checked against networkx Dijkstra: d(e, f) = min over endpoint pairs, d(depot, e) = min over endpoints."""
    import networkx as nx

    net = _grid(n=5, seed=2)
    sp = shortest_paths(net)
    g = nx.Graph()
    for e in net.edges:
        g.add_edge(e.u, e.v, weight=e.cost)
    d = dict(nx.all_pairs_dijkstra_path_length(g))
    req = list(net.required)
    dm = edge_distances(net, sp, req, req)
    dd = depot_distances(net, sp, req, net.depot)
    for i, a in enumerate(req):
        ea = net.edges[a]
        assert dd[i] == pytest.approx(min(d[net.depot][ea.u], d[net.depot][ea.v]))
        for j, b in enumerate(req):
            eb = net.edges[b]
            want = min(d[x][y] for x in (ea.u, ea.v) for y in (eb.u, eb.v))
            assert dm[i, j] == pytest.approx(want)
