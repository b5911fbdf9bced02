"""Section IV-A end to end: route(), solve() with both methods, the lower bound."""

from __future__ import annotations

import csv
import math
import itertools

import pytest

from planner.bounds import lower_bound
from planner.carp import load_carp
from planner.errors import PlannerError
from planner.krpp import route, route_paper, solve
from planner.network import make_network, shortest_paths
from planner.tour import tour_problems
from tests.common import SHARED, needs_shared
from tests.planner.krpp_support import cpp_networkx, grid_network, postman_networkx, random_network

CARP = SHARED / "benchmarks" / "carp"
needs_carp = needs_shared("benchmarks/carp")


def check_plan(net, plan, k, start=None):
    s = net.depot if start is None else start
    assert len(plan.groups) == len(plan.tours) == k
    flat = [e for g in plan.groups for e in g]
    assert sorted(flat) == sorted(net.required), "every required edge in exactly one group"
    for g, t in zip(plan.groups, plan.tours):
        assert tour_problems(net, t) == []
        assert t.start == t.end == s
        if t.steps:
            assert t.steps[0].start == s and t.steps[-1].end == s
        driven = {st.edge for st in t.steps}
        assert set(g) <= driven, "every required edge of a group is driven by its robot"
    assert plan.max_length == pytest.approx(max(t.length for t in plan.tours))
    assert plan.total_length == pytest.approx(sum(t.length for t in plan.tours))
    assert plan.max_length >= plan.lower_bound - 1e-9


HAND = {
    # name: (n, edges, depot, CPP optimum by hand)
    "triangle": (3, [(0, 1, 1, True), (1, 2, 2, True), (2, 0, 3, True)], 0, 6),
    "path": (3, [(0, 1, 1, True), (1, 2, 2, True)], 0, 6),
    "star": (4, [(0, 1, 1, True), (0, 2, 2, True), (0, 3, 3, True)], 0, 12),
    "parallel": (3, [(0, 1, 1, True), (0, 1, 3, True), (1, 2, 2, True)], 0, 8),
    "self-loop": (2, [(0, 0, 5, True), (0, 1, 1, True)], 0, 7),
    "path-from-middle": (3, [(0, 1, 1, True), (1, 2, 2, True)], 1, 6),
}


@pytest.mark.parametrize("name", sorted(HAND))
def test_k1_hand_made_graphs_are_optimal(name):
    n, edges, depot, opt = HAND[name]
    net = make_network(n, edges, depot)
    sp = shortest_paths(net)
    for method in ("paper", "improved"):
        plan = solve(net, sp, 1, method=method)
        check_plan(net, plan, 1)
        assert plan.max_length == pytest.approx(opt)
        assert plan.max_length == pytest.approx(cpp_networkx(net))
        assert plan.lower_bound == pytest.approx(opt)  # CPP / 1 is tight


def test_rural_postman_with_deadheading():
    # square 0-1-2-3-0 of unit edges, only 2-3 required: 0 -> 3 -> 2 -> 3 -> 0 or around: 4
    net = make_network(4, [(0, 1, 1, False), (1, 2, 1, False), (2, 3, 1, True), (3, 0, 1, False)], 0)
    sp = shortest_paths(net)
    plan = solve(net, sp, 1, method="paper")
    check_plan(net, plan, 1)
    assert plan.max_length == pytest.approx(4)
    assert plan.lower_bound <= 4


def _mmkcpp_instances() -> list[str]:
    if not CARP.is_dir():
        return []
    return [f"{d}/{p.stem}" for d in ("gdb", "val") for p in sorted((CARP / d).glob("*.dat"))]


@needs_carp
@pytest.mark.parametrize("name", _mmkcpp_instances())
def test_k1_equals_chinese_postman_optimum(name):
    """Every gdb and val instance (all edges required): k = 1 is the CPP optimum, both methods."""
    net = load_carp(CARP / f"{name}.dat").network
    assert len(net.required) == len(net.edges)
    sp = shortest_paths(net)
    opt = cpp_networkx(net)
    for method in ("paper", "improved"):
        plan = solve(net, sp, 1, method=method)
        check_plan(net, plan, 1)
        assert plan.max_length == pytest.approx(opt), method
        assert plan.lower_bound == pytest.approx(opt), method  # CPP / 1 is tight


