"""The robot seam: what an agent needs from a robot (navigate, stop, position).

``PointRobot`` drives straight at ``speed`` towards the waypoint it was given,
advanced by ``update(dt)``.  A real driver implements the same calls (it may
ignore ``update`` and ``end_tick``) and is given to ``Agent(config, robot)``.  Distance left over
when a waypoint is reached within a tick is credited to the next ``navigate``,
so dense waypoint polylines are driven at full speed at any time scale.
"""

from __future__ import annotations

import math
from typing import Protocol

__all__ = ["Robot", "PointRobot"]

_EPS = 1e-9


class Robot(Protocol):
    def navigate(self, waypoint: tuple[float, float]) -> None:
        """Drive towards ``waypoint`` (replaces any previous target)."""

    def stop(self) -> None:
        """Hold position."""

    def position(self) -> tuple[float, float]:
        """Current (x, y)."""

    def arrived(self) -> bool:
        """True when the last waypoint given is reached (or after stop)."""

    def heading(self) -> float:
        """Heading in radians."""

    def update(self, dt: float) -> None:
        """Advance ``dt`` seconds (simulation only; a real robot moves by itself)."""

    def end_tick(self) -> None:
        """The agent's control tick is over (the simulation forgets unused distance; a driver may ignore it)."""


class PointRobot:
    """Point robot moving at ``speed`` (units per second, already time-scaled)."""

    def __init__(self, start: tuple[float, float], speed: float) -> None:
        self.x, self.y = float(start[0]), float(start[1])
        self.speed = float(speed)
        self._target: tuple[float, float] | None = None
        self._credit = 0.0
        self._heading = 0.0
        self.odometer = 0.0

    def navigate(self, waypoint: tuple[float, float]) -> None:
        self._target = (float(waypoint[0]), float(waypoint[1]))
        if self._credit > 0.0:
            credit, self._credit = self._credit, 0.0
            self._move(credit)

    def stop(self) -> None:
        self._target = None
        self._credit = 0.0

    def position(self) -> tuple[float, float]:
        return (self.x, self.y)

    def heading(self) -> float:
        return self._heading

    def arrived(self) -> bool:
        return self._target is None

    def update(self, dt: float) -> None:
        self._credit = 0.0
        if self._target is not None and dt > 0:
            self._move(self.speed * dt)

    def end_tick(self) -> None:
        """Forget distance credit not used in this tick."""
        self._credit = 0.0

    def _move(self, budget: float) -> None:
        tx, ty = self._target  # type: ignore[misc]
        dx, dy = tx - self.x, ty - self.y
        d = math.hypot(dx, dy)
        if d > _EPS:
            self._heading = math.atan2(dy, dx)
        if d <= budget + _EPS:
            self.x, self.y = tx, ty
            self.odometer += d
            self._target = None
            self._credit = max(0.0, budget - d)
        else:
            self.x += dx / d * budget
            self.y += dy / d * budget
            self.odometer += budget
