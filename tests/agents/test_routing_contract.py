"""Live equals plan (issue 11): what agents drive is what ``plan --json`` prints and what the
core predicts, bit for bit, for both methods (in-process: the wire messages go through JSON;
``tests/executive/test_start.py`` runs the same check through ``start --method paper --log``)."""

from __future__ import annotations

import pytest

from agents.agent import Agent, AgentConfig
from executive.cli_plan import plan_mission
from executive.messages import GraphMessage, assignment_message, decode, encode
from planner import mission_core as core
from planner.mission import load
from tests.executive.procs import MISSIONS


def _wire(channel, msg):
    out, reason = decode(channel, encode(msg))
    assert reason is None
    return out


def agent_tours(mission, k, method, cover="standard"):
    """TourReports of agents given the core's initial orders (graph and orders through JSON), on the
    cover the supervisor records (``CoreConfig.cover``: the one ``plan`` chose)."""
    config = core.CoreConfig(robots=k, method=method, cover=cover)
    state, actions = core.start(core.Started(t=0.0, config=config, mission=mission))
    gm = _wire("graph", GraphMessage(mission=mission.name, digest=state.digest, speed=1.0, graph=state.graph, objects=list(mission.objects)))
    reports = {}
    for a in actions:
        if isinstance(a, core.Publish):
            agent = Agent(AgentConfig(robot=a.order.robot))
            assert agent.set_graph(gm)
            assert agent.on_assignment(_wire("assign", assignment_message(a.order)))
            reports[a.order.robot] = [m for ch, m in agent.outbox if ch == "tour"][-1]
    return state, reports


@pytest.mark.parametrize("name", ["lone", "sparse", "dense"])
@pytest.mark.parametrize("method", ["paper", "improved"])
def test_agents_drive_the_planned_tours(name, method):
    mission = load(MISSIONS / f"{name}.toml")
    k = mission.team.robots
    choice, _ = plan_mission(mission, k, method)
    plan = choice.plan
    state, reports = agent_tours(mission, k, method, choice.cover)
    assert sorted(reports) == [f"r{i + 1}" for i in range(k)]
    for i, tour in enumerate(plan.tours):
        rep = reports[f"r{i + 1}"]
        assert rep.length == pytest.approx(tour.length, rel=1e-9, abs=1e-9)
        assert rep.edges == [s.edge for s in tour.steps]
        # and the core's prediction, which a mismatching TourReport would contradict (tour_mismatch)
        _, acts = core.step(state, core.Routed(t=0.1, robot=rep.robot, plan_seq=rep.plan_seq, start=rep.start, end=rep.end,
                                               edges=tuple(rep.edges), vertices=tuple(rep.vertices), length=rep.length))
        assert not [x for x in acts if isinstance(x, core.Emit) and x.kind == "tour_mismatch"]


def test_a_tour_that_differs_from_the_prediction_is_an_event():
    mission = load(MISSIONS / "lone.toml")
    state, reports = agent_tours(mission, 2, "paper")
    rep = reports["r1"]
    _, acts = core.step(state, core.Routed(t=0.1, robot="r1", plan_seq=1, start=rep.start, end=rep.end, edges=tuple(rep.edges),
                                           vertices=tuple(rep.vertices), length=rep.length + 1e-7))
    assert [x.kind for x in acts if isinstance(x, core.Emit)] == ["tour_mismatch"]
