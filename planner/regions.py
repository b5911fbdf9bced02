"""Inspection and multiview regions (Williams & Burdick, ICRA 2006, Section III).

* An object's *visibility region* is the set of points within r_max of it
  (outside the object).  The *inspection regions* P_i are the connected
  components of the union of the visibility regions; two objects share one
  exactly when a chain of objects links them with gaps of at most 2 r_max.
* The *multiview regions* M_i are the connected components of the set where
  two or more visibility regions intersect.  Each is truncated to
  M_i ∩ hull(S_min curves of the objects of its P_i): outside that hull a robot
  simply follows the S_min curves.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import shapely
from shapely import STRtree
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry

from planner.geometry import offset_region

__all__ = ["MultiviewRegion", "inspection_regions", "multiview_pairs", "region_hulls", "multiview_regions"]

_MV_QUAD_SEGS = 8
"""Visibility regions for the multiview polygons only need a coarse circle."""


@dataclass(frozen=True)
class MultiviewRegion:
    """One multiview region M_i: its polygon, its truncated polygon and objects."""

    region: int
    """Index of the inspection region P_i that contains it."""
    objects: tuple[int, ...]
    """Indices of the objects whose visibility regions overlap in it."""
    polygon: BaseGeometry
    truncated: BaseGeometry


def _components(n: int, pairs: np.ndarray) -> list[tuple[int, ...]]:
    parent = list(range(n))

    def find(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for a, b in pairs:
        ra, rb = find(int(a)), find(int(b))
        if ra != rb:
            parent[max(ra, rb)] = min(ra, rb)
    groups: dict[int, list[int]] = {}
    for i in range(n):
        groups.setdefault(find(i), []).append(i)
    return sorted((tuple(g) for g in groups.values()), key=lambda g: g[0])


def multiview_pairs(shapes: Sequence[Polygon], r_max: float) -> np.ndarray:
    """``(m, 2)`` array of object index pairs ``j < k`` whose visibility regions meet."""
    if len(shapes) < 2:
        return np.zeros((0, 2), dtype=int)
    tree = STRtree(list(shapes))
    a, b = tree.query(list(shapes), predicate="dwithin", distance=2.0 * r_max)
    keep = a < b
    return np.column_stack([a[keep], b[keep]]).astype(int)


def inspection_regions(shapes: Sequence[Polygon], r_max: float) -> list[tuple[int, ...]]:
    """The inspection regions P_i as sorted tuples of object indices.

    Parameters
    ----------
    shapes : object polygons.
    r_max : outer sensor range.

    Returns
    -------
    Groups of object indices, ordered by their smallest index.
    """
    return _components(len(shapes), multiview_pairs(shapes, r_max))


def region_hulls(shapes: Sequence[Polygon], groups: Sequence[Sequence[int]], r_min: float) -> list[Polygon]:
    """Convex hull of the S_min curves of each group's objects."""
    return [
        shapely.convex_hull(shapely.union_all([offset_region(shapes[j], r_min) for j in g]))
        for g in groups
    ]


def multiview_regions(
    shapes: Sequence[Polygon],
    groups: Sequence[Sequence[int]],
    hulls: Sequence[Polygon],
    r_max: float,
) -> list[MultiviewRegion]:
    """The multiview regions M_i and their truncation to the hull of their P_i.

    Parameters
    ----------
    shapes : object polygons.
    groups : inspection regions (from ``inspection_regions``).
    hulls : per group, the hull of its S_min curves (from ``region_hulls``).
    r_max : outer sensor range.
    """
    pairs = multiview_pairs(shapes, r_max)
    if len(pairs) == 0:
        return []
    group_of = np.empty(len(shapes), dtype=int)
    for gi, g in enumerate(groups):
        group_of[list(g)] = gi
    used = np.unique(pairs)
    # Plain buffers: vertices on the true offset, chords inside it, so M_i never
    # claims a point farther than r_max from its objects.
    vis = {int(j): shapely.buffer(shapes[j], r_max, quad_segs=_MV_QUAD_SEGS) for j in used}
    lenses = shapely.intersection(
        np.array([vis[int(a)] for a, _ in pairs]), np.array([vis[int(b)] for _, b in pairs])
    )
    shapes_arr = np.asarray(list(shapes), dtype=object)
    shape_tree = STRtree(shapes_arr)
    out: list[MultiviewRegion] = []
    for gi in np.unique(group_of[pairs[:, 0]]):
        sel = group_of[pairs[:, 0]] == gi
        lens_union = shapely.union_all(lenses[sel])
        # Only objects near the lenses can cut them: subtracting the union of
        # all objects from every region's lenses made this quadratic in the site.
        near = shape_tree.query(lens_union)
        mv = shapely.difference(lens_union, shapely.union_all(shapes_arr[np.sort(near)]))
        parts = list(getattr(mv, "geoms", [mv]))
        lens_tree = STRtree(lenses[sel])
        sel_pairs = pairs[sel]
        for part in parts:
            if part.is_empty or part.area <= 0.0:
                continue
            hit = lens_tree.query(part, predicate="intersects")
            objs = tuple(sorted({int(x) for x in sel_pairs[hit].ravel()}))
            out.append(
                MultiviewRegion(
                    region=int(gi),
                    objects=objs,
                    polygon=part,
                    truncated=shapely.intersection(part, hulls[gi]),
                )
            )
    return out
