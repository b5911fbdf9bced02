"""Section IV-A.2: MST connection of a group to the start vertex."""

from __future__ import annotations

import random

import pytest

from planner.connect import components, connect
from planner.network import make_network, shortest_paths


def _grid(n=6, seed=0):
    rng = random.Random(seed)
    edges = []
    for r in range(n):
        for c in range(n):
            if c + 1 < n:
                edges.append((r * n + c, r * n + c + 1, rng.randint(1, 9), True))
            if r + 1 < n:
                edges.append((r * n + c, (r + 1) * n + c, rng.randint(1, 9), True))
    return make_network(n * n, edges, 0)


@pytest.mark.parametrize("seed", range(5))
def test_connected_and_contains_group(seed):
    net = _grid(seed=seed)
    sp = shortest_paths(net)
    rng = random.Random(seed)
    group = rng.sample(range(len(net.edges)), 7)
    start = rng.randrange(net.n_vertices)
    out = connect(net, sp, group, start)
    assert out[: len(group)] == group
    comps = components(net, out, extra=[start])
    assert len(comps) == 1 and start in comps[0]


def test_mst_cost_on_a_line():
    # line 0-1-2-3-4-5, group = edges (0,1) and (4,5), start 5: connection is 1-2-3-4 (cost 3)
    net = make_network(6, [(i, i + 1, 1.0, True) for i in range(5)], 0)
    sp = shortest_paths(net)
    out = connect(net, sp, [0, 4], 5)
    assert sorted(out) == [0, 1, 2, 3, 4]
    assert connect(net, sp, [], 3) == []


@pytest.mark.parametrize("seed", range(5))
def test_connection_cost_is_the_mst_over_components(seed):
    """The added paths weigh exactly the MST of the complete component graph (networkx, independently)."""
    import itertools

    import networkx as nx

    net = _grid(seed=seed)
    sp = shortest_paths(net)
    rng = random.Random(100 + seed)
    group = rng.sample(range(len(net.edges)), 6)
    start = rng.randrange(net.n_vertices)
    out = connect(net, sp, group, start)
    added = sum(net.edges[e].cost for e in out[len(group):])
    g = nx.Graph()
    for e in net.edges:
        g.add_edge(e.u, e.v, weight=e.cost)
    d = dict(nx.all_pairs_dijkstra_path_length(g))
    h = nx.Graph()
    h.add_nodes_from(net.edges[e].u for e in group)
    h.add_edges_from((net.edges[e].u, net.edges[e].v) for e in group)
    h.add_node(start)
    comps = [sorted(c) for c in nx.connected_components(h)]
    cg = nx.Graph()
    cg.add_nodes_from(range(len(comps)))
    for i, j in itertools.combinations(range(len(comps)), 2):
        cg.add_edge(i, j, weight=min(d[a][b] for a in comps[i] for b in comps[j]))
    mst = nx.minimum_spanning_tree(cg).size(weight="weight")
    assert added == pytest.approx(mst)
