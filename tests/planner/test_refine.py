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


def test_paper_refine_replaces_retraced_sequences_only():
    """Section IV-A.4 as written: a run over edges already driven is shortcut; a first traversal of a
    non-required edge is kept even when a shorter path exists."""
    # square 0-1-2-3 of unit sides plus a long non-required chord 0-2 of cost 5 and a cheap 0-2 edge
    net = make_network(4, [(0, 1, 1, True), (1, 2, 1, False), (2, 3, 1, True), (3, 0, 1, False), (0, 2, 5, False)], 0)
    sp = shortest_paths(net)
    # 0 -1-> 1 -> 2 (serve e0, drive e1), then e4 back to 0 (first traversal: kept), then 0 -> 1 -> 2
    # again (retraced), serve e2 2->3, then 3->0
    steps = [Step(0, 0, 1), Step(1, 1, 2), Step(4, 2, 0), Step(0, 0, 1), Step(1, 1, 2), Step(2, 2, 3), Step(3, 3, 0)]
    tour = tour_from_steps(net, 0, 0, steps)
    paper = refine(net, sp, tour, [0, 2], 0, runs="retraced")
    assert tour_problems(net, paper) == []
    assert [s.edge for s in paper.steps] == [0, 1, 4, 0, 1, 2, 3]  # the retraced run 0-1-2 is already shortest
    full = refine(net, sp, tour, [0, 2], 0)
    assert tour_problems(net, full) == [] and full.length == 4  # deadhead 2 -> 0 -> 1 -> 2 shortcut away
    # a retraced run that is longer than the shortest path is replaced
    steps2 = [Step(0, 0, 1), Step(1, 1, 2), Step(1, 2, 1), Step(1, 1, 2), Step(2, 2, 3), Step(3, 3, 0)]
    p2 = refine(net, sp, tour_from_steps(net, 0, 0, steps2), [0, 2], 0, runs="retraced")
    assert [s.edge for s in p2.steps] == [0, 1, 2, 3]
