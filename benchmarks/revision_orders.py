"""One loss at k robots, in-process, from the core's revision to the agents' TourReports (issue 12).

    python -m benchmarks.revision_orders [--mission missions/field-120.toml] [--robots 100] [--fail r8@0.4]

Runs ``planner.simulate`` (the mission core with a discrete-event clock) up to the loss and
takes the revision's core step and its orders; then, CPU time of this process
(``time.process_time``; the machine is shared): the core step (revision + orders), encoding the
assignments (the supervisor's publish path, Zenoh aside), and each survivor's
``Agent.on_assignment`` of its decoded assignment (its walk built and its TourReport made),
split into agents that route their group and agents given their walk (keep-or-revise).
The agents here are fresh (they drive from the depot to their start first): an upper bound on
what a running agent does.  Prints figures, asserts nothing.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from agents.agent import Agent, AgentConfig  # noqa: E402
from executive.cli_simulate import parse_events  # noqa: E402
from executive.messages import GraphMessage, assignment_message, decode, encode  # noqa: E402
from planner import mission_core as core  # noqa: E402
from planner.graph import build_graph  # noqa: E402
from planner.krpp import solve  # noqa: E402
from planner.mission import load  # noqa: E402
from planner.network import network_from_graph, shortest_paths  # noqa: E402
from planner.simulate import simulate  # noqa: E402


class _Member(Agent):
    """An agent whose graph was checked once for all (as a fleet's members)."""

    def _digest_ok(self, msg) -> bool:
        return True


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mission", default=str(ROOT / "missions" / "field-120.toml"))
    ap.add_argument("--robots", type=int, default=100)
    ap.add_argument("--fail", default="r8@0.4", help="R@T as for simulate --fail")
    ap.add_argument("--method", default="improved")
    args = ap.parse_args()

    m = load(args.mission)
    graph = build_graph(m)
    net = network_from_graph(graph)
    sp = shortest_paths(net)
    plan = solve(net, sp, args.robots, method=args.method)
    events = parse_events(plan.max_length / m.team.speed, fails=[args.fail])
    got = []

    def trace(state, event, nxt, actions):
        if not got and state is not None and any(isinstance(a, core.Publish) and a.order.active and a.order.plan_seq > 1
                                                 for a in actions):
            t0 = time.process_time()
            core.step(state, event)  # the same step again, timed
            got.append(((time.process_time() - t0) * 1000.0, nxt, [a.order for a in actions if isinstance(a, core.Publish)]))

    simulate(m, graph, net, sp, plan, events, method=args.method, trace=trace)
    if not got:
        print("no revision happened")
        return
    step_ms, state, orders = got[0]
    active = [o for o in orders if o.active]
    print(f"{m.name}, k = {args.robots}, --fail {args.fail} ({args.method}): revision step {step_ms:.1f} ms CPU, "
          f"{len(active)} orders ({sum(o.given is None for o in active)} to route, {sum(o.given is not None for o in active)} given)")
    t0 = time.process_time()
    wire = [encode(assignment_message(o)) for o in orders]
    print(f"  supervisor: encode {len(wire)} assignments {(time.process_time() - t0) * 1000.0:.1f} ms CPU, "
          f"{sum(map(len, wire)) / 1e6:.2f} MB")
    gm, _ = decode("graph", encode(GraphMessage(mission=m.name, digest=state.digest, speed=float(m.team.speed),
                                                graph=state.graph, objects=list(m.objects))))
    routed, given = [], []
    assert Agent(AgentConfig(robot="check")).set_graph(gm)
    for o, data in zip(orders, wire):
        if not o.active:
            continue
        agent = _Member(AgentConfig(robot=o.robot))
        agent.set_graph(gm)
        t0 = time.process_time()
        a, _ = decode("assign", data)
        agent.on_assignment(a)
        (given if o.given is not None else routed).append((time.process_time() - t0) * 1000.0)
    for label, ts in (("route their group", routed), ("given their walk", given)):
        if ts:
            print(f"  agents that {label}: {len(ts)}, {sum(ts):.1f} ms CPU in all, median {statistics.median(ts):.2f}, "
                  f"max {max(ts):.2f} ms (Assignment -> TourReport)")


if __name__ == "__main__":
    main()
