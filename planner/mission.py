"""Mission files: the site, the sensor band and the team (Section II).

A mission is TOML decoded into strict msgspec Structs (unknown fields are
errors, constraints are types).  ``load`` adds the geometric preconditions of
the method: convex objects, at least 2*r_min apart, and a depot in free space.
"""

from __future__ import annotations

from typing import Annotated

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
]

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


class Team(_Strict):
    robots: Annotated[int, Meta(ge=1)]
    speed: PositiveFloat
    """Distance units per second."""


class Mission(_Strict):
    name: str
    sensor: Sensor
    depot: Depot
    team: Team
    objects: list[SiteObject]


class ObjectFile(_Strict):
    """A file of objects to add to a running mission (``add-object``)."""

    objects: list[SiteObject]
