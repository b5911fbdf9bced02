"""Tours as walks in the routing network (Section IV): the validity check everything else relies on."""

from __future__ import annotations

import pytest

from planner.network import make_network
from planner.tour import Step, Tour, tour_from_steps, tour_problems, tour_vertices

NET = make_network(3, [(0, 1, 1.0, True), (1, 2, 2.0, True), (2, 0, 3.0, False), (0, 1, 5.0, False)], 0)


def test_valid_walk_has_no_problems():
    t = tour_from_steps(NET, 0, 0, [Step(0, 0, 1), Step(1, 1, 2), Step(2, 2, 0)])
    assert tour_problems(NET, t) == [] and t.length == 6.0
    assert tour_vertices(t) == [0, 1, 2, 0]
    assert tour_problems(NET, Tour(1, 1, (), 0.0)) == []


@pytest.mark.parametrize(
    "tour,match",
    [
        (Tour(0, 0, (Step(9, 0, 1),), 1.0), "does not exist"),
        (Tour(0, 1, (Step(1, 0, 1),), 2.0), "joins 1-2"),
        (Tour(0, 2, (Step(0, 0, 1), Step(2, 2, 0)), 4.0), "starts at 2 but the walk is at 1"),
        (Tour(0, 0, (Step(0, 0, 1),), 1.0), "ends at 1, not at end 0"),
        (Tour(0, 0, (Step(0, 0, 1), Step(0, 1, 0)), 7.0), "length 7.0 != sum of edge costs 2.0"),
        (Tour(0, 0, (Step(3, 0, 1), Step(0, 1, 0)), 2.0), "length 2.0 != sum"),  # parallel edge of cost 5
        (Tour(0, 2, (), 0.0), "empty tour with start != end"),
    ],
)
def test_each_defect_is_reported(tour, match):
    assert any(match in p for p in tour_problems(NET, tour)), tour_problems(NET, tour)
