"""Step 4 of the kRPP heuristic, Section IV-A.4: refine a postman tour.

Each required edge of the robot is served at its first traversal; every other
traversal only moves the robot (deadheading).  A maximal run of deadheading
steps between two services - which includes every retraced sequence of edges -
is replaced by the shortest path between its ends when that path is shorter.
Once the last required edge is served the robot goes to ``end`` (the depot,
which may differ from the start vertex) by the shortest path.
"""

from __future__ import annotations

from collections.abc import Collection, Sequence

from planner.tour import Step, Tour, tour_from_steps

__all__ = ["refine", "served_order", "service_order", "path_steps"]

_EPS = 1e-9


def path_steps(sp, a: int, b: int) -> list[Step]:
    """The shortest path ``a`` -> ``b`` as Steps (empty when ``a == b``)."""
    return [Step(eid, x, y) for eid, x, y in sp.path_edges(a, b)]


def served_order(tour: Tour, required: Collection[int]) -> list[Step]:
    """The step serving each edge of ``required``: its first traversal, in walk order."""
    need = set(required)
    out = []
    for s in tour.steps:
        if s.edge in need:
            need.discard(s.edge)
            out.append(s)
    return out


def service_order(tour: Tour, group: Sequence[int]) -> list[int]:
    """Edge ids of ``group`` in the order ``tour`` serves them (edges it never drives last, as given)."""
    served = [s.edge for s in served_order(tour, group)]
    done = set(served)
    return served + [int(e) for e in group if e not in done]


def refine(net, sp, tour: Tour, required: Collection[int], end: int) -> Tour:
    """Shortcut deadheading runs and finish at ``end`` (Section IV-A.4).

    Parameters
    ----------
    net, sp : Network, ShortestPaths
    tour : Tour
        A walk serving every edge of ``required`` (typically a postman tour).
    required : collection of int
        The edges this robot must serve; other traversals are deadheading.
    end : int
        Where the robot must finish.

    Returns
    -------
    Tour
        A walk ``tour.start`` -> ``end`` serving ``required``, never longer than
        ``tour`` plus the shortest path from its end to ``end``, in which every
        deadheading run (between two services, and after the last one) is a
        shortest path.  A shortcut that passes over a required edge served later
        serves it there; passes repeat until the length stops falling.
    """
    need = frozenset(int(e) for e in required)
    cur = tour
    # A shortcut may pass over required edges that the walk serves later; they
    # are served there and their later traversal turns into deadheading, which a
    # further pass can shortcut.  Every pass is never longer than its input.
    for _ in range(len(tour.steps) + 1):
        nxt = _refine_once(net, sp, cur, need, end)
        if nxt.length >= cur.length - _EPS and cur is not tour:
            break
        cur = nxt
    return cur


def _refine_once(net, sp, tour: Tour, required: frozenset[int], end: int) -> Tour:
    need = set(required)
    out: list[Step] = []
    cur = tour.start
    run_cost = 0.0
    run: list[Step] = []
    for s in tour.steps:
        if s.edge in need:
            # close the deadheading run cur -> s.start
            if run_cost > sp.dist[cur, s.start] + _EPS:
                short = path_steps(sp, cur, s.start)
                need.difference_update(p.edge for p in short)  # served on the way
                out.extend(short)
            else:
                out.extend(run)
            run, run_cost = [], 0.0
            cur = s.start
            if s.edge in need:
                need.discard(s.edge)
                out.append(s)
                cur = s.end
                continue
        run.append(s)
        run_cost += net.edges[s.edge].cost
    # after the last service: shortest path to `end`
    out.extend(path_steps(sp, cur, end))
    return tour_from_steps(net, tour.start, end, out)
