"""A robot's tour in the routing network (Section IV): a walk of edge
traversals from a start vertex to an end vertex.
"""

from __future__ import annotations

from collections.abc import Sequence

import msgspec

__all__ = ["Step", "Tour", "tour_from_steps", "tour_vertices"]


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


def tour_from_steps(net, start: int, end: int, steps: Sequence[Step]) -> Tour:
    """A Tour over ``steps`` with its length summed from the network's costs."""
    length = float(sum(net.edges[s.edge].cost for s in steps))
    return Tour(start, end, tuple(steps), length)


def tour_vertices(tour: Tour) -> list[int]:
    """The vertex sequence of the walk, ``[start, ..., end]``."""
    return [tour.start] + [s.end for s in tour.steps]
