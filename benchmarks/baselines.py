"""Our longest tour against the obvious alternatives (issue 10 point 5), in one run.

Baselines, each at the same number of robots k:

- ``loops``: one S_min loop per object (the cheapest curve that inspects a lone
  convex object, Section II), the loops shared among the robots by OR-Tools
  min-max vehicle routing (global span cost, guided local search, a fixed
  search time per instance).  A robot enters a loop, drives all of it and
  leaves where it entered.  Two travel models between loops (and the depot):
  - ``blind``: the straight gap between the two loops, through objects if need
    be, and no care for where a loop is entered (optimistic for the baseline);
  - ``honest``: obstacle-avoiding shortest paths (the network of the
    subdivision graph: S_min loops plus every free chord between their
    vertices), routed by OR-Tools on the closest-vertex distances and then
    evaluated exactly with one entry = exit vertex per loop chosen by dynamic
    programming along each robot's sequence.
- ``sub``: the Easton & Burdick subdivision graph (``planner.subdivision``),
  planned with the same solver and method as ours.

Ours: the plan ``bcov-mission plan`` gives: ``planner.krpp.solve`` (method
"improved", its default search) on the cover graph of each cover
``planner.cover_choice`` tries, the shortest kept (on field-120, more than its
40 objects, the standard cover only); with ``--paper`` also the paper's graph
(``graph="paper"``).  Ratios < 1 mean ours is shorter.

Breakdown columns: ``req/lp`` our required length over the loops' total;
``ideal`` = 1 - (loops - required) / (k * blind), the ratio ours would reach if
the length the cover saves were shared evenly by the k robots and our travel
(depot trips and deadheading) were no longer than the blind baseline's
straight-line travel, which no obstacle-avoiding tour beats by much: where it is
above 0.9 the target needs travel shorter than the baseline's; ``dead`` and
``own`` split our longest tour into deadheading (depot trips included) and the
required length it serves; ``max/LB`` our longest tour over our lower bound; ``standard`` our longest tour on the standard
cover alone and ``cover`` the one the routing chose (``planner.cover_choice``).

Missions: every shipped ``missions/*.toml`` at its team size, field-120 at
k = 1..10 against the subdivision graph, and ``--fields`` seeded random dense
fields: ``tests.common.random_mission(Random(seed), n, tight=True)`` with
r_min 5, r_max 25 and 12-20 objects, where each object after the first is
placed 2*r_min*(1.03..1.15) from an earlier one (85% of them), so most gaps
sit just above the 2*r_min minimum and every r_max region overlaps several
others: one or a few inspection regions made of close clusters.

    python benchmarks/baselines.py [--fields 20] [--seconds 1.0] [--ks 1..10]
    python benchmarks/baselines.py --only dense,dense-s3 --no-sub --no-field120   # a quick subset
    python benchmarks/baselines.py --route-check 30 ...   # column ort: OR-Tools routing our graph, over ours

Needs the ``bench`` extra (``pip install -e '.[bench]'``: ortools).
"""

from __future__ import annotations

import argparse
import math
import random
import sys
import time
from pathlib import Path

import msgspec
import numpy as np
import shapely

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # this checkout's planner and tests, not an installed copy

from planner.geometry import offset_ring  # noqa: E402
from planner.cover_choice import choose_cover, covers_to_try  # noqa: E402
from planner.graph import build_graph  # noqa: E402
from planner.krpp import solve  # noqa: E402
from planner.mission import load  # noqa: E402
from planner.network import network_from_graph, shortest_paths  # noqa: E402
from planner.shapes import shapes_of  # noqa: E402
from planner.subdivision import subdivision_graph  # noqa: E402

from tests.common import SHIPPED_MISSIONS, random_mission  # noqa: E402

SCALE = 100.0
"""OR-Tools works on integers: lengths in 1/100 of a unit."""


def _plan(net, sp, k: int, budget: float | None):
    """``solve`` (method "improved"), its balance phase capped at ``budget`` seconds if given."""
    if budget is None:
        return solve(net, sp, k, method="improved")
    return solve(net, sp, k, method="improved", time_budget=budget, clock=time.perf_counter)


def _max_tour(net, sp, k: int, budget: float | None) -> float:
    return _plan(net, sp, k, budget).max_length


def _ours_plan(mission, k: int, budget: float | None, graph: str = "cover"):
    net = network_from_graph(build_graph(mission, graph=graph))
    return net, _plan(net, shortest_paths(net), k, budget)