EGL_NETWORKS = ["e1", "e2", "e3", "e4", "s1", "s2", "s3", "s4"]


@needs_carp
def test_egl_capacity_variants_share_their_network():
    """egl-X-A/B/C differ only in vehicle capacity, which the kRPP ignores: one check per network suffices."""
    for name in EGL_NETWORKS:
        a = load_carp(CARP / "egl" / f"egl-{name}-A.dat").network
        for v in "BC":
            assert load_carp(CARP / "egl" / f"egl-{name}-{v}.dat").network == a, (name, v)


@needs_carp
@pytest.mark.parametrize("name", EGL_NETWORKS)
def test_k1_egl_is_postman_optimum(name):
    """egl (77-140 vertices, 30-94 odd ones: beyond the old 60-vertex exact limit).  k = 1 is the
    Edmonds-Johnson optimum of the connected group: the Chinese-postman optimum when every edge is
    required (e4, s4); on the rural ones the postman step equals networkx's exact value."""
    from planner.connect import connect
    from planner.postman import postman_tour

    net = load_carp(CARP / "egl" / f"egl-{name}-A.dat").network
    sp = shortest_paths(net)
    multiset = connect(net, sp, list(net.required), net.depot)
    opt = postman_networkx(net, multiset)
    assert postman_tour(net, sp, multiset, net.depot).length == pytest.approx(opt)
    improved = solve(net, sp, 1, method="improved")
    check_plan(net, improved, 1)
    assert improved.max_length <= opt + 1e-9
    if len(net.required) == len(net.edges):  # then the multiset is every edge once and opt is the CPP optimum
        assert sorted(multiset) == list(range(len(net.edges)))
        assert improved.max_length == pytest.approx(opt)
        assert solve(net, sp, 1, method="paper").max_length == pytest.approx(opt)


def test_all_mmkcpp_instances_found():
    if CARP.is_dir():
        assert len(_mmkcpp_instances()) == 23 + 34  # gdb1-23, val1A-val10D


@needs_carp
@pytest.mark.parametrize("name,k", [("gdb/gdb1", 3), ("gdb/gdb8", 5), ("val/val6A", 4), ("gdb/gdb19", 2)])
def test_improved_never_worse_than_paper_and_valid(name, k):
    net = load_carp(CARP / f"{name}.dat").network
    sp = shortest_paths(net)
    paper = solve(net, sp, k, method="paper")
    improved = solve(net, sp, k, method="improved", iterations=15, seed=1)
    check_plan(net, paper, k)
    check_plan(net, improved, k)
    assert improved.max_length <= paper.max_length + 1e-9
    # an agent re-routing its group (decentralized) gets the planned tour back
    for g, t in zip(improved.groups, improved.tours):
        assert route(net, sp, g, net.depot, net.depot) == t
    for g, t in zip(paper.groups, paper.tours):
        assert route_paper(net, sp, g, net.depot, net.depot) == t
    # same seed, same plan
    again = solve(net, sp, k, method="improved", iterations=15, seed=1)
    assert again.groups == improved.groups


@needs_carp
def test_rural_instance_with_non_required_edges():
    net = load_carp(CARP / "egl" / "egl-e1-A.dat").network
    assert len(net.required) < len(net.edges)
    sp = shortest_paths(net)
    for k in (1, 3):
        check_plan(net, solve(net, sp, k, method="paper"), k)
    check_plan(net, solve(net, sp, 3, method="improved", iterations=5), 3)


