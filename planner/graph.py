"""The inspection graph of Section III: vertices, required edges E_R (each
with its waypoint polyline) and connectivity edges E_C.

Waypoints are data on the edge and add no vertices: that is the paper's order
of magnitude reduction in |V| over the subdivision graph of Easton & Burdick.
"""

from __future__ import annotations

from typing import Callable, Literal

import msgspec
import numpy as np
import shapely
from shapely import STRtree

from planner.geometry import (
    offset_ring,
    polyline_length,
    ring_feet,
    ring_slice,
    segments_cross_objects,
    segments_near,
    tangent_indices,
)
from planner.gvg import gvg_edges
from planner.mission import Mission
from planner.regions import inspection_regions, multiview_regions, region_hulls
from planner.shapes import shapes_of

__all__ = ["EdgeKind", "Vertex", "Edge", "InspectionGraph", "build_graph", "build_graph_timed"]

EdgeKind = Literal["gvg", "direct", "tangent", "boundary", "connect"]


class Vertex(msgspec.Struct, frozen=True):
    id: int
    x: float
    y: float


class Edge(msgspec.Struct, frozen=True):
    """An undirected edge.  ``waypoints`` runs from vertex ``u`` to vertex ``v``;
    ``cost`` is the length of that polyline."""

    id: int
    u: int
    v: int
    required: bool
    kind: EdgeKind
    cost: float
    objects: tuple[str, ...]
    """Ids of the objects this edge inspects (empty for connectivity edges)."""
    waypoints: tuple[tuple[float, float], ...]


class InspectionGraph(msgspec.Struct, frozen=True):
    """Vertex ids are their indices in ``vertices``; edge ids their indices in ``edges``."""

    vertices: tuple[Vertex, ...]
    edges: tuple[Edge, ...]
    depot: int
    inspection_regions: int
    multiview_regions: int


# --------------------------------------------------------------------------
# Construction (Section III)
# --------------------------------------------------------------------------

_RING_TOL = 1e-3
"""Rays start at r_min * (1 - _RING_TOL): the S_min polyline sits a hair outside r_min."""


class _Builder:
    """Collects vertices and edges; vertex keys deduplicate shared points."""

    def __init__(self) -> None:
        self.xy: list[tuple[float, float]] = []
        self.keys: dict[object, int] = {}
        self.edges: list[tuple[int, int, EdgeKind, tuple[str, ...], np.ndarray]] = []

    def vertex(self, key: object, p: np.ndarray) -> int:
        vid = self.keys.get(key)
        if vid is None:
            vid = self.keys[key] = len(self.xy)
            self.xy.append((float(p[0]), float(p[1])))
        return vid

    def edge(self, u: int, v: int, kind: EdgeKind, objects: tuple[str, ...], pts: np.ndarray) -> None:
        self.edges.append((u, v, kind, objects, pts))


def _cardinal(ring: np.ndarray) -> list[int]:
    idx = {int(np.argmax(ring[:, 0])), int(np.argmax(ring[:, 1])), int(np.argmin(ring[:, 0])), int(np.argmin(ring[:, 1]))}
    return sorted(idx)


def _rays(shape, j: int, ring: np.ndarray, tree, r_min: float, r_max: float) -> np.ndarray:
    """Sensor rays of object j's boundary samples (feet of the ring points): the
    part of each outward normal within the band and before the first other object."""
    feet, normal = ring_feet(shape, ring)
    full = shapely.linestrings(np.stack([feet, feet + r_max * normal], axis=1))
    reach = np.full(len(ring), r_max)
    ri, oi = tree.query(full, predicate="intersects")
    other = oi != j
    ri, oi = ri[other], oi[other]
    if len(ri):
        hit = shapely.intersection(full[ri], np.asarray(tree.geometries)[oi])
        t = shapely.distance(shapely.points(feet[ri]), hit)
        np.minimum.at(reach, ri, t)
    start = feet + r_min * (1.0 - _RING_TOL) * normal
    end = feet + np.maximum(reach, r_min)[:, None] * normal
    return np.stack([start, end], axis=1)