def _ours(mission, k: int, budget: float | None, graph: str = "cover") -> float:
    return _ours_plan(mission, k, budget, graph)[1].max_length


def _breakdown(net, plan) -> tuple[float, float, float]:
    """Our plan's required length (all tours), and the longest tour's deadhead
    (its driven non-required or repeated length) and its required length."""
    required = float(sum(net.edges[e].cost for e in net.required))
    longest = max(plan.tours, key=lambda t: t.length)
    served: set[int] = set()
    own = 0.0
    for s in longest.steps:
        e = net.edges[s.edge]
        if e.required and s.edge not in served:
            served.add(s.edge)
            own += e.cost
    return required, longest.length - own, own


_SUB: dict[bytes, tuple] = {}


def _subdivision(mission):
    key = msgspec.json.encode(mission)
    if key not in _SUB:
        _SUB[key] = _build_subdivision(mission)
    return _SUB[key]


def _build_subdivision(mission):
    """The subdivision graph, network and shortest paths; its weeding distance (50)
    is doubled until the depot reaches every required edge (as benchmarks/planning.py)."""
    weed = 50.0
    while True:
        g = subdivision_graph(mission, weed=weed)
        net = network_from_graph(g)
        sp = shortest_paths(net)
        ends = [net.edges[e].u for e in net.required]
        if np.all(np.isfinite(sp.dist[net.depot, ends])) or weed >= 3200:
            return g, net, sp
        weed *= 2


def _min_max_routes(dist: np.ndarray, service: np.ndarray, k: int, seconds: float, *,
                    cap: float | None = None, alternatives=None) -> list[list[int]]:
    """OR-Tools min-max routing: node 0 is the depot, node i the i-th loop; the
    cost of arc i -> j is ``dist[i, j] + service[j]``.  Returns each robot's
    sequence of nodes (depot excluded).

    The span cost alone lets the first solution put every loop on one robot,
    which guided local search then takes long to undo; so each robot's length
    is also capped, at a balanced share first, the cap loosened until a
    solution is found (the span cost then lowers the longest route).  ``cap``: the first cap
    (default that share); ``alternatives``: as ``_min_max_try``."""
    if cap is None:
        cap = (service.sum() + dist[0].max() * 2.0 * k) / k
    while True:
        routes = _min_max_try(dist, service, k, seconds, cap, alternatives)
        if routes is not None:
            return routes
        cap *= 1.15


def _min_max_try(dist, service, k, seconds, cap, alternatives=None):
    """One OR-Tools run with each robot's length capped at ``cap``; ``alternatives``: groups of
    nodes of which exactly one is visited (the two directions of a required edge), else every node."""
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2

    n = len(dist)
    mgr = pywrapcp.RoutingIndexManager(n, k, 0)
    routing = pywrapcp.RoutingModel(mgr)
    cost = np.rint((dist + service[None, :]) * SCALE).astype(np.int64)
    np.fill_diagonal(cost, 0)
    table = cost.tolist()

    def transit(a: int, b: int) -> int:
        return table[mgr.IndexToNode(a)][mgr.IndexToNode(b)]

    cb = routing.RegisterTransitCallback(transit)
    routing.SetArcCostEvaluatorOfAllVehicles(cb)
    routing.AddDimension(cb, 0, int(cap * SCALE), True, "length")
    routing.GetDimensionOrDie("length").SetGlobalSpanCostCoefficient(100)
    for group in alternatives or ():
        routing.AddDisjunction([mgr.NodeToIndex(x) for x in group], 10**12, 1)
    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PARALLEL_CHEAPEST_INSERTION
    params.local_search_metaheuristic = routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    params.time_limit.FromMilliseconds(int(seconds * 1000))
    sol = routing.SolveWithParameters(params)
    if sol is None:
        return None
    routes = []
    for r in range(k):
        idx, seq = routing.Start(r), []
        while not routing.IsEnd(idx):
            node = mgr.IndexToNode(idx)
            if node:
                seq.append(node)
            idx = sol.Value(routing.NextVar(idx))
        routes.append(seq)
    return routes


