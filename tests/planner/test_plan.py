"""Sound plans on inspection graphs (Sections III-IV): shipped missions and seeded random fields."""

from __future__ import annotations

import random
from pathlib import Path

import pytest

from planner.coverage import coverage
from planner.graph import build_graph
from planner.krpp import solve
from planner.mission import load
from planner.network import network_from_graph, shortest_paths
from planner.tour import tour_problems, tour_waypoints
from tests.common import random_mission

MISSIONS = Path(__file__).resolve().parents[2] / "missions"


def check_sound(mission, graph, plan, k):
    net = network_from_graph(graph)
    depot = net.depot
    assert len(plan.tours) == k
    flat = [e for g in plan.groups for e in g]
    assert sorted(flat) == sorted(net.required), "every required edge in exactly one group"
    paths = []
    for g, t in zip(plan.groups, plan.tours):
        assert tour_problems(net, t) == []
        assert t.start == t.end == depot, "closed walk from the depot"
        assert set(g) <= {s.edge for s in t.steps}, "every required edge of the group is driven"
        wp = tour_waypoints(graph, t)
        assert tuple(wp[0]) == tuple(mission.depot.position) and tuple(wp[-1]) == tuple(mission.depot.position)
        paths.append(wp)
    assert plan.max_length >= plan.lower_bound - 1e-9
    rep = coverage(mission.objects, mission.sensor, [p for p in paths if len(p) > 1])
    assert rep.overall_pct == pytest.approx(100.0, abs=1e-9), rep.per_object
    assert rep.intrusions == [], "no path enters an object"


@pytest.mark.parametrize("name,k", [("lone", 1), ("lone", 3), ("sparse", 1), ("sparse", 5), ("dense", 3), ("dense", 10)])
def test_shipped_missions_are_sound(name, k):
    mission = load(MISSIONS / f"{name}.toml")
    graph = build_graph(mission)
    net = network_from_graph(graph)
    sp = shortest_paths(net)
    paper = solve(net, sp, k, method="paper")
    check_sound(mission, graph, paper, k)
    improved = solve(net, sp, k, method="improved", iterations=10)
    check_sound(mission, graph, improved, k)
    assert improved.max_length <= paper.max_length + 1e-9


@pytest.mark.skipif(not (MISSIONS / "field-120.toml").exists(), reason="no large mission")
def test_largest_mission_paper_plan_is_sound():
    mission = load(MISSIONS / "field-120.toml")
    graph = build_graph(mission)
    net = network_from_graph(graph)
    plan = solve(net, shortest_paths(net), 10, method="paper")
    check_sound(mission, graph, plan, 10)


@pytest.mark.parametrize("seed", range(4))
def test_seeded_random_fields_are_sound(seed):
    rng = random.Random(seed)
    mission = random_mission(rng, rng.randint(3, 7), tight=seed % 2 == 1)
    graph = build_graph(mission)
    net = network_from_graph(graph)
    sp = shortest_paths(net)
    k = 1 + seed % 4
    check_sound(mission, graph, solve(net, sp, k, method="paper"), k)
    check_sound(mission, graph, solve(net, sp, k, method="improved", iterations=5, seed=seed), k)


def test_more_robots_than_required_edges_get_empty_tours():
    mission = load(MISSIONS / "lone.toml")
    graph = build_graph(mission)
    net = network_from_graph(graph)
    k = len(net.required) + 2
    plan = solve(net, shortest_paths(net), k)
    check_sound(mission, graph, plan, k)
    assert sum(1 for t in plan.tours if not t.steps) >= 2
