"""The routing chooses among alternative covers (planner.cover_choice, issue 10 What to build 4)."""

from __future__ import annotations

import random

import msgspec
import pytest

from planner import mission_core as core
from planner.cover_choice import CHOICE_MAX_OBJECTS, choose_cover, covers_to_try
from planner.cover_variants import COVER_VARIANTS
from planner.coverage import coverage
from planner.errors import PlannerError
from planner.events import Event
from planner.graph import build_graph
from planner.krpp import solve
from planner.mission import load
from planner.network import network_from_graph, shortest_paths
from planner.simulate import simulate
from tests.common import ROOT, circle, mission_from, random_mission

SPARSE = ROOT / "missions" / "sparse.toml"


def _solver(k):
    return lambda net, sp: solve(net, sp, k)


def _standard_plan(m, k):
    net = network_from_graph(build_graph(m))
    return solve(net, shortest_paths(net), k)


@pytest.mark.parametrize("seed", [2, 3])
def test_the_chosen_plan_is_the_shortest_of_the_covers_and_never_worse_than_the_standard(seed):
    """Dense fields where another cover wins (benchmarks/baselines.py): the kept plan is the
    shortest longest tour of those tried, no longer than the standard cover's, serves its own
    graph's required edges from the depot, and its graph inspects every boundary point."""
    m = random_mission(random.Random(seed), 12 + seed % 9, tight=True)
    c = choose_cover(m, covers_to_try(m, "improved"), _solver(3))
    lengths = {name: L for name, L in c.tried if L is not None}
    assert [name for name, _ in c.tried] == list(COVER_VARIANTS)
    assert c.plan.max_length == min(lengths.values()) == lengths[c.cover]
    assert c.plan.max_length <= _standard_plan(m, 3).max_length
    assert c.cover != "standard"  # on these two fields another cover is shorter (by 4-6%)
    assert c.graph == build_graph(m, cover=c.cover)  # what a replay of the recorded name rebuilds
    driven = {s.edge for t in c.plan.tours for s in t.steps}
    assert set(c.net.required) <= driven
    assert all(t.start == c.net.depot and t.end == c.net.depot for t in c.plan.tours)
    rep = coverage(m.objects, m.sensor, [c.graph.edges[e].waypoints for e in c.net.required])
    assert rep.overall_pct == pytest.approx(100.0) and not rep.intrusions


def test_covers_that_give_the_same_graph_are_planned_once_and_ties_keep_the_first():
    """A lone object: every cover is its whole S_min loop, so one graph, one plan, standard kept."""
    m = load(ROOT / "missions" / "lone.toml")
    plans = []

    def plan(net, sp):
        plans.append(net)
        return solve(net, sp, 2)

    c = choose_cover(m, covers_to_try(m, "improved"), plan)
    assert len(plans) == 1 and c.cover == "standard"
    assert [L is None for _, L in c.tried] == [False, True, True, True]


def test_which_covers_are_tried():
    small = load(SPARSE)
    assert covers_to_try(small, "improved") == tuple(COVER_VARIANTS)
    assert covers_to_try(small, "paper") == ("standard",)  # the paper's graph, exactly
    assert covers_to_try(small, "improved", "coarse") == ("coarse",)
    big = mission_from([circle(f"c{i}", (40.0 * i, 60.0), 4.0) for i in range(CHOICE_MAX_OBJECTS + 1)])
    assert covers_to_try(big, "improved") == ("standard",)  # one graph and one plan at site scale
    with pytest.raises(PlannerError, match="--cover 'nope': use best or one of standard, no-bridges, fine, coarse"):
        covers_to_try(small, "improved", "nope")
    with pytest.raises(PlannerError, match="paper's graph"):
        covers_to_try(small, "paper", "fine")


def test_the_core_builds_the_recorded_cover_and_a_log_without_one_is_the_standard():
    m = load(SPARSE)
    cfg = core.CoreConfig(robots=3, cover="fine")
    state, actions = core.start(core.Started(t=0.0, config=cfg, mission=m))
    assert state.graph == build_graph(m, cover="fine") != build_graph(m)
    assert {a.order.graph_digest for a in actions if isinstance(a, core.Publish)} == {core.graph_digest(state.graph)}
    # the supervisor hands in the chosen plan (solve() on that graph) instead of solving again:
    # the same orders as the core's own (what a replay of the log makes), no walk given
    again, same = core.start(core.Started(t=0.0, config=cfg, mission=m), graph=state.graph, net=state.net, sp=state.sp,
                             solved=solve(state.net, state.sp, 3))
    assert same == actions and all(a.order.given is None for a in same if isinstance(a, core.Publish))
    # a log written before covers were recorded decodes as the standard cover
    raw = msgspec.json.decode(msgspec.json.encode(core.CoreConfig(robots=3)))
    del raw["cover"]
    assert msgspec.convert(raw, core.CoreConfig).cover == "standard"
    with pytest.raises(msgspec.ValidationError):
        msgspec.convert({**raw, "cover": "nope"}, core.CoreConfig)


def test_a_simulated_mission_on_a_chosen_cover_replays_from_its_record():
    """simulate records the cover in Started as the supervisor does: replaying the trace through
    the core (as ``log check`` and a standby do) rebuilds that graph and gives the same actions."""
    m = load(SPARSE)
    c = choose_cover(m, covers_to_try(m, "improved"), _solver(3))
    assert c.cover != "standard"  # sparse at its team size: the fine cover (benchmarks/baselines.py)
    trace = []
    simulate(m, c.graph, c.net, c.sp, c.plan, [Event(60.0, "fail", robot="r2")],
             cover=c.cover, trace=lambda st, ev, nxt, acts: trace.append((ev, acts)))
    started = trace[0][0]
    assert isinstance(started, core.Started) and started.config.cover == c.cover
    replayed = list(core.replay([ev for ev, _ in trace]))
    assert replayed[0][1].graph == c.graph
    for (ev, acts), (ev2, _, acts2) in zip(trace[1:], replayed[1:]):
        assert ev2 == ev and acts2 == acts