def _route_check(net, sp, k: int, seconds: float, cap: float) -> float:
    """OR-Tools min-max routing of our graph's required edges (``--route-check``): node 2i + 1 drives
    required edge i from u to v, node 2i + 2 from v to u, exactly one of them is visited, travel is
    the network's shortest paths.  Its longest route against our plan's says how much the routing
    (Section IV) leaves on the table, apart from the cover."""
    req = list(net.required)
    starts = [net.depot] + [x for e in req for x in (net.edges[e].u, net.edges[e].v)]
    ends = [net.depot] + [x for e in req for x in (net.edges[e].v, net.edges[e].u)]
    service = np.array([0.0] + [net.edges[e].cost for e in req for _ in (0, 1)])
    dist = sp.dist[np.ix_(ends, starts)]
    pairs = [[2 * i + 1, 2 * i + 2] for i in range(len(req))]
    return _longest(_min_max_routes(dist, service, k, seconds, cap=cap, alternatives=pairs), dist, service)


def _longest(routes, dist: np.ndarray, service: np.ndarray) -> float:
    """The longest of the depot-to-depot routes (node sequences, depot 0 left out): service plus travel."""
    return max((sum(service[i] for i in seq) + sum(dist[a, b] for a, b in zip([0, *seq], [*seq, 0]))
                for seq in routes), default=0.0)


def _blind(mission, k: int, seconds: float) -> float:
    """Loops baseline with straight-gap travel: the OR-Tools objective itself."""
    shapes = shapes_of(list(mission.objects))
    rings = [shapely.LinearRing(offset_ring(s, mission.sensor.r_min)) for s in shapes]
    geoms = np.asarray([shapely.Point(mission.depot.position), *rings], dtype=object)
    dist = shapely.distance(geoms[:, None], geoms[None, :])
    service = np.array([0.0] + [r.length for r in rings])
    return _longest(_min_max_routes(dist, service, k, seconds), dist, service), float(service.sum())


def _honest(mission, k: int, seconds: float, sub) -> float:
    """Loops baseline with obstacle-avoiding travel, evaluated exactly (entry = exit per loop)."""
    g, net, sp = sub
    ids = [o.id for o in mission.objects]
    ring_v: dict[str, set[int]] = {i: set() for i in ids}
    loop_len = dict.fromkeys(ids, 0.0)
    for e in g.edges:
        if e.required:
            ring_v[e.objects[0]].update((e.u, e.v))
            loop_len[e.objects[0]] += e.cost
    verts = [np.array([net.depot])] + [np.array(sorted(ring_v[i])) for i in ids]
    n = len(verts)
    dist = np.zeros((n, n))
    for a in range(n):
        for b in range(a + 1, n):
            dist[a, b] = dist[b, a] = sp.dist[np.ix_(verts[a], verts[b])].min()
    service = np.array([0.0] + [loop_len[i] for i in ids])
    routes = _min_max_routes(dist, service, k, seconds)
    worst = 0.0
    for seq in routes:
        # best[v] = cheapest walk from the depot that has driven the loops so far and stands at v
        prev, best = verts[0], np.zeros(1)
        for node in seq:
            cur = verts[node]
            best = (best[:, None] + sp.dist[np.ix_(prev, cur)]).min(axis=0) + service[node]
            prev = cur
        worst = max(worst, float((best + sp.dist[prev, net.depot]).min()))
    return worst




