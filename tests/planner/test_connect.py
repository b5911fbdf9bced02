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
