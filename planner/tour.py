"""A robot's tour in the routing network (Section IV): a walk of edge
traversals from a start vertex to an end vertex.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import msgspec

if TYPE_CHECKING:  # pragma: no cover
    from planner.network import Network

__all__ = ["Step", "Tour", "tour_from_steps", "tour_vertices", "tour_problems", "tour_waypoints"]


class Step(msgspec.Struct, frozen=True):
    """Drive edge ``edge`` from vertex ``start`` to vertex ``end``."""

    edge: int
    start: int
    end: int


class Tour(msgspec.Struct, frozen=True):
    """A walk ``start`` -> ``end``; a tour with no steps (an idle robot) has
    ``start == end`` and length 0."""

    start: int
    end: int
    steps: tuple[Step, ...]
    length: float


def tour_from_steps(net: Network, start: int, end: int, steps: Sequence[Step]) -> Tour:
    """A Tour over ``steps`` with its length summed from the network's costs."""
    length = float(sum(net.edges[s.edge].cost for s in steps))
    return Tour(start, end, tuple(steps), length)


def tour_vertices(tour: Tour) -> list[int]:
    """The vertex sequence of the walk, ``[start, ..., end]``."""
    return [tour.start] + [s.end for s in tour.steps]


def tour_problems(net: Network, tour: Tour, *, tol: float = 1e-6) -> list[str]:
    """What is wrong with ``tour`` as a walk in ``net`` (empty list: a valid walk).

    Checks that every step drives an existing edge between its endpoints, that
    consecutive steps chain, that the walk runs ``start`` -> ``end`` and that
    ``length`` is the sum of the edge costs.
    """
    out = []
    cur = tour.start
    total = 0.0
    for i, s in enumerate(tour.steps):
        if not 0 <= s.edge < len(net.edges):
            out.append(f"step {i}: edge {s.edge} does not exist")
            continue
        e = net.edges[s.edge]
        if {s.start, s.end} != {e.u, e.v} or (e.u == e.v and s.start != e.u):
            out.append(f"step {i}: edge {s.edge} joins {e.u}-{e.v}, not {s.start}->{s.end}")
        if s.start != cur:
            out.append(f"step {i}: starts at {s.start} but the walk is at {cur}")
        cur = s.end
        total += e.cost
    if cur != tour.end:
        out.append(f"walk ends at {cur}, not at end {tour.end}")
    if not tour.steps and tour.start != tour.end:
        out.append("empty tour with start != end")
    if abs(total - tour.length) > tol * max(1.0, total):
        out.append(f"length {tour.length} != sum of edge costs {total}")
    return out


def tour_waypoints(graph, tour: Tour) -> list[tuple[float, float]]:
    """The polyline a robot drives for ``tour`` on an InspectionGraph.

    Each edge's waypoints are taken in the direction it is driven (they run
    u -> v in the graph) and joined without repeating the shared vertex.  The
    polyline starts exactly at the start vertex and ends exactly at the end
    vertex; an idle tour is the single point of its vertex.
    """
    from planner.graph import driven_waypoints  # the graph is loaded: it is the argument

    vs = graph.vertices
    first = (float(vs[tour.start].x), float(vs[tour.start].y))
    out: list[tuple[float, float]] = [first]
    for s in tour.steps:
        e = graph.edges[s.edge]
        wp = driven_waypoints(e, s.start) or [(vs[s.start].x, vs[s.start].y), (vs[s.end].x, vs[s.end].y)]
        for p in wp[1:]:
            q = (float(p[0]), float(p[1]))
            if q != out[-1]:
                out.append(q)
        end = (float(vs[s.end].x), float(vs[s.end].y))
        if out[-1] != end:  # snap onto the vertex so consecutive edges join exactly
            near = abs(out[-1][0] - end[0]) + abs(out[-1][1] - end[1]) < 1e-6 and len(out) > 1
            if near:
                out[-1] = end
            else:
                out.append(end)
    return out
