"""Section IV-A.4: shortcut deadheading runs and finish at the end vertex."""

from __future__ import annotations

import random

import pytest

from planner.network import make_network, shortest_paths
from planner.refine import refine
from planner.tour import Step, tour_from_steps, tour_problems
from tests.planner.krpp_support import random_network


def test_retraced_sequence_is_shortcut():
    # triangle 0-1 (1), 1-2 (1), 0-2 (1.5); required: only 0-1.  Walk 0-1-2-0 wastes 2.5 - 1 = 1.5
    net = make_network(3, [(0, 1, 1.0, True), (1, 2, 1.0, False), (2, 0, 1.5, False)], 0)
    sp = shortest_paths(net)
    walk = tour_from_steps(net, 0, 0, [Step(0, 0, 1), Step(1, 1, 2), Step(2, 2, 0)])
    out = refine(net, sp, walk, [0], 0)
    assert tour_problems(net, out) == []
    assert out.length == pytest.approx(2.0)  # serve 0->1, back 1->0


@pytest.mark.parametrize("seed", range(5))
def test_refine_never_longer_serves_all_and_ends_at_end(seed):
    rng = random.Random(1000 + seed)
    n = 12
    net = random_network(seed, n, 10, p_req=0.5, max_cost=9)
    sp = shortest_paths(net)
    from planner.postman import postman_tour

    walk = postman_tour(net, sp, list(range(len(net.edges))), 0)
    req = list(net.required)
    end = rng.randrange(n)
    out = refine(net, sp, walk, req, end)
    assert tour_problems(net, out) == []
    assert out.start == 0 and out.end == end
    assert set(req) <= {s.edge for s in out.steps}
    assert out.length <= walk.length + sp.distance(0, end) + 1e-9


@pytest.mark.parametrize("seed", range(5))
def test_deadheading_is_shortest_and_tail_goes_straight_to_end(seed):
    """After refine every run between two services, and the run after the last one, is a shortest path."""
    rng = random.Random(1050 + seed)
    n = 12
    net = random_network(50 + seed, n, 12, p_req=0.4, max_cost=9)
    sp = shortest_paths(net)
    from planner.postman import postman_tour

    walk = postman_tour(net, sp, list(range(len(net.edges))), 0)
    req = set(net.required)
    end = rng.randrange(n)
    out = refine(net, sp, walk, req, end)
    need = set(req)
    cur, run = out.start, 0.0
    for s in out.steps:
        if s.edge in need:
            need.discard(s.edge)
            assert run == pytest.approx(sp.distance(cur, s.start))
            cur, run = s.end, 0.0
        else:
            run += net.edges[s.edge].cost
    assert not need
    assert run == pytest.approx(sp.distance(cur, end)), "after the last required edge: shortest path to end"
