"""Intrusions: path pieces that enter an object (the "no path enters an object" invariant).

Williams & Burdick (ICRA 2006), Section II: robots move in the free space
around convex objects.  A path segment (or a single-waypoint path) meeting the
interior of an object shrunk by ``SHRINK`` (1e-6) of its size is reported, one
``Intrusion`` per run of consecutive segments of one path inside one object, at
its entry point; touching or grazing is no intrusion.
"""

from __future__ import annotations

from typing import Sequence

import msgspec
import numpy as np
import shapely

from planner.projection import ConvexBoundary, prepare_objects, prepare_paths
from planner.schema import SiteObject

__all__ = ["Intrusion", "path_intrusions", "find_intrusions"]

Point = tuple[float, float]


class Intrusion(msgspec.Struct, frozen=True):
    """A path piece that enters an object: ``paths[path_index]`` enters ``object_id`` at ``point``."""

    path_index: int
    object_id: str
    point: Point


def find_intrusions(objs: list[ConvexBoundary], paths: list[np.ndarray]) -> list[Intrusion]:
    """:func:`path_intrusions` on prepared objects and paths."""
    if not objs:
        return []
    starts, ends, owner = [], [], []  # segment ends and (path index, segment index)
    for k, arr in enumerate(paths):
        if len(arr) == 1:
            starts.append(arr)
            ends.append(arr)
            owner.append(np.array([[k, 0]]))
        elif len(arr) >= 2:
            starts.append(arr[:-1])
            ends.append(arr[1:])
            owner.append(np.column_stack([np.full(len(arr) - 1, k), np.arange(len(arr) - 1)]))
    if not starts:
        return []
    A, B = np.concatenate(starts), np.concatenate(ends)
    own = np.concatenate(owner).tolist()
    point = np.all(A == B, axis=1)
    geoms = np.empty(len(A), dtype=object)
    geoms[point] = shapely.points(A[point])
    geoms[~point] = shapely.linestrings(np.stack([A[~point], B[~point]], axis=1))
    owner = own
    tree = shapely.STRtree(np.asarray([o.shrunk for o in objs], dtype=object))
    gi, oi = tree.query(geoms, predicate="intersects")
    hits = sorted((owner[g][0], o, owner[g][1], g) for g, o in zip(gi.tolist(), oi.tolist()))
    runs = []
    prev = None
    for k, o, j, g in hits:
        if prev is not None and prev[0] == k and prev[1] == o and prev[2] == j - 1:
            prev = (k, o, j)
            continue
        prev = (k, o, j)
        runs.append((k, j, objs[o].id, o, g))
    runs.sort()  # along each path, then by object id
    out: list[Intrusion] = []
    for k, j, _, o, g in runs:
        start = paths[k][j]
        inter = shapely.intersection(geoms[g], objs[o].shrunk)
        coords = shapely.get_coordinates(inter)
        if len(coords):
            pt = coords[np.argmin(np.hypot(*(coords - start).T))]
        else:
            pt = start
        out.append(Intrusion(path_index=k, object_id=objs[o].id, point=(float(pt[0]), float(pt[1]))))
    return out


def path_intrusions(objects: Sequence[SiteObject], paths: Sequence[Sequence[Point]]) -> list[Intrusion]:
    """Path pieces that enter an object's interior.

    One :class:`Intrusion` per run of consecutive segments of one path meeting
    one object, at the point where the run enters it.  Objects are shrunk by
    1e-6 of their size first, so a path that touches or grazes an object is no
    intrusion.  Single-waypoint paths are points.  Sorted by path index, then
    object id.

    Raises
    ------
    PlannerError
        Duplicate ids, bad shapes or non-finite waypoints.
    """
    return find_intrusions(prepare_objects(objects), prepare_paths(paths))
