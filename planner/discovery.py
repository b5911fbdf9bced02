"""Robots that discover objects: which unknown objects a robot's sensor sees along its path.

Beyond the paper: Williams & Burdick (ICRA 2006), Section VII names as future
work a robot that finds an object the plan does not know.  The sensor is the
one of Section II, used for detection: a boundary point ``p`` of an object is
*seen* from a path point ``q`` when ``|q - p| <= r_max`` and the sight line
``q-p`` crosses no other object.  For a convex object the point nearest to
``q`` is never hidden by the object itself, so that point is the one tested
(``planner.projection``); sight lines are tested against the other objects
shrunk as in the coverage check, so a grazing line is not blocked.

The agents (live) and ``simulate`` (offline) both call :func:`sightings` on each
stretch they drive, with the objects of the world that their graph does not
hold, and report each new sighting as a convex outline (:func:`outline`), what
a perception stack would give; the mission core adds it like ``add-object``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import shapely

from planner.projection import prepare_objects
from planner.schema import SiteObject

__all__ = ["sightings", "outline", "detected_object"]

Point = tuple[float, float]


def _samples(path: Sequence[Point], spacing: float) -> np.ndarray:
    """The polyline's points, each segment cut into pieces of at most ``spacing``."""
    P = np.asarray(path, dtype=float).reshape(-1, 2)
    if len(P) < 2:
        return P
    out = [P[:1]]
    for a, b in zip(P[:-1], P[1:]):
        n = max(1, math.ceil(float(np.hypot(*(b - a))) / spacing))
        t = np.arange(1, n + 1, dtype=float)[:, None] / n
        out.append(a + t * (b - a))
    return np.concatenate(out)


def sightings(path: Sequence[Point], unknown: Sequence[SiteObject], others: Sequence[SiteObject], r_max: float,
              *, spacing: float | None = None) -> list[tuple[str, Point]]:
    """The unknown objects seen from ``path``, in the order they are first seen.

    Parameters
    ----------
    path : sequence of (x, y)
        The stretch driven (a polyline; one point is a robot standing still).
    unknown : sequence of SiteObject
        Objects to detect (those of the world the robot's graph does not hold).
    others : sequence of SiteObject
        Every other object that can block a sight line (the known ones).
    r_max : float
        Sensor range (Section II).
    spacing : float, optional
        Path sampling step; default ``r_max / 16``.

    Returns
    -------
    list of (object id, path point)
        Each seen unknown object once, with the first path point it was seen from.
    """
    if not unknown or not len(path):
        return []
    X = _samples(path, spacing if spacing is not None else r_max / 16.0)
    objs = prepare_objects(list(unknown) + [o for o in others if o.id not in {u.id for u in unknown}])
    found: list[tuple[int, str, Point]] = []
    for i, obj in enumerate(objs[: len(unknown)]):
        d, _s, p = obj.project(X)
        idx = np.nonzero(d <= r_max)[0]
        if not len(idx):
            continue
        visible = np.ones(len(idx), dtype=bool)
        lines = shapely.linestrings(np.stack([X[idx], p[idx]], axis=1))
        for j, other in enumerate(objs):
            if j != i:
                visible &= ~shapely.intersects(lines, other.shrunk)
        hit = np.nonzero(visible)[0]
        if len(hit):
            k = int(idx[hit[0]])
            found.append((k, obj.id, (float(X[k, 0]), float(X[k, 1]))))
    found.sort(key=lambda f: f[0])
    return [(oid, q) for _k, oid, q in found]


def outline(obj: SiteObject) -> list[Point]:
    """The object's convex outline as polygon vertices (counter-clockwise, not closed): what a
    perception stack reports; circles and ellipses as their circumscribed polygons (``planner.shapes``)."""
    from planner.shapes import shape_of

    return [(float(x), float(y)) for x, y in list(shape_of(obj).exterior.coords)[:-1]]


def detected_object(object_id: str, vertices: Sequence[Point]) -> SiteObject:
    """The site object of a detection (a polygon object, to be checked like any added one)."""
    return SiteObject(id=object_id, polygon=[(float(x), float(y)) for x, y in vertices])
