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
from planner.schema import Mission, SiteObject

__all__ = ["sightings", "outline", "detected_object", "discover"]

Point = tuple[float, float]


def _samples(path: Sequence[Point], spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """The polyline's points, each segment cut into pieces of at most ``spacing``, and their
    distance along the path."""
    P = np.asarray(path, dtype=float).reshape(-1, 2)
    if len(P) < 2:
        return P, np.zeros(len(P))
    out, along, s0 = [P[:1]], [np.zeros(1)], 0.0
    for a, b in zip(P[:-1], P[1:]):
        length = float(np.hypot(*(b - a)))
        n = max(1, math.ceil(length / spacing))
        t = np.arange(1, n + 1, dtype=float) / n
        out.append(a + t[:, None] * (b - a))
        along.append(s0 + t * length)
        s0 += length
    return np.concatenate(out), np.concatenate(along)


def sightings(path: Sequence[Point], unknown: Sequence[SiteObject], others: Sequence[SiteObject], r_max: float,
              *, spacing: float | None = None) -> list[tuple[str, Point, float]]:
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
    list of (object id, path point, distance along the path)
        Each seen unknown object once, with the first path point it was seen from.
    """
    if not unknown or not len(path):
        return []
    X, along = _samples(path, spacing if spacing is not None else r_max / 16.0)
    objs = prepare_objects(list(unknown) + [o for o in others if o.id not in {u.id for u in unknown}])
    found: list[tuple[int, str, Point, float]] = []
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
            found.append((k, obj.id, (float(X[k, 0]), float(X[k, 1])), float(along[k])))
    found.sort(key=lambda f: f[0])
    return [(oid, q, s) for _k, oid, q, s in found]


def outline(obj: SiteObject) -> list[Point]:
    """The object's convex outline as polygon vertices (counter-clockwise, not closed): what a
    perception stack reports; circles and ellipses as their circumscribed polygons (``planner.shapes``)."""
    from planner.shapes import shape_of

    return [(float(x), float(y)) for x, y in list(shape_of(obj).exterior.coords)[:-1]]


def detected_object(object_id: str, vertices: Sequence[Point]) -> SiteObject:
    """The site object of a detection (a polygon object, to be checked like any added one)."""
    return SiteObject(id=object_id, polygon=[(float(x), float(y)) for x, y in vertices])


def _time_at(waypoints: Sequence[Point], times: Sequence[float], s: float) -> float:
    """When a path recorded as (waypoint, time) pairs first reached distance ``s`` along it."""
    P = np.asarray(waypoints, dtype=float).reshape(-1, 2)
    if len(P) < 2:
        return float(times[0]) if len(times) else 0.0
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(P, axis=0).T))])
    i = int(np.clip(np.searchsorted(cum, s, side="left"), 1, len(P) - 1))
    seg = cum[i] - cum[i - 1]
    f = 0.0 if seg <= 0 else min(max((s - cum[i - 1]) / seg, 0.0), 1.0)
    return float(times[i - 1] + f * (times[i] - times[i - 1]))


def discover(mission: Mission, world: Sequence[SiteObject], events: Sequence, run):
    """``simulate --world``: the offline mission in which the robots detect the world's objects.

    ``run(events)`` is the simulator (``planner.simulate.simulate`` with everything else bound);
    its result's robots are the driven paths with their times.  The earliest sighting
    (:func:`sightings`) of an object neither the mission nor an ``add_object`` event holds becomes
    an ``add_object`` event at that instant, and the mission is simulated again: the simulator is
    deterministic, so the run is unchanged up to that instant, and sightings come in time order.
    A detection that breaks the spacing rules (``planner.preconditions.check_new_objects``) is
    refused.  Returns ``(events, result, refused)``, ``refused`` the reasons, one per object.
    """
    import msgspec

    from planner.errors import MissionError
    from planner.events import Event
    from planner.preconditions import check_new_objects

    events = list(events)
    handled: set[str] = set()
    refused: list[str] = []
    by_id = {o.id: o for o in world}
    while True:
        result = run(events)
        known = list(mission.objects) + [o for e in events if e.kind == "add_object" for o in e.objects]
        held = {o.id for o in known}
        unknown = [o for o in world if o.id not in held and o.id not in handled]
        first = None
        for r in result.robots if unknown else ():
            for oid, _q, s in sightings(r.waypoints, unknown, known, mission.sensor.r_max):
                t = _time_at(r.waypoints, r.times, s)
                if first is None or (t, r.robot) < first[:2]:
                    first = (t, r.robot, oid)
        if first is None:
            return events, result, refused
        t, robot, oid = first
        handled.add(oid)
        obj = detected_object(oid, outline(by_id[oid]))
        try:
            check_new_objects(msgspec.structs.replace(mission, objects=known), [obj], f"detection by {robot}")
        except MissionError as exc:
            refused.append(str(exc))
            continue
        events.append(Event(t, "add_object", objects=(obj,), source=f"{oid} detected by {robot}"))
