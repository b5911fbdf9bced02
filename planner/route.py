"""Steps 2-4 of the kRPP heuristic for one robot, Sections IV-A.2 - IV-A.4:
connect its group to its start vertex, take a postman tour, refine it.

This is what an agent calls for decentralized planning.  ``route_paper`` is the
paper exactly: the postman matches odd vertices through the robot's own
subgraph G_i, and refine replaces retraced sequences only.  ``route`` (the
default of ``improved``) matches through the whole network G, shortcuts every
deadheading run, and then polishes the service sequence
(:mod:`planner.polish`), returning the shortest of these tours.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from planner.connect import connect
from planner.network import Network, ShortestPaths
from planner.polish import polish_tour
from planner.postman import postman_tour
from planner.refine import path_steps, refine
from planner.tour import Tour, tour_from_steps

__all__ = ["route", "route_paper"]


def _idle(net: Network, sp: ShortestPaths, start: int, end: int) -> Tour:
    return tour_from_steps(net, start, end, path_steps(sp, start, end))


def _steps_2_4(net: Network, sp: ShortestPaths, group: Sequence[int], start: int, end: int, *, paper: bool,
               clock: Callable[[], float] | None = None, timings: dict[str, float] | None = None) -> Tour:
    if not group:
        return _idle(net, sp, start, end)
    t0 = clock() if clock else 0.0
    multiset = connect(net, sp, group, start)
    t1 = clock() if clock else 0.0
    tour = postman_tour(net, sp, multiset, start, within="group" if paper else "graph")
    t2 = clock() if clock else 0.0
    tour = refine(net, sp, tour, group, end, runs="retraced" if paper else "deadhead")
    t3 = clock() if clock else 0.0
    if clock and timings is not None:
        for key, dt in (("connect", t1 - t0), ("postman", t2 - t1), ("refine", t3 - t2)):
            timings[key] = timings.get(key, 0.0) + dt * 1000.0
    return tour


def route_paper(net: Network, sp: ShortestPaths, group: Sequence[int], start: int, end: int, *,
                clock: Callable[[], float] | None = None, timings: dict[str, float] | None = None) -> Tour:
    """Steps 2-4 exactly as in the paper: connect -> postman tour on G_i -> refine retraced sequences.

    With ``clock`` and ``timings`` the milliseconds of each step are added to
    ``timings["connect"]``, ``["postman"]`` and ``["refine"]``.
    """
    return _steps_2_4(net, sp, group, start, end, paper=True, clock=clock, timings=timings)


def route(net: Network, sp: ShortestPaths, group: Sequence[int], start: int, end: int, *, polish: bool = True) -> Tour:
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
        False: the paper's steps exactly (:func:`route_paper`).  True
        (default): the postman through G, every deadheading run shortcut, then
        the service order and orientations improved by local search; the
        shortest tour is returned.

    Returns
    -------
    Tour
        A walk ``start`` -> ``end`` traversing every edge of ``group``.
    """
    if not polish:
        return route_paper(net, sp, group, start, end)
    tour = _steps_2_4(net, sp, group, start, end, paper=False)
    if len(group) == 0:
        return tour
    return polish_tour(net, sp, tour, group, start, end)
