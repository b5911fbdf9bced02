"""The subdivision graph of Easton & Burdick (ICRA 2005), the baseline of Section III.

Williams & Burdick (ICRA 2006, Section III) compare their inspection graph
with this one: vertices are placed along every object's offset curve S_min at
a fixed step, the required edges are the consecutive pieces of each curve, and
every straight vertex-to-vertex segment that crosses no object is a
connectivity edge, except those longer than a weeding distance.  Waypoints of
the required edges follow S_min, so the two graphs inspect the same boundary;
the point of the comparison is the number of vertices.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from planner.errors import PlannerError
from planner.geometry import offset_ring, polyline_length, segments_cross_objects
from planner.graph import Edge, InspectionGraph, Vertex
from planner.mission import Mission
from planner.regions import inspection_regions, multiview_pairs
from planner.shapes import shapes_of

__all__ = ["subdivision_graph"]


def subdivision_graph(mission: Mission, *, step: float = 5.0, weed: float = 50.0) -> InspectionGraph:
    """The Easton & Burdick (2005) graph of ``mission``.

    Parameters
    ----------
    mission : a validated mission.
    step : arc length between consecutive vertices on each S_min curve (> 0).
    weed : connectivity edges longer than this are dropped (> 0).

    Returns
    -------
    InspectionGraph
        Required ``boundary`` edges (pieces of S_min between consecutive
        vertices) first, then ``connect`` edges; the depot is the last vertex.
        ``multiview_regions`` counts the pairs of objects whose visibility
        regions meet (this graph has no region structure of its own).
    """
    if not (step > 0 and math.isfinite(step)) or not (weed > 0 and math.isfinite(weed)):
        raise PlannerError(f"subdivision graph: step ({step}) and weed ({weed}) must be positive and finite")
    r_min, r_max = mission.sensor.r_min, mission.sensor.r_max
    shapes = shapes_of(list(mission.objects))
    xy: list[np.ndarray] = []
    edges: list[Edge] = []
    base = 0
    for obj, shape in zip(mission.objects, shapes):
        ring = offset_ring(shape, r_min)
        closed = np.vstack([ring, ring[:1]])
        seg = np.hypot(*np.diff(closed, axis=0).T)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        n = max(3, int(round(s[-1] / step)))
        marks = np.linspace(0.0, s[-1], n + 1)[:-1]
        pts = np.column_stack([np.interp(marks, s, closed[:, 0]), np.interp(marks, s, closed[:, 1])])
        xy.append(pts)
        for k in range(n):
            a, b = marks[k], (marks[k + 1] if k + 1 < n else s[-1])
            inner = closed[(s > a) & (s < b)]
            end = pts[(k + 1) % n]
            wp = np.vstack([pts[k], inner, end])
            edges.append(
                Edge(len(edges), base + k, base + (k + 1) % n, True, "boundary", polyline_length(wp),
                     (obj.id,), tuple((float(x), float(y)) for x, y in wp))
            )
        base += n
    xy.append(np.asarray([mission.depot.position], dtype=float))
    allxy = np.vstack(xy)
    depot = len(allxy) - 1
    pairs = cKDTree(allxy).query_pairs(weed, output_type="ndarray")
    if len(pairs):
        iu, iv = pairs[:, 0], pairs[:, 1]
        free = ~segments_cross_objects(allxy[iu], allxy[iv], mission.objects, shapes)
        iu, iv = iu[free], iv[free]
        cost = np.hypot(*(allxy[iv] - allxy[iu]).T)
        for u, v, c in zip(iu.tolist(), iv.tolist(), cost.tolist()):
            edges.append(
                Edge(len(edges), u, v, False, "connect", c, (),
                     ((float(allxy[u, 0]), float(allxy[u, 1])), (float(allxy[v, 0]), float(allxy[v, 1]))))
            )
    vertices = tuple(Vertex(i, float(x), float(y)) for i, (x, y) in enumerate(allxy))
    return InspectionGraph(
        vertices, tuple(edges), depot, len(inspection_regions(shapes, r_max)), len(multiview_pairs(shapes, r_max))
    )
