"""The min-max k-Rural-Postman heuristic of Section IV-A, and its balance phase.

``route`` runs steps 2-4 (connect, postman tour, refine) for one robot: it is
what an agent calls for decentralized planning.  ``solve`` partitions the
required edges (step 1) and routes every group; with ``method="improved"`` (the
default, beyond the paper) a balance phase then moves and swaps required edges
between tours to lower the longest tour, never returning a longer maximum than
the paper heuristic.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Literal

import msgspec

from planner.bounds import lower_bound
from planner.connect import connect
from planner.errors import PlannerError
from planner.partition import partition
from planner.postman import postman_tour
from planner.refine import path_steps, refine, service_order
from planner.tour import Tour, tour_from_steps

__all__ = ["Plan", "route", "route_paper", "solve", "lower_bound", "improve"]

Method = Literal["improved", "paper"]


class Plan(msgspec.Struct, frozen=True):
    """k groups of required edges and their tours (same order)."""

    groups: tuple[tuple[int, ...], ...]
    tours: tuple[Tour, ...]
    max_length: float
    total_length: float
    lower_bound: float
    timings_ms: dict[str, float] = {}
    method: str = "improved"
    unreachable: tuple[int, ...] = ()
    """Required edges no robot can reach from the depot (disconnected network): left out, reported."""


def _idle(net, sp, start: int, end: int) -> Tour:
    return tour_from_steps(net, start, end, path_steps(sp, start, end))


def route_paper(net, sp, group: Sequence[int], start: int, end: int, *, clock: Callable[[], float] | None = None, timings: dict[str, float] | None = None) -> Tour:
    """Steps 2-4 exactly as in the paper: connect -> postman tour -> refine."""
    if not group:
        return _idle(net, sp, start, end)
    t0 = clock() if clock else 0.0
    multiset = connect(net, sp, group, start)
    t1 = clock() if clock else 0.0
    tour = postman_tour(net, sp, multiset, start)
    t2 = clock() if clock else 0.0
    tour = refine(net, sp, tour, group, end)
    t3 = clock() if clock else 0.0
    if clock and timings is not None:
        for key, dt in (("connect", t1 - t0), ("postman", t2 - t1), ("refine", t3 - t2)):
            timings[key] = timings.get(key, 0.0) + dt * 1000.0
    return tour


def route(net, sp, group: Sequence[int], start: int, end: int, *, polish: bool = True) -> Tour:
    """One robot's tour over ``group`` from ``start`` to ``end`` (Sections IV-A.2 - IV-A.4).

    Parameters
    ----------
    net, sp : Network, ShortestPaths
    group : sequence of int
        The robot's required edge ids.  With ``polish`` the order of ``group`` is
        also tried as a service order (``solve`` returns its groups so that
        re-routing a planned group reproduces its tour exactly).
    start, end : int
    polish : bool
        False: the paper's steps exactly.  True (default): also improve the
        service order and orientations by local search and return the shorter.

    Returns
    -------
    Tour
        A walk ``start`` -> ``end`` traversing every edge of ``group``.
    """
    tour = route_paper(net, sp, group, start, end)
    if not polish or len(group) == 0:
        return tour
    from planner.improve import polish_tour

    return polish_tour(net, sp, tour, group, start, end)


def improve(net, sp, groups, starts, end, **kwargs):
    """Balance phase (see :func:`planner.improve.improve`)."""
    from planner.improve import improve as _improve

    return _improve(net, sp, groups, starts, end, **kwargs)


def solve(
    net,
    sp,
    k: int,
    *,
    method: Method = "improved",
    seed: int = 0,
    iterations: int | None = None,
    time_budget: float | None = None,
    clock: Callable[[], float] | None = None,
    required: Sequence[int] | None = None,
    representatives: Sequence[int | None] | None = None,
) -> Plan:
    """Min-max kRPP plan for ``k`` robots starting and ending at the depot.

    Parameters
    ----------
    net, sp : Network, ShortestPaths
    k : int
        Number of robots, >= 1.  Robots beyond the number of required edges
        get empty tours.
    method : {"improved", "paper"}
        "paper": Section IV-A exactly.  "improved": the paper's plan followed by
        the balance phase; its maximum is never longer than the paper's.
    seed : int
        Seed of the balance phase's perturbations (deterministic given it).
    iterations : int, optional
        Budget of perturbation rounds of the balance phase (default: by size,
        :func:`planner.improve.default_iterations`, with early stops when the
        lower bound is reached or nothing improved for a third of the rounds).
    time_budget : float, optional
        Seconds for the balance phase; needs ``clock``.  Alone (no
        ``iterations``) the search runs until the budget is spent or the
        lower bound is reached.
    clock : callable, optional
        ``time.perf_counter``-like clock; when given ``timings_ms`` is filled.
    required : sequence of int, optional
        Edges to serve (default: every required edge of ``net``).
    representatives : sequence, optional
        Fixed representatives for the partition (Section IV-A.1).

    Returns
    -------
    Plan
        ``groups[i]`` is in the order ``tours[i]`` was routed from, so
        ``route(net, sp, groups[i], depot, depot)`` (what an agent calls)
        reproduces ``tours[i]`` exactly ("paper": ``route_paper``).
        Required edges that cannot be reached from the depot are an expected
        outcome on a disconnected network: they are left out and listed in
        ``Plan.unreachable``.
    """
    if k < 1:
        raise PlannerError(f"--robots must be at least 1 (got {k})")
    if method not in ("improved", "paper"):
        raise PlannerError(f"unknown method {method!r}; use 'improved' or 'paper'")
    if time_budget is not None and clock is None:
        raise PlannerError("a time budget needs a clock (planner code reads no clock itself)")
    req_all = list(net.required if required is None else required)
    depot = net.depot
    dd = sp.dist[depot]
    req = [e for e in req_all if dd[net.edges[e].u] < float("inf")]
    unreachable = tuple(e for e in req_all if dd[net.edges[e].u] == float("inf"))
    timings: dict[str, float] = {}
    t0 = clock() if clock else 0.0
    groups = partition(net, sp, req, k, depot=depot, representatives=representatives)
    t1 = clock() if clock else 0.0
    if clock:
        timings["partition"] = (t1 - t0) * 1000.0
        for key in ("connect", "postman", "refine"):
            timings[key] = 0.0
    tours = [route_paper(net, sp, g, depot, depot, clock=clock, timings=timings) for g in groups]
    t4 = clock() if clock else 0.0
    lb = lower_bound(net, sp, k, req, depot)
    if clock:
        timings["lower_bound"] = (clock() - t4) * 1000.0
    if method == "improved":
        t2 = clock() if clock else 0.0
        ordered = [service_order(t, g) for t, g in zip(tours, groups)]
        groups, tours = _improve_from(net, sp, ordered, tours, depot, seed=seed, iterations=iterations,
                                      time_budget=time_budget, clock=clock, target=lb)
        t3 = clock() if clock else 0.0
        if clock:
            timings["improve"] = (t3 - t2) * 1000.0
    elif clock:
        timings["improve"] = 0.0
    lengths = [t.length for t in tours]
    return Plan(
        tuple(tuple(g) for g in groups),
        tuple(tours),
        max(lengths) if lengths else 0.0,
        float(sum(lengths)),
        lb,
        timings,
        method,
        unreachable,
    )


def _improve_from(net, sp, groups, tours, depot, **kwargs):
    from planner.improve import improve_plan

    return improve_plan(net, sp, groups, tours, depot, **kwargs)
