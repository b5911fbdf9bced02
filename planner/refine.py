"""Step 4 of the kRPP heuristic, Section IV-A.4: refine a postman tour.

Each required edge of the robot is served at its first traversal; every other
traversal only moves the robot (deadheading).  Once the last required edge is
served the robot goes to ``end`` (the depot, which may differ from the start
vertex) by the shortest path.  Two rules choose what else is shortcut:

* ``runs="retraced"`` (the paper): a maximal sequence of retraced steps (edges
  the walk has already driven) is replaced by the shortest path between its
  ends when that path is shorter;
* ``runs="deadhead"`` (beyond the paper, the default of ``improved``): every
  maximal deadheading run between two services - a superset of the retraced
  sequences - is shortcut, in passes until the length stops falling.
"""

from __future__ import annotations

from collections.abc import Collection, Sequence
from typing import Literal

from planner.network import Network, ShortestPaths

from planner.tour import Step, Tour, tour_from_steps

__all__ = ["refine", "served_order", "service_order", "path_steps"]

Runs = Literal["retraced", "deadhead"]

_EPS = 1e-9


def path_steps(sp: ShortestPaths, a: int, b: int) -> list[Step]:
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


def refine(net: Network, sp: ShortestPaths, tour: Tour, required: Collection[int], end: int, *, runs: Runs = "deadhead") -> Tour:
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
    runs : {"deadhead", "retraced"}
        Which runs are shortcut (see the module docstring); "retraced" is the paper.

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
    if runs == "retraced":
        return _refine_retraced(net, sp, tour, need, end)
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


def _refine_once(net: Network, sp: ShortestPaths, tour: Tour, required: frozenset[int], end: int) -> Tour:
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


def _refine_retraced(net: Network, sp: ShortestPaths, tour: Tour, required: frozenset[int], end: int) -> Tour:
    """The paper's rule: shortcut each maximal run of retraced steps; after the last service go to ``end``."""
    need = set(required)
    last = -1  # index of the step serving the last required edge
    for i, s in enumerate(tour.steps):
        if s.edge in need:
            need.discard(s.edge)
            last = i
    driven: set[int] = set()
    out: list[Step] = []
    run: list[Step] = []
    run_cost = 0.0

    def close() -> None:
        if run and run_cost > sp.dist[run[0].start, run[-1].end] + _EPS:
            short = path_steps(sp, run[0].start, run[-1].end)
            driven.update(p.edge for p in short)
            out.extend(short)
        else:
            out.extend(run)
        run.clear()

    for s in tour.steps[: last + 1]:
        if s.edge in driven:
            run.append(s)
            run_cost += net.edges[s.edge].cost
            continue
        close()
        run_cost = 0.0
        driven.add(s.edge)
        out.append(s)
    close()
    cur = out[-1].end if out else tour.start
    out.extend(path_steps(sp, cur, end))
    return tour_from_steps(net, tour.start, end, out)