def _fmt(x: float) -> str:
    return f"{x:8.1f}" if math.isfinite(x) else "     n/a"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fields", type=int, default=20, help="seeded random dense fields (seeds 0..N-1)")
    ap.add_argument("--seconds", type=float, default=1.0,
                    help="OR-Tools search time per instance of up to 40 objects, proportionally more above")
    ap.add_argument("--ks", default="1,2,3,4,5,6,7,8,9,10", help="k values for field-120 against the subdivision graph")
    ap.add_argument("--paper", action="store_true", help="also show the paper's graph (graph='paper')")
    ap.add_argument("--only", default="", help="comma-separated case names to run (e.g. dense,dense-s3); default all")
    ap.add_argument("--no-field120", action="store_true", help="skip the field-120 k=1..10 table")
    ap.add_argument("--no-sub", action="store_true", help="skip the subdivision-graph columns of the case table")
    ap.add_argument("--route-check", type=float, default=0.0, metavar="S",
                    help="also route our graph's required edges with OR-Tools for S seconds per case (column 'ort': "
                         "its longest route / ours; below 1 is what our routing leaves on the table)")
    ap.add_argument("--budget", type=float, default=5.0,
                    help="seconds of balance phase of the subdivision graph on missions of more than 50 objects "
                         "(default iterations on its ~1,700 required edges take minutes), and of both graphs in the "
                         "field-120 k = 1..10 table; ours in the case table is always the default plan")
    args = ap.parse_args(argv)
    t_start = time.perf_counter()
    only = {x for x in args.only.split(",") if x}
    cases = [(load(p), None) for p in SHIPPED_MISSIONS if not only or load(p).name in only]
    cases += [(random_mission(random.Random(s), 12 + s % 9, tight=True), s) for s in range(args.fields)
              if not only or f"dense-s{s}" in only]
    print("max tour of ours vs one S_min loop per object (OR-Tools min-max, "
          f"{args.seconds:g} s search per 40 objects) and vs the subdivision graph; ratio = ours / baseline")
    hdr = (f"{'mission':16} {'n':>4} {'k':>3} {'ours':>8} {'blind':>8} {'honest':>8} {'sub':>8} "
           f"{'/blind':>7} {'/honest':>7} {'/sub':>6} {'req/lp':>6} {'ideal':>6} {'dead':>7} {'own':>7} {'max/LB':>6} {'standard':>8} {'cover':>10}"
           + (f" {'paper':>8} {'p/blind':>7}" if args.paper else "") + (f" {'ort':>6}" if args.route_check else ""))
    print(hdr)
    print("-" * len(hdr))
    worst_blind, worst_sub, multi, met = 0.0, 0.0, 0, 0
    for mission, seed in cases:
        k = mission.team.robots
        name = mission.name if seed is None else f"dense-s{seed}"
        budget = args.budget if len(mission.objects) > 50 else None
        # what `bcov-mission plan` gives: the default search on each cover, the shortest kept
        choice = choose_cover(mission, covers_to_try(mission, "improved"), lambda n, p: solve(n, p, k, method="improved"))
        net, plan = choice.net, choice.plan
        ours = plan.max_length
        required, dead, own = _breakdown(net, plan)
        search = args.seconds * max(1.0, len(mission.objects) / 40.0)
        blind, loops = _blind(mission, k, search)
        if args.no_sub:
            honest = s = math.nan
        else:
            sub = _subdivision(mission)
            honest = _honest(mission, k, search, sub)
            s = _max_tour(sub[1], sub[2], k, budget)
        line = (f"{name:16} {len(mission.objects):4d} {k:3d} {_fmt(ours)} {_fmt(blind)} {_fmt(honest)} {_fmt(s)} "
                f"{ours / blind:7.3f} {ours / honest:7.3f} {ours / s:6.3f} {required / loops:6.3f} "
                f"{1.0 - (loops - required) / (k * blind):6.3f} "
                f"{_fmt(dead)[1:]} {_fmt(own)[1:]} {ours / plan.lower_bound:6.3f} {_fmt(choice.tried[0][1])} {choice.cover:>10}")
        if args.paper:
            p = _ours(mission, k, budget, "paper")
            line += f" {_fmt(p)} {p / blind:7.3f}"
        if args.route_check:
            line += f" {_route_check(net, choice.sp, k, args.route_check, ours * 1.02) / ours:6.3f}"
        print(line, flush=True)
        if len(mission.objects) > 1:
            multi += 1
            worst_blind = max(worst_blind, ours / blind)
            met += ours / blind <= 0.9
        if math.isfinite(s):
            worst_sub = max(worst_sub, ours / s)
    print(f"\nmulti-object cases: {multi}, {met} of them <= 0.9; worst ours/blind-loops {worst_blind:.3f} (target <= 0.9: "
          f"{'met' if worst_blind <= 0.9 else 'NOT met'})")
    field = ROOT / "missions" / "field-120.toml"
    if field.exists() and not args.no_field120:
        mission = load(field)
        sub = _subdivision(mission)
        print(f"\nfield-120 ({len(mission.objects)} objects): ours vs subdivision graph, method improved, "
              f"{args.budget:g} s balance phase each")
        print(f"{'k':>3} {'ours':>8} {'sub':>8} {'/sub':>6}")
        worst = 0.0
        for k in [int(x) for x in args.ks.split(",")]:
            ours, s = _ours(mission, k, args.budget), _max_tour(sub[1], sub[2], k, args.budget)
            worst = max(worst, ours / s)
            print(f"{k:3d} {_fmt(ours)} {_fmt(s)} {ours / s:6.3f}", flush=True)
        print(f"worst ours/sub {worst:.3f} (target <= 1: {'met' if worst <= 1.0 else 'NOT met'})")
    print(f"\ntotal {time.perf_counter() - t_start:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
