"""The min-max k-Rural-Postman heuristic of Section IV-A, and its balance phase.

``solve`` partitions the required edges (step 1, :mod:`planner.partition`)
and routes every group (steps 2-4, :mod:`planner.route`); with
``method="improved"`` (the default, beyond the paper) the balance phase
(:mod:`planner.balance`) then moves and swaps required edges between tours to
lower the longest tour, never returning a longer maximum than the paper
heuristic.  The module chain is one-way: polish <- route <- balance <- krpp.
``route``, ``route_paper``, ``improve`` and ``lower_bound`` are re-exported
here for the callers that route one robot or revise a plan.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Literal

import msgspec

from planner.balance import improve, improve_plan
from planner.bounds import lower_bound
from planner.errors import PlannerError
from planner.network import Network, ShortestPaths
from planner.partition import partition
from planner.refine import service_order
from planner.route import route, route_paper
from planner.tour import Tour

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


def solve(
    net: Network,
    sp: ShortestPaths,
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
        :func:`planner.balance.default_iterations`, with early stops when the
        lower bound is reached or the longest tour has not got shorter for
        :func:`planner.balance.default_patience` rounds; with ``iterations``
        given, for half of them).
    time_budget : float, optional
        Seconds for the balance phase's search; needs ``clock``.  Anytime:
        every phase of the search looks at the clock and, once the budget
        is spent, the best plan found so far is routed and returned (the
        final routing of each group follows the budget: about 3 s at 1,000
        objects x 100 robots).  Alone (no ``iterations``) the search runs
        until the budget is spent or the lower bound is reached.  Without
        a budget the default is deterministic: rounds by size, early stops.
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
        groups, tours = improve_plan(net, sp, ordered, tours, depot, seed=seed, iterations=iterations,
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