@needs_carp
def test_lower_bound_never_exceeds_best_known():
    """A valid bound cannot exceed a published feasible max-tour length."""
    with open(CARP / "published_bounds.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    nets = {}
    checked = 0
    for r in rows:
        name = r["instance"]
        if name not in nets:
            folder = "gdb" if name.startswith("gdb") else "val"
            net = load_carp(CARP / folder / f"{name}.dat").network
            nets[name] = (net, shortest_paths(net))
        net, sp = nets[name]
        lb = lower_bound(net, sp, int(r["k"]))
        assert lb <= float(r["best_known_ub"]) + 1e-9, (name, r["k"])
        assert lb >= float(r["lb_trivial_computed"]) - 1e-9, (name, r["k"])
        checked += 1
    assert checked > 100


def test_more_robots_than_required_edges():
    net = make_network(3, [(0, 1, 2, True), (1, 2, 1, False), (0, 2, 2, False)], 0)
    sp = shortest_paths(net)
    for method in ("paper", "improved"):
        plan = solve(net, sp, 4, method=method)
        check_plan(net, plan, 4)
        assert sum(1 for t in plan.tours if not t.steps) == 3
        assert plan.max_length == pytest.approx(4)


def test_route_different_start_and_end():
    net = make_network(4, [(0, 1, 1, True), (1, 2, 1, False), (2, 3, 1, True), (3, 0, 5, False)], 0)
    sp = shortest_paths(net)
    for tour in (route(net, sp, [0, 2], 0, 3), route_paper(net, sp, [0, 2], 0, 3)):
        assert tour_problems(net, tour) == []
        assert tour.start == 0 and tour.end == 3
        assert {0, 2} <= {s.edge for s in tour.steps}
        assert tour.length == pytest.approx(3)  # 0-1, 1-2, 2-3
    idle = route(net, sp, [], 1, 3)
    assert idle.start == 1 and idle.end == 3 and idle.length == pytest.approx(2)


def test_bad_k_and_budget_rejected():
    net = make_network(2, [(0, 1, 1, True)], 0)
    sp = shortest_paths(net)
    with pytest.raises(PlannerError, match="at least 1"):
        solve(net, sp, 0)
    with pytest.raises(PlannerError, match="clock"):
        solve(net, sp, 2, time_budget=1.0)


def test_clock_fills_timings():
    net = make_network(3, [(0, 1, 1, True), (1, 2, 1, True), (2, 0, 1, True)], 0)
    sp = shortest_paths(net)
    ticks = iter(range(10_000))
    plan = solve(net, sp, 2, clock=lambda: float(next(ticks)))
    assert {"partition", "connect", "postman", "refine", "improve"} <= set(plan.timings_ms)
    assert solve(net, sp, 2).timings_ms == {}


def test_unreachable_required_edges_are_reported_not_raised():
    net = make_network(5, [(0, 1, 1, True), (1, 2, 1, True), (3, 4, 1, True)], 0)
    sp = shortest_paths(net)
    for method in ("paper", "improved"):
        plan = solve(net, sp, 2, method=method)
        assert plan.unreachable == (2,)
        assert sorted(e for g in plan.groups for e in g) == [0, 1]
        for t in plan.tours:
            assert tour_problems(net, t) == []


def _random_net(seed: int, n: int = 14, extra: int = 14, p_req: float = 0.7):
    return random_network(seed, n, extra, p_req=p_req, max_cost=30, depot=None)


@pytest.mark.parametrize("seed", range(8))
def test_random_networks_improved_valid_and_never_worse(seed):
    net = _random_net(seed)
    sp = shortest_paths(net)
    k = 2 + seed % 3
    paper = solve(net, sp, k, method="paper")
    improved = solve(net, sp, k, method="improved", iterations=3, seed=seed)
    check_plan(net, paper, k)
    check_plan(net, improved, k)
    assert improved.max_length <= paper.max_length + 1e-9


def test_improve_groups_with_different_starts():
    from planner.balance import improve

    net = _random_net(3, n=16, extra=20)
    sp = shortest_paths(net)
    req = list(net.required)
    groups = [req[0::3], req[1::3], req[2::3]]
    starts = [0, 5, 9]
    end = net.depot
    before = max(route(net, sp, g, s, end).length for g, s in zip(groups, starts))
    out = improve(net, sp, groups, starts, end, iterations=5)
    assert sorted(e for g in out for e in g) == sorted(req)
    tours = [route(net, sp, g, s, end) for g, s in zip(out, starts)]
    for t, s in zip(tours, starts):
        assert tour_problems(net, t) == [] and t.start == s and t.end == end
    assert max(t.length for t in tours) <= before + 1e-9


def test_improve_routed_tours_are_route_of_its_groups_and_place_extra_edges():
    """improve_routed's tours are exactly route() of its groups (a caller and an agent need not route
    them again); extra edges are served; deterministic."""
    from planner.balance import improve_routed

    net = _random_net(4, n=18, extra=22)
    sp = shortest_paths(net)
    req = list(net.required)
    loose = req[:5]
    groups = [req[5::3], req[6::3], req[7::3], []]
    starts = [0, 5, 9, net.depot]
    end = net.depot
    offsets = [3.0, 0.0, 7.5, 0.0]
    tours = [route(net, sp, g, s, end) for g, s in zip(groups, starts)]
    out, routed = improve_routed(net, sp, groups, starts, end, tours=tours, extra=loose, offsets=offsets, iterations=3)
    assert sorted(e for g in out for e in g) == sorted(req)
    for g, s, t in zip(out, starts, routed):
        assert t == route(net, sp, g, s, end)
        assert tour_problems(net, t) == [] and t.start == s and t.end == end
    again = improve_routed(net, sp, groups, starts, end, tours=tours, extra=loose, offsets=offsets, iterations=3)
    assert again == (out, routed)


def test_shortest_paths_are_computed_once_and_reused(monkeypatch):
    """solve, route, improve, lower_bound and a plan revision (Section V) reuse `sp`: none computes APSP again."""
    import scipy.sparse.csgraph

    import planner.network
    from planner.balance import improve
    from planner.revision import Changes, MissionState, TourProgress, initial_plan, revise

    net = _random_net(5, n=16, extra=16)
    sp = shortest_paths(net)

    def boom(*a, **kw):
        raise AssertionError("all-pairs shortest paths recomputed")

    monkeypatch.setattr(planner.network, "shortest_paths", boom)
    monkeypatch.setattr(planner.network, "shortest_path", boom)
    monkeypatch.setattr(scipy.sparse.csgraph, "shortest_path", boom)
    plan = solve(net, sp, 3, method="improved", iterations=3)
    solve(net, sp, 3, method="paper")
    lower_bound(net, sp, 3)
    route(net, sp, plan.groups[0], net.depot, net.depot)
    improve(net, sp, [list(g) for g in plan.groups], [net.depot] * 3, net.depot, iterations=2)
    robots = ["r1", "r2", "r3"]
    cur = initial_plan(robots, plan.tours, plan.groups)
    state = MissionState(progress={r: TourProgress(min(1, len(t.steps)), 0.0) for r, t in zip(robots, plan.tours)})
    for method in ("paper", "improved"):
        revise(net, sp, cur, state, Changes(lost=frozenset({"r2"})), method=method)


def _exact_minmax(net, sp, k: int) -> float:
    """Brute-force min-max kRPP optimum for a handful of required edges.  An optimal walk serves its
    edges in some order and orientation joined by shortest paths, so per subset of edges a Held-Karp
    dynamic programme over (served set, last edge, direction) gives the best single tour; then every
    assignment of the edges to the k robots is tried."""
    req = list(net.required)
    m = len(req)
    d = sp.dist
    dep = net.depot
    ends = [((net.edges[e].u, net.edges[e].v), (net.edges[e].v, net.edges[e].u)) for e in req]
    cost = [net.edges[e].cost for e in req]
    inf = float("inf")
    f = {}  # (mask, i, o) -> shortest walk from the depot serving mask, last edge i driven in orientation o
    for i in range(m):
        for o in (0, 1):
            a, _ = ends[i][o]
            f[(1 << i, i, o)] = d[dep, a] + cost[i]
    for mask in range(1, 1 << m):
        for i in range(m):
            for o in (0, 1):
                cur = f.get((mask, i, o))
                if cur is None:
                    continue
                b = ends[i][o][1]
                for j in range(m):
                    if mask >> j & 1:
                        continue
                    for p in (0, 1):
                        key = (mask | 1 << j, j, p)
                        val = cur + d[b, ends[j][p][0]] + cost[j]
                        if val < f.get(key, inf):
                            f[key] = val
    best = [0.0] + [inf] * ((1 << m) - 1)
    for (mask, i, o), val in f.items():
        best[mask] = min(best[mask], val + d[ends[i][o][1], dep])
    opt = inf
    for assign in itertools.product(range(k), repeat=m):
        if assign and assign[0] != 0:
            continue  # robots are interchangeable
        masks = [0] * k
        for j, r in enumerate(assign):
            masks[r] |= 1 << j
        opt = min(opt, max(best[x] for x in masks))
    return opt


@pytest.mark.parametrize("seed", range(8))
def test_lower_bound_and_plans_against_the_exact_optimum(seed):
    """lower bound <= exact min-max optimum <= improved <= paper, on small rural instances (4-7 required edges)."""
    net = next(n for s in range(100) if 4 <= len((n := random_network(1000 * seed + s, 9, 7, p_req=0.45,
                                                                      max_cost=12, depot=None)).required) <= 7)
    sp = shortest_paths(net)
    for k in (1, 2, 3):
        opt = _exact_minmax(net, sp, k)
        paper = solve(net, sp, k, method="paper")
        improved = solve(net, sp, k, method="improved", iterations=20)
        assert paper.lower_bound <= opt + 1e-9, k
        assert opt <= improved.max_length + 1e-9 <= paper.max_length + 2e-9, k


def _dp_split_max(ctx, giant, k, s, t):
    """Exact min-max split of a service sequence into <= k consecutive pieces (O(k n^2) reference)."""
    from planner.polish import seq_cost

    n = len(giant)
    cost = [[seq_cost(ctx, giant[i : j + 1], s, t) if j >= i else 0.0 for j in range(n)] for i in range(n)]
    f = [0.0] + [float("inf")] * n
    for _ in range(k):
        f = [0.0] + [min(max(f[i], cost[i][j - 1]) for i in range(j)) for j in range(1, n + 1)]
    return f[n]


@pytest.mark.parametrize("seed", range(3))
def test_giant_split_is_the_exact_min_max_split(seed):
    """The bisection split equals the dynamic program it replaced (route first, cluster second)."""
    from planner.balance import split_giant
    from planner.polish import SeqContext, orient_seq, seq_cost

    net = grid_network(6, seed, p_req=0.8)
    sp = shortest_paths(net)
    ctx = SeqContext(net, sp)
    giant = orient_seq(ctx, list(net.required), net.depot, net.depot)
    for k in (1, 2, 4, 7):
        pieces = split_giant(ctx, giant, k, net.depot, net.depot)
        assert len(pieces) == k and [c for p in pieces for c in p] == giant
        got = max(seq_cost(ctx, p, net.depot, net.depot) for p in pieces if p)
        assert got == pytest.approx(_dp_split_max(ctx, giant, k, net.depot, net.depot), rel=1e-9)


def test_long_sequence_polish_keeps_edges_and_never_lengthens():
    """Beyond the 80-edge window, relocations are restricted to near edges and batched."""
    import random

    from planner.polish import SeqContext, orient_seq, polish_seq, seq_cost

    net = grid_network(16, 1, p_req=0.6)
    sp = shortest_paths(net)
    ctx = SeqContext(net, sp)
    req = list(net.required)
    random.Random(0).shuffle(req)
    seq = orient_seq(ctx, req, net.depot, net.depot)
    assert len(seq) > 200
    out = polish_seq(ctx, seq, net.depot, net.depot)
    assert sorted(c >> 1 for c in out) == sorted(req)
    assert seq_cost(ctx, out, net.depot, net.depot) < 0.7 * seq_cost(ctx, seq, net.depot, net.depot)
    # each batched round applies exact gains: the length falls by at least the best single move's gain
    from planner.polish import _or_opt_near, _two_opt, nearest_edges

    lists = nearest_edges(ctx, req)
    table = {e: i for i, e in enumerate(req)}
    near = lambda es: lists[[table[int(e)] for e in es]]  # noqa: E731
    cur = list(seq)
    for _ in range(6):
        before = seq_cost(ctx, cur, net.depot, net.depot)
        moved = _two_opt(ctx, cur, net.depot, net.depot)
        mid = seq_cost(ctx, cur, net.depot, net.depot)
        assert mid < before - 1e-9 if moved else mid == pytest.approx(before)
        moved = _or_opt_near(ctx, cur, net.depot, net.depot, near, 1)
        after = seq_cost(ctx, cur, net.depot, net.depot)
        assert after < mid - 1e-9 if moved else after == pytest.approx(mid)
    assert sorted(c >> 1 for c in cur) == sorted(req)


def test_large_plan_valid_never_worse_than_paper_and_anytime():
    """Hundreds of required edges, k = 12 (granular neighbourhoods); a spent budget still returns a
    valid plan no longer than the paper's (the planner reads time only from the clock given)."""
    net = grid_network(16, 2, p_req=0.6)
    sp = shortest_paths(net)
    assert len(net.required) > 200
    paper = solve(net, sp, 12, method="paper")
    improved = solve(net, sp, 12, iterations=3)
    check_plan(net, paper, 12)
    check_plan(net, improved, 12)
    assert improved.max_length <= paper.max_length + 1e-9
    ticks = iter(range(10**9))
    rushed = solve(net, sp, 12, time_budget=0.5, clock=lambda: float(next(ticks)))  # spent at the first look
    check_plan(net, rushed, 12)
    assert rushed.max_length <= paper.max_length + 1e-9


@pytest.mark.parametrize("seed", range(12))
def test_connection_bound_below_exact_rural_optimum(seed):
    """The deadheading bound counts the full MST over the required components (closed walks cross
    every cut twice): still <= the exact optimum on scattered rural instances, and open walks too."""
    from planner.bounds import total_bound
    from planner.connect import components

    net = next(n for s in range(200) if 4 <= len((n := random_network(7000 + 100 * seed + s, 10, 6, p_req=0.35,
                                                                      max_cost=12, depot=None)).required) <= 6
               and len(components(n, n.required, extra=[n.depot])) >= 3)
    sp = shortest_paths(net)
    for k in (1, 2):
        assert lower_bound(net, sp, k) <= _exact_minmax(net, sp, k) + 1e-9
    other = (net.depot + 1) % net.n_vertices
    assert total_bound(net, sp, list(net.required), net.depot, other, 1) <= route(
        net, sp, list(net.required), net.depot, other).length + 1e-9


def test_connection_bound_on_a_ring_of_required_loops():
    """Eight unit required loops on a ring of cost-5 streets: the optimum drives the ring (48);
    the bound is 8 + MST 35 = 43 (half the MST, the old bound, gave 26; 1.2 x MST would exceed 48)."""
    n = 8
    edges = [(i, (i + 1) % n, 5, False) for i in range(n)] + [(i, i, 1, True) for i in range(n)]
    net = make_network(n, edges, 0)
    sp = shortest_paths(net)
    assert solve(net, sp, 1).max_length == 48
    assert lower_bound(net, sp, 1) == 43


def test_pair_bound_on_a_star_of_far_edges():
    """Three spokes of cost 10 from the depot, a required unit edge at each tip, k = 2: one robot
    serves two tips, 10 + 1 + 21 + 1 + 11 = 44, the optimum.  The round trip (22) and the total
    over k do not see it; the pigeonhole pair bound does, and the balance phase stops there."""
    from planner.bounds import pair_bound, round_trip_bound

    edges = [(0, i, 10, False) for i in (1, 2, 3)] + [(i, i + 3, 1, True) for i in (1, 2, 3)]
    net = make_network(7, edges, 0)
    sp = shortest_paths(net)
    req = list(net.required)
    assert round_trip_bound(net, sp, req, 0, 0) == 22
    assert pair_bound(net, sp, req, 0, 0, 2) == 44
    assert pair_bound(net, sp, req, 0, 0, 3) == 0.0  # fewer than k + 1 edges: no pair is forced
    assert lower_bound(net, sp, 2) == 44 == _exact_minmax(net, sp, 2)
    assert solve(net, sp, 2).max_length == 44


@pytest.mark.parametrize("seed", range(8))
def test_pair_bound_below_exact_optimum(seed):
    """The pair bound never exceeds the exact min-max optimum (closed walks at the depot, small rural instances)."""
    from planner.bounds import pair_bound

    net = next(n for s in range(100) if 4 <= len((n := random_network(5000 + 1000 * seed + s, 9, 7, p_req=0.45,
                                                                      max_cost=12, depot=None)).required) <= 7)
    sp = shortest_paths(net)
    for k in (1, 2, 3):
        assert pair_bound(net, sp, list(net.required), net.depot, net.depot, k) <= _exact_minmax(net, sp, k) + 1e-9


@pytest.mark.parametrize("seed", range(2))
def test_default_search_is_never_worse_than_the_patience_budget_alone(seed):
    """The default search may run ROUND_WORK / |E_R| rounds but waits only as long as the smaller
    PATIENCE_WORK budget did: its rounds begin with that budget's very rounds (same seed), so the
    plan is never longer than ``iterations=PATIENCE_WORK // |E_R|`` gives, whose patience is the same."""
    from planner.balance import PATIENCE_WORK, default_iterations, default_patience

    net = grid_network(10, seed, p_req=0.6)
    sp = shortest_paths(net)
    n = len(net.required)
    small = max(10, min(300, PATIENCE_WORK // n))
    assert default_iterations(n) > small and default_patience(n) == max(50, small // 2)
    default = solve(net, sp, 4)
    budgeted = solve(net, sp, 4, iterations=small)
    check_plan(net, default, 4)
    assert default.max_length <= budgeted.max_length + 1e-9


@pytest.mark.parametrize("seed", range(10))
def test_the_total_bound_is_skipped_only_where_it_cannot_be_the_largest(seed):
    """``lower_bound`` computes the total bound's exact deadheading only when a cheap upper bound
    on it beats the round-trip and pair bounds: the cheap bound is above the exact one
    (closed and open walks, k odd and even), and the lower bound is the max of all three."""
    from planner.bounds import _total_bound_above, pair_bound, round_trip_bound, total_bound

    net = random_network(9100 + seed, 12, 10, p_req=0.4, max_cost=15, depot=None)
    sp = shortest_paths(net)
    req = list(net.required)
    other = (net.depot + 3) % net.n_vertices
    skipped = 0
    for k in (1, 2, 3, 7, 40):
        for end in (net.depot, other):
            exact = total_bound(net, sp, req, net.depot, end, k)
            assert _total_bound_above(net, sp, req, net.depot, end, k) >= exact - 1e-9
            full = max(round_trip_bound(net, sp, req, net.depot, end), exact / k,
                       pair_bound(net, sp, req, net.depot, end, k))
            got = lower_bound(net, sp, k, end=end)
            assert got == (math.ceil(full - 1e-9) if all(float(e.cost).is_integer() for e in net.edges) else full)
            skipped += _total_bound_above(net, sp, req, net.depot, end, k) / k <= got
    assert skipped  # the skip is exercised (many robots: the round trip wins)
