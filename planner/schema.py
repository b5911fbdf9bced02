"""The mission file's schema: the site, the sensor band and the team (Section II).

Strict msgspec Structs (unknown fields are errors, constraints are types), as
in Williams & Burdick, ICRA 2006, Section II: convex objects in the plane, a
sensor band [r_min, r_max], a depot and a team of robots.  Decoding and the
error messages live in :mod:`planner.mission`; the geometric preconditions in
:mod:`planner.preconditions`.
"""

from __future__ import annotations

import re
from typing import Annotated, Any

import msgspec
from msgspec import Meta

__all__ = [
    "Point",
    "Circle",
    "Ellipse",
    "SiteObject",
    "Sensor",
    "Depot",
    "Team",
    "Mission",
    "ObjectFile",
    "MAX_MAGNITUDE",
    "MAX_ROBOTS",
    "SHAPE_FIELDS",
    "mission_schema",
    "robot_ids",
    "robot_order",
    "TERMINAL_PHASES",
]

PositiveFloat = Annotated[float, Meta(gt=0)]
Point = tuple[float, float]
SHAPE_FIELDS = ("circle", "polygon", "ellipse")
"""The shape fields of a ``SiteObject``; exactly one is set."""

PositiveFloat = Annotated[float, Meta(gt=0)]
Point = tuple[float, float]


class _Strict(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """Base: unknown fields are errors, values are immutable."""


class Circle(_Strict):
    center: Point
    radius: PositiveFloat


class Ellipse(_Strict):
    center: Point
    axes: tuple[PositiveFloat, PositiveFloat]
    """Semi-axes (a, b) along the rotated x and y axes."""
    angle: float = 0.0
    """Rotation of the first axis from +x, degrees counter-clockwise."""


class SiteObject(_Strict):
    """One convex object to inspect: exactly one of circle, polygon, ellipse."""

    id: str
    circle: Circle | None = None
    polygon: list[Point] | None = None
    ellipse: Ellipse | None = None


class Sensor(_Strict):
    """The sensor band [r_min, r_max] of Section II."""

    r_min: PositiveFloat
    r_max: PositiveFloat


class Depot(_Strict):
    position: Point


MAX_ROBOTS = 1000
"""Upper bound on ``team.robots`` (a typo such as 1e20 robots is an error, not an overflow)."""

MAX_MAGNITUDE = 1e9
"""Every number in a mission file is at most this in magnitude: beyond it the
geometry (squared distances, offsets at r_min) loses the precision it needs."""


class Team(_Strict):
    robots: Annotated[int, Meta(ge=1, le=MAX_ROBOTS)]
    speed: PositiveFloat
    """Distance units per second."""


def robot_ids(k: int, start: int = 1) -> list[str]:
    """The robot ids of a team of ``k``: ``r1 .. rk`` (numbering from ``start``)."""
    return [f"r{i}" for i in range(start, start + k)]


TERMINAL_PHASES = frozenset({"finished", "aborted", "failed"})
"""Mission phases after which the mission is over and nothing is replanned (``MissionStatus.phase``
values, also the kinds of its last event): the one definition (``planner.mission_core`` and
``executive.bus`` import it)."""


def robot_order(name: str) -> tuple:
    """Sort key of robot ids: natural order, ``r2`` before ``r10``."""
    return tuple(int(t) if t.isdigit() else t for t in re.split(r"(\d+)", name))


class Mission(_Strict):
    name: str
    sensor: Sensor
    depot: Depot
    team: Team
    objects: list[SiteObject]


class ObjectFile(_Strict):
    """A file of objects to add to a running mission (``add-object``)."""

    objects: list[SiteObject]


def mission_schema() -> dict[str, Any]:
    """The JSON Schema of the mission file format (``msgspec.json.schema``)."""
    return msgspec.json.schema(Mission)
