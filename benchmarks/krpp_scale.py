"""The kRPP solver at site scale (Section IV-A and the balance phase): time per
phase, longest tour against the lower bound, improved against paper.

Inputs are seeded random fields from ``missions/generate_field.py`` (the graph
is built here and, with ``--cache DIR``, kept as a network file so the solver
can be re-measured without rebuilding it) or CARP-like street grids
(``--grid SIDE``: SIDE x SIDE vertices, about half the streets required).  The
graph and shortest-path times are printed separately: they belong to the graph
phase, not to the solver.  Peak memory is the process's maximum RSS.

    python benchmarks/krpp_scale.py --objects 300 --robots 20
    python benchmarks/krpp_scale.py --objects 1000 --robots 100 --r-min 3 --r-max 15 --cache /tmp/bcov-cache
    python benchmarks/krpp_scale.py --grid 60 --robots 100 --methods improved
    python benchmarks/krpp_scale.py --mission missions/sparse.toml --robots 5 --repeats 7

Targets (issue 10): the solver part <= 35 s at 1,000 objects x 100 robots with
a longest tour <= 1.3x the lower bound; 300 x 20 <= 15 s in all.
"""

from __future__ import annotations

import argparse
import pickle
import resource
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from planner.krpp import solve  # noqa: E402
from planner.network import make_network, network_from_graph, shortest_paths  # noqa: E402

PHASES = ("partition", "connect", "postman", "refine", "lower_bound", "improve")


def _field_network(args) -> tuple[object, dict[str, float]]:
    key = f"field-{args.objects}-s{args.seed}-r{args.r_min:g}-{args.r_max:g}.pkl"
    cache = Path(args.cache) / key if args.cache else None
    if cache is not None and cache.exists():
        n, depot, edges = pickle.loads(cache.read_bytes())
        return make_network(n, edges, depot), {"graph (cached)": 0.0}
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "missions"))
    from generate_field import generate, to_toml

    from planner.graph import build_graph
    from planner.mission import loads

    objects = generate(args.seed, args.objects, args.r_min, args.r_max)
    mission = loads(to_toml(f"field-{args.objects}", objects, args.r_min, args.r_max, args.robots, 1.0, "benchmark"))
    t0 = time.perf_counter()
    graph = build_graph(mission)
    t1 = time.perf_counter()
    net = network_from_graph(graph)
    if cache is not None:
        cache.parent.mkdir(parents=True, exist_ok=True)
        cache.write_bytes(pickle.dumps((net.n_vertices, net.depot, [(e.u, e.v, e.cost, e.required) for e in net.edges])))
    return net, {"graph": (t1 - t0) * 1e3}


def _mission_network(path: str):
    from planner.graph import build_graph
    from planner.mission import load

    t0 = time.perf_counter()
    net = network_from_graph(build_graph(load(path)))
    return net, {"graph": (time.perf_counter() - t0) * 1e3}


def _grid_network(side: int, seed: int):
    import random

    rng = random.Random(seed)
    edges = []
    for y in range(side):
        for x in range(side):
            v = y * side + x
            if x + 1 < side:
                edges.append((v, v + 1, rng.uniform(5, 50), rng.random() < 0.5))
            if y + 1 < side:
                edges.append((v, v + side, rng.uniform(5, 50), rng.random() < 0.5))
    return make_network(side * side, edges, 0), {}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--objects", type=int, default=300)
    ap.add_argument("--grid", type=int, default=0, help="street grid of SIDE x SIDE vertices instead of a field")
    ap.add_argument("--mission", default="", help="a mission file instead of a generated field")
    ap.add_argument("--robots", type=int, default=20)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--r-min", type=float, default=5.0)
    ap.add_argument("--r-max", type=float, default=25.0)
    ap.add_argument("--methods", default="paper,improved")
    ap.add_argument("--budget", type=float, default=None, help="seconds for the balance phase (anytime)")
    ap.add_argument("--repeats", type=int, default=1, help="solve this many times; the median time is printed")
    ap.add_argument("--cache", default="", help="directory for the built network (fields only)")
    args = ap.parse_args(argv)

    if args.mission:
        net, pre = _mission_network(args.mission)
        what = args.mission
    elif args.grid:
        net, pre = _grid_network(args.grid, args.seed)
        what = f"grid {args.grid}x{args.grid}"
    else:
        net, pre = _field_network(args)
        what = f"field {args.objects} objects (seed {args.seed}, r_min {args.r_min:g}, r_max {args.r_max:g})"
    t0 = time.perf_counter()
    sp = shortest_paths(net)
    pre["shortest_paths"] = (time.perf_counter() - t0) * 1e3
    print(f"{what}: |V| = {net.n_vertices}, |E| = {len(net.edges)}, |E_R| = {len(net.required)}, k = {args.robots}")
    print("  " + ", ".join(f"{k} {v / 1e3:.1f} s" for k, v in pre.items()))
    results = {}
    for method in args.methods.split(","):
        times, plan = [], None
        for _ in range(max(1, args.repeats)):
            t0 = time.perf_counter()
            plan = solve(net, sp, args.robots, method=method, time_budget=args.budget if method == "improved" else None,
                         clock=time.perf_counter)
            times.append(time.perf_counter() - t0)
        assert plan is not None
        results[method] = plan
        sizes = sorted(len(g) for g in plan.groups)
        phases = ", ".join(f"{p} {plan.timings_ms.get(p, 0.0) / 1e3:.2f}" for p in PHASES)
        print(f"  {method:8s} solver {statistics.median(times):7.2f} s (median of {len(times)})  max tour {plan.max_length:10.1f}"
              f"  LB {plan.lower_bound:10.1f}  max/LB {plan.max_length / max(plan.lower_bound, 1e-12):5.3f}"
              f"  edges per robot {sizes[0]}..{sizes[-1]}")
        print(f"           phases (s): {phases}")
    if "paper" in results and "improved" in results:
        ok = results["improved"].max_length <= results["paper"].max_length + 1e-9
        print(f"  improved / paper max tour: {results['improved'].max_length / results['paper'].max_length:.3f}"
              f" ({'never longer: ok' if ok else 'LONGER THAN PAPER'})")
    print(f"  peak memory {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
