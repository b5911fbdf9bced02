"""Plan revision time (Section V) against initial planning time, on the paper-like
sparse mission.

    python -m benchmarks.revision [--runs N] [--mission FILE] [--robots K] [--progress F] [--methods paper,improved]

    e.g. the fleet case of issue 12: --mission missions/field-120.toml --robots 100 --runs 5

Initial planning = graph (Section III) + all-pairs shortest paths + kRPP solve
(Section IV).  One revision = ``planner.revision.revise`` at 40% of the plan
(one robot lost, or one robot added, or the centre objects ignored), reusing the
shortest paths.  Targets: median revision <= 50 ms and <= 1/3 of initial planning.
Times are CPU time of this process (``time.process_time``: the machine is shared).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from planner.graph import build_graph  # noqa: E402
from planner.krpp import solve  # noqa: E402
from planner.mission import load  # noqa: E402
from planner.network import network_from_graph, shortest_paths  # noqa: E402
from planner.revision import Changes, MissionState, TourProgress, initial_plan, revise  # noqa: E402


def _state_at(net, plan, names, frac):
    """Each robot ``frac`` of the way along its tour; the edges behind it inspected."""
    progress, inspected = {}, set()
    for name, t in zip(names, plan.tours):
        goal = frac * t.length
        done = 0.0
        j, f = len(t.steps), 0.0
        for i, s in enumerate(t.steps):
            c = net.edges[s.edge].cost
            if done + c > goal:
                j, f = i, (goal - done) / c if c > 0 else 0.0
                break
            done += c
            if net.edges[s.edge].required:
                inspected.add(s.edge)
        progress[name] = TourProgress(j, f)
    return MissionState(progress, frozenset(inspected))


def _median_ms(fn, runs):
    ts = []
    for _ in range(runs):
        t0 = time.process_time()
        fn()
        ts.append((time.process_time() - t0) * 1000.0)
    return statistics.median(ts), min(ts)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mission", default=str(ROOT / "missions" / "sparse.toml"))
    ap.add_argument("--robots", type=int, default=None)
    ap.add_argument("--runs", type=int, default=50)
    ap.add_argument("--progress", type=float, default=0.4, help="fraction of each tour driven before the change")
    ap.add_argument("--methods", default="paper,improved")
    args = ap.parse_args()

    mission = load(args.mission)
    k = args.robots or mission.team.robots
    names = [f"r{i + 1}" for i in range(k)]
    print(f"mission {mission.name}: {len(mission.objects)} objects, k = {k}, {args.runs} runs per figure "
          f"(median / best, CPU ms), changes at {args.progress:.0%} of each tour")

    for method in args.methods.split(","):
        plan_runs = max(3, args.runs // 10) if method == "improved" else args.runs

        def initial():
            g = build_graph(mission)
            n = network_from_graph(g)
            s = shortest_paths(n)
            return g, n, s, solve(n, s, k, method=method)

        init_med, init_best = _median_ms(initial, plan_runs)
        graph, net, sp, plan = initial()
        cur = initial_plan(names, plan.tours, plan.groups)
        state = _state_at(net, plan, names, args.progress)
        centre = frozenset(e.id for e in graph.edges if e.required and e.objects and all(o.startswith("centre") for o in e.objects))
        cases = {
            "robot lost": Changes(lost=frozenset({names[0]})),
            "robot added": Changes(added=(f"r{k + 1}",)),
        }
        if centre:
            cases["centre ignored"] = Changes(dropped=centre)
        print(f"\n[{method}] initial planning (graph + shortest paths + solve): {init_med:8.1f} median  {init_best:8.1f} best")
        worst = 0.0
        for label, ch in cases.items():
            med, best = _median_ms(lambda: revise(net, sp, cur, state, ch, method=method), args.runs)
            worst = max(worst, med)
            res = revise(net, sp, cur, state, ch, method=method)
            ratio = med / init_med if init_med > 0 else float("nan")
            print(f"  revision, {label:<15} {med:8.2f} median  {best:8.2f} best   = {ratio:6.3f} x initial   max remaining {res.max_length:8.1f}")
        ok50 = worst <= 50.0
        ok3 = worst <= init_med / 3.0
        print(f"  target: median <= 50 ms: {'PASS' if ok50 else 'FAIL'} ({worst:.2f} ms worst case);"
              f" <= 1/3 of initial ({init_med / 3.0:.1f} ms): {'PASS' if ok3 else 'FAIL'}")


if __name__ == "__main__":
    main()