def _construct(mission: Mission, clock: Callable[[], float] | None) -> tuple[InspectionGraph, dict[str, float]]:
    timings: dict[str, float] = {}
    last = [clock() if clock else 0.0]

    def lap(name: str) -> None:
        if clock:
            now = clock()
            timings[name] = now - last[0]
            last[0] = now

    r_min, r_max = mission.sensor.r_min, mission.sensor.r_max
    objects = mission.objects
    ids = [o.id for o in objects]
    shapes = shapes_of(list(objects))
    tree = STRtree(shapes)
    sample = min(r_min / 5.0, (r_max - r_min) / 4.0)
    ring_spacing = min(r_min / 2.0, (r_max - r_min) / 2.0)
    lap("shapes")

    groups = inspection_regions(shapes, r_max)
    group_of = np.empty(len(shapes), dtype=int)
    for gi, g in enumerate(groups):
        group_of[list(g)] = gi
    hulls = region_hulls(shapes, groups, r_min)
    lap("inspection_regions")
    mv = multiview_regions(shapes, groups, hulls, r_max)
    mv_objects = sorted({j for m in mv for j in m.objects})
    lap("multiview_regions")

    gvg = gvg_edges(
        shapes, tree, mv_objects, group_of, hulls, r_min, r_max,
        spacing=sample, min_clearance=r_min * (1.0 + 2e-3), min_spur=3.0 * sample,
    )
    lap("gvg")

    b = _Builder()
    for c in gvg.chains:
        u = b.vertex(("gvg", c.u), gvg.nodes[c.u])
        v = b.vertex(("gvg", c.v), gvg.nodes[c.v])
        b.edge(u, v, "gvg", (ids[c.objects[0]], ids[c.objects[1]]), c.points)

    rings = [offset_ring(s, r_min, spacing=ring_spacing) for s in shapes]
    # Tangent candidates from every GVG cut point to the S_min curves of its objects.
    end_objects: dict[int, set[int]] = {}
    for c in gvg.chains:
        for node in (c.u, c.v):
            if gvg.degree[node] == 1:
                end_objects.setdefault(node, set()).update(c.objects)
    cand: list[tuple[int, int, int]] = []  # (node, object, ring index)
    for node, objs in end_objects.items():
        for j in objs:
            t = tangent_indices(gvg.nodes[node], rings[j])
            if t is not None:
                cand.extend((node, j, int(i)) for i in t)
    if cand:
        cs = np.array([gvg.nodes[n] for n, _, _ in cand])
        ce = np.array([rings[j][i] for _, j, i in cand])
        bad = segments_near(cs, ce, tree, r_min * (1.0 - 5e-4))
        cand = [c for c, bd in zip(cand, bad) if not bd]
    by_object: dict[int, list[int]] = {}
    for k, (_, j, _) in enumerate(cand):
        by_object.setdefault(j, []).append(k)
    lap("tangents")

    # Coverage of each S_min sample by the GVG and by the tangent candidates.
    gvg_lines = shapely.MultiLineString([c.points for c in gvg.chains]) if gvg.chains else None
    if gvg_lines is not None:
        shapely.prepare(gvg_lines)
    tan_lines = (
        shapely.linestrings(np.stack([np.array([gvg.nodes[n] for n, _, _ in cand]),
                                      np.array([rings[j][i] for _, j, i in cand])], axis=1))
        if cand else None
    )
    tan_tree = STRtree(tan_lines) if cand else None
    selected: list[int] = []
    plans: dict[int, list[tuple[int, int]] | None] = {}  # object -> boundary runs a -> b; None: whole loop
    for j in range(len(shapes)):
        ring = rings[j]
        splits = sorted({cand[k][2] for k in by_object.get(j, [])})
        if len(splits) < 2 or gvg_lines is None:
            plans[j] = None
            continue
        rays = shapely.linestrings(_rays(shapes[j], j, ring, tree, r_min, r_max))
        cov_g = shapely.intersects(rays, gvg_lines)
        ri, ti = tan_tree.query(rays, predicate="intersects")
        own = np.array([cand[t][1] == j for t in ti], dtype=bool) if len(ti) else np.zeros(0, dtype=bool)
        ri, ti = ri[own], ti[own]
        cov_t = np.zeros(len(ring), dtype=bool)
        cov_t[ri] = True
        covered = cov_g | cov_t
        n = len(ring)
        pieces = [(splits[k], splits[(k + 1) % len(splits)]) for k in range(len(splits))]
        dropped = []
        for a, c in pieces:
            idx = np.arange(a, (c if c > a else c + n) + 1) % n
            dropped.append(bool(covered[idx].all()))
        # Greedy cover of the dropped samples the GVG alone misses, by tangent edges.
        need = np.zeros(n, dtype=bool)
        for (a, c), dr in zip(pieces, dropped):
            if dr:
                idx = np.arange(a, (c if c > a else c + n) + 1) % n
                need[idx] = True
        need &= ~cov_g
        sets: dict[int, set[int]] = {}
        for r, t in zip(ri, ti):
            if need[r]:
                sets.setdefault(int(t), set()).add(int(r))
        todo = set(np.flatnonzero(need).tolist())
        chosen_ends: set[int] = set()
        while todo and sets:
            t = max(sets, key=lambda k: (len(sets[k] & todo), -k))
            gain = sets.pop(t) & todo
            if not gain:
                break
            todo -= gain
            selected.append(t)
            chosen_ends.add(cand[t][2])
        # Boundary runs: maximal chains of kept pieces, split at chosen tangent points.
        if not any(dropped):
            plans[j] = None
            continue
        runs: list[tuple[int, int]] = []
        k0 = dropped.index(True)
        order = [(k0 + 1 + s) % len(pieces) for s in range(len(pieces))]
        cur: list[tuple[int, int]] = []
        for k in order:
            if dropped[k]:
                if cur:
                    runs.append((cur[0][0], cur[-1][1]))
                    cur = []
                continue
            if cur and pieces[k][0] in chosen_ends:
                runs.append((cur[0][0], cur[-1][1]))
                cur = []
            cur.append(pieces[k])
        if cur:
            runs.append((cur[0][0], cur[-1][1]))
        plans[j] = runs
    lap("coverage_split")

    for t in selected:
        node, j, i = cand[t]
        u = b.vertex(("gvg", node), gvg.nodes[node])
        v = b.vertex(("ring", j, i), rings[j][i])
        b.edge(u, v, "tangent", (ids[j],), np.array([gvg.nodes[node], rings[j][i]]))
    for j in range(len(shapes)):
        ring = rings[j]
        runs = plans[j]
        if runs is None:  # the whole S_min loop: split at the four cardinal points
            card = _cardinal(ring)
            runs = [(card[k], card[(k + 1) % len(card)]) for k in range(len(card))]
        for a, c in runs:
            u = b.vertex(("ring", j, a), ring[a])
            v = b.vertex(("ring", j, c), ring[c])
            b.edge(u, v, "boundary", (ids[j],), ring_slice(ring, a, c))
    depot = b.vertex(("depot",), np.asarray(mission.depot.position, dtype=float))
    lap("boundary")

    xy = np.asarray(b.xy, dtype=float)
    iu, iv = np.triu_indices(len(xy), k=1)
    blocked = segments_cross_objects(xy[iu], xy[iv], objects, shapes)
    iu, iv = iu[~blocked], iv[~blocked]
    lap("connectivity")

    vertices = tuple(Vertex(i, x, y) for i, (x, y) in enumerate(b.xy))
    edges: list[Edge] = []
    for u, v, kind, objs, pts in b.edges:
        wp = tuple((float(x), float(y)) for x, y in pts)
        edges.append(Edge(len(edges), u, v, True, kind, polyline_length(pts), objs, wp))
    lengths = np.hypot(xy[iv, 0] - xy[iu, 0], xy[iv, 1] - xy[iu, 1])
    base = len(edges)
    edges.extend(
        Edge(base + k, int(u), int(v), False, "connect", float(c), (), (b.xy[u], b.xy[v]))
        for k, (u, v, c) in enumerate(zip(iu.tolist(), iv.tolist(), lengths.tolist()))
    )
    graph = InspectionGraph(tuple(vertices), tuple(edges), depot, len(groups), len(mv))
    lap("assemble")
    return graph, timings


def build_graph(mission: Mission) -> InspectionGraph:
    """The inspection graph of a mission (Section III).

    Parameters
    ----------
    mission : a validated mission (``planner.mission.load``).

    Returns
    -------
    InspectionGraph
        Required edges first (``gvg``, ``tangent``, ``boundary``), whose
        waypoint polylines together inspect every object boundary under the
        sensor model of Section II, then the connectivity edges (``connect``):
        every straight vertex-to-vertex segment that crosses no object.  The
        depot is a vertex.

    Notes
    -----
    In each truncated multiview region the GVG edges see two objects at once;
    the S_min curve of an object is split at the exterior tangent points from
    the GVG cut points, and a piece of it is dropped when the GVG and the
    tangent edges already inspect all of its boundary (checked on the
    sensor rays of dense boundary samples).  Objects without such a piece keep
    their whole S_min loop, split at its four cardinal extreme points.
    """
    return _construct(mission, None)[0]


def build_graph_timed(mission: Mission, clock: Callable[[], float]) -> tuple[InspectionGraph, dict[str, float]]:
    """``build_graph`` plus the duration of each step, measured with ``clock`` (seconds)."""
    return _construct(mission, clock)
