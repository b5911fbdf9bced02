"""The leg follower: drives a walk of legs (edges with their waypoint polylines) through the
robot seam, one tick at a time (Williams & Burdick ICRA 2006, Section IV: each edge keeps its
waypoint polyline as data)."""

from __future__ import annotations

import math
from collections.abc import Callable

import msgspec

from agents.robot import Robot
from planner.graph import driven_waypoints

__all__ = ["Leg", "polyline_length", "edge_leg", "LegFollower"]


class Leg(msgspec.Struct):
    """One step of the driven walk: an edge (or a bridge, edge -1) with its polyline."""

    edge: int
    start: int
    end: int
    points: list[tuple[float, float]]
    cost: float
    required: bool
    tour_index: int
    """Index in the current tour (-1: driven before the tour starts: the edge being finished, a turn-back, a bridge)."""


def polyline_length(pts) -> float:
    return sum(math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in zip(pts, pts[1:]))


def edge_leg(graph, edge: int, start: int, end: int, index: int) -> Leg:
    """Edge ``edge`` of ``graph`` driven from ``start`` to ``end`` (its waypoints in that direction)."""
    e = graph.edges[edge]
    pts = driven_waypoints(e, start)
    if not pts:
        a, b = graph.vertices[start], graph.vertices[end]
        pts = [(a.x, a.y), (b.x, b.y)]
    return Leg(edge, start, end, pts, e.cost, e.required, index)


class LegFollower:
    """Where the robot is in its walk: leg ``leg_i``, heading for waypoint ``wp_i`` when ``on_leg``."""

    def __init__(self) -> None:
        self.legs: list[Leg] = []
        self.leg_i = 0
        self.on_leg = False
        self.wp_i = 0
        self._suffix: list[float] = [0.0]

    def load(self, legs: list[Leg]) -> None:
        """Drive ``legs`` from the first (``on_leg``/``wp_i`` are the caller's: a kept leg continues)."""
        self.legs = legs
        self.leg_i = 0
        self._suffix = [0.0] * (len(legs) + 1)
        for i in range(len(legs) - 1, -1, -1):
            self._suffix[i] = self._suffix[i + 1] + legs[i].cost

    @property
    def done(self) -> bool:
        return self.leg_i >= len(self.legs)

    def current(self) -> Leg | None:
        return None if self.done else self.legs[self.leg_i]

    def resume(self, robot: Robot) -> None:
        """Head for the current waypoint again (after a hold)."""
        if self.on_leg and not self.done:
            robot.navigate(self.legs[self.leg_i].points[self.wp_i])

    def advance(self, robot: Robot, on_start: Callable[[Leg], None], on_finish: Callable[[Leg], None]) -> None:
        """After ``robot.update``: step through every waypoint reached in this tick."""
        while self.leg_i < len(self.legs):
            leg = self.legs[self.leg_i]
            if not self.on_leg:
                self.on_leg = True
                self.wp_i = 0
                on_start(leg)
                robot.navigate(leg.points[0])
                continue
            if not robot.arrived():
                break
            if self.wp_i + 1 < len(leg.points):
                self.wp_i += 1
                robot.navigate(leg.points[self.wp_i])
                continue
            self.on_leg = False
            self.leg_i += 1
            on_finish(leg)

    def remaining(self, robot: Robot) -> float:
        """Distance left on the walk."""
        if self.done:
            return 0.0
        rest = self._suffix[self.leg_i + 1]
        leg = self.legs[self.leg_i]
        if not self.on_leg:
            return rest + leg.cost
        x, y = robot.position()
        tx, ty = leg.points[self.wp_i]
        on = math.hypot(tx - x, ty - y) + polyline_length(leg.points[self.wp_i:])
        return rest + min(on, max(leg.cost, on))

    def fraction(self, robot: Robot) -> float:
        """Fraction of the current leg driven (0 when at a vertex)."""
        if not self.on_leg or self.done:
            return 0.0
        leg = self.legs[self.leg_i]
        total = polyline_length(leg.points)
        if total <= 0:
            return 1.0
        x, y = robot.position()
        tx, ty = leg.points[self.wp_i]
        left = math.hypot(tx - x, ty - y) + polyline_length(leg.points[self.wp_i:])
        return max(0.0, min(1.0, 1.0 - left / total))
