"""The inspection graph of Section III: vertices, required edges E_R (each
with its waypoint polyline) and connectivity edges E_C.

Waypoints are data on the edge and add no vertices: that is the paper's order
of magnitude reduction in |V| over the subdivision graph of Easton & Burdick.

Construction (Williams & Burdick, ICRA 2006, Section III), one module per step:

1. offset curves S_min / S_max (``planner.geometry``);
2. inspection regions P_i and multiview regions M_i, truncated to the hull of
   the S_min curves of P_i (``planner.regions``);
3. GVG edges inside the truncated multiview regions, with vertices at
   junctions and cut points (``planner.gvg``);
4. tangent edges from each GVG cut point to the exterior tangent points on
   S_j,min, and direct edges between two cut points of one object; S_j,min is
   split at the tangent points and each piece is kept as a boundary-following
   edge unless the GVG, tangent and direct edges already inspect all of it
   (decided on the sensor rays of S_min samples, so the union of E_R inspects
   100% of every boundary); tangent and direct edges are required only where
   that decision needs them (weighted greedy cover);
5. an object with no such piece keeps its whole S_min loop, split at its four
   cardinal extreme points;
6. the depot vertex, and the connectivity edges: the complete graph on the
   vertices minus every straight segment that meets an object (on large sites
   found by ``planner.visibility.free_pairs`` without testing all V^2 / 2
   segments; the same edges).  Beyond the paper, on site-scale graphs they are
   thinned to a 1 % greedy spanner (``CONNECT_SPANNER_MIN``; the graph's
   ``stretch``).

That is ``graph="paper"``.  The default, ``graph="cover"`` (beyond the paper),
replaces the required edges of steps 4-5 by the cheapest cover out of all the
GVG, tangent and direct candidates, pieces of every S_min curve and the outer
common tangents of close pairs (``planner.cover``; an arc around a sharp
polygon corner, which inspects the corner point only, is left out); step 6 is
the same.
"""

from __future__ import annotations

import heapq
from typing import Callable, Literal, NamedTuple, Sequence

import msgspec
import numpy as np
import shapely
from shapely import STRtree
from shapely.geometry import Polygon

from planner.cover_variants import COVER_VARIANTS, CoverName
from planner.geometry import (
    offset_ring,
    polyline_length,
    ring_slice,
    segments_cross_objects,
    segments_near,
    tangent_indices,
    unwrap_ring_run,
)
from planner.mission import Mission
from planner.spanner import SPANNER_MIN_EDGES, SPANNER_STRETCH, path_spanner_edges
from planner.regions import inspection_regions, multiview_regions, region_hulls
from planner.shapes import shapes_of
from planner.visibility import free_pairs

__all__ = ["EdgeKind", "Vertex", "Edge", "GraphKind", "InspectionGraph", "GRAPH_STEPS", "MissionGraphs", "driven_waypoints", "build_graph",
           "build_graph_timed"]

GRAPH_STEPS = (
    "shapes", "inspection_regions", "multiview_regions", "gvg", "tangents", "coverage_split", "boundary",
    "connectivity", "assemble",
)
"""The construction steps, in order: the keys of ``build_graph_timed``'s timings."""

_OWN_STEPS = GRAPH_STEPS[GRAPH_STEPS.index("boundary"):]
"""The steps each cover's graph runs itself; :class:`MissionGraphs` shares the ones before."""

EdgeKind = Literal["gvg", "direct", "tangent", "boundary", "connect"]


class Vertex(msgspec.Struct, frozen=True, gc=False):
    id: int
    x: float
    y: float


class Edge(msgspec.Struct, frozen=True, gc=False):
    """An undirected edge.  ``waypoints`` runs from vertex ``u`` to vertex ``v``;
    ``cost`` is the length of that polyline.

    Not tracked by the garbage collector (it holds only numbers, strings and
    tuples of them, so it is never part of a cycle): a 1,000-object site has
    580,000 edges, and tracking them made building them 4x slower."""

    id: int
    u: int
    v: int
    required: bool
    kind: EdgeKind
    cost: float
    objects: tuple[str, ...]
    """Ids of the objects this edge inspects (empty for connectivity edges)."""
    waypoints: tuple[tuple[float, float], ...]


def driven_waypoints(edge: Edge, start: int) -> list[tuple[float, float]]:
    """``edge.waypoints`` in the order a robot drives them from vertex ``start``.

    They are stored u -> v; driven from v they are reversed (a self-loop is
    driven as stored).  Empty when the edge has no waypoints."""
    pts = [(float(x), float(y)) for x, y in edge.waypoints]
    if start == edge.v and edge.u != edge.v:
        pts.reverse()
    return pts


class InspectionGraph(msgspec.Struct, frozen=True):
    """Vertex ids are their indices in ``vertices``; edge ids their indices in ``edges``.

    ``stretch`` is 1 when the connectivity edges are every free vertex pair
    (Section III); on a site-scale graph they are a greedy spanner of those
    (``CONNECT_SPANNER_MIN``), and shortest paths over the graph are then
    within ``stretch`` of those over the complete free-pair graph."""

    vertices: tuple[Vertex, ...]
    edges: tuple[Edge, ...]
    depot: int
    inspection_regions: int
    multiview_regions: int
    stretch: float = 1.0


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
    """The extreme points of a loop in +x, +y, -x, -y (middle of a flat extreme side)."""
    idx = set()
    span = float(np.ptp(ring, axis=0).max()) or 1.0
    for values in (ring[:, 0], ring[:, 1], -ring[:, 0], -ring[:, 1]):
        top = np.flatnonzero(values >= values.max() - 1e-9 * span)
        top = unwrap_ring_run(top, len(ring))
        idx.add(int(top[len(top) // 2]) % len(ring))
    return sorted(idx)


def _rays(
    shapes: Sequence[Polygon], owners: Sequence[int], rings: Sequence[np.ndarray], tree: STRtree,
    r_min: float, r_max: float,
) -> np.ndarray:
    """Sensor rays of the boundary samples of the objects ``owners`` (the feet
    of their S_min ring points): the part of each outward normal inside the
    band [r_min, r_max], cut before the first other object it meets.  The far
    end is pulled in by ``_RING_TOL`` so that a crossing counted here is robust
    against the tolerance of the coverage check."""
    ring = np.concatenate([rings[j] for j in owners])
    owner = np.concatenate([np.full(len(rings[j]), j) for j in owners])
    bounds = np.array([shapes[j].exterior for j in owners], dtype=object)
    per = np.repeat(bounds, [len(rings[j]) for j in owners])
    pts = shapely.points(ring)
    feet = shapely.get_coordinates(shapely.line_interpolate_point(per, shapely.line_locate_point(per, pts)))
    d = ring - feet
    norm = np.hypot(d[:, 0], d[:, 1])
    norm[norm == 0.0] = 1.0
    normal = d / norm[:, None]
    full = shapely.linestrings(np.stack([feet, feet + r_max * normal], axis=1))
    reach = np.full(len(ring), r_max)
    ri, oi = tree.query(full, predicate="intersects")
    other = oi != owner[ri]
    ri, oi = ri[other], oi[other]
    if len(ri):
        hit = shapely.intersection(full[ri], np.asarray(tree.geometries)[oi])
        t = shapely.distance(shapely.points(feet[ri]), hit)
        np.minimum.at(reach, ri, t)
    start = feet + r_min * (1.0 - _RING_TOL) * normal
    end = feet + np.maximum(reach * (1.0 - _RING_TOL), r_min)[:, None] * normal
    return np.stack([start, end], axis=1)


def _plan_boundaries(shapes, tree, rings, gvg, cand, direct, by_object, r_min, r_max):
    """Decide which pieces of each S_min curve stay required.

    An object's S_min curve is cut at the tangent points of ``cand``.  A piece
    is dropped when, for every two consecutive boundary samples in it, one
    and the same GVG chain or tangent candidate crosses both samples' sensor
    rays (one polyline crossing neighbouring rays covers the boundary between
    them).  Tangent candidates (index k) and direct candidates (index
    len(cand) + k) are then chosen greedily to cover what the GVG leaves.
    Returns the chosen indices and, per object, its boundary runs ``(a, b)``
    (ring indices), or ``None`` for the whole loop.
    """
    plans: dict[int, list[tuple[int, int]] | None] = {j: None for j in range(len(shapes))}
    selected: list[int] = []
    owners = [j for j in range(len(shapes)) if len({cand[k][2] for k in by_object.get(j, [])}) >= 2]
    if not owners or not gvg.chains:
        return selected, plans
    # Sensor rays at S_min samples about ``step`` apart, tangent points included.
    step = min(r_min, r_max - r_min) / 4.0
    sample: dict[int, np.ndarray] = {}
    for j in owners:
        ring = rings[j]
        seg = np.hypot(*np.diff(np.vstack([ring, ring[:1]]), axis=0).T)
        s_at = np.concatenate([[0.0], np.cumsum(seg)[:-1]])
        bucket = np.floor(s_at / step).astype(int)
        keep = np.flatnonzero(np.diff(bucket, prepend=-1) != 0)
        sample[j] = np.union1d(keep, [cand[k][2] for k in by_object[j]])
    pos = {j: {int(i): p for p, i in enumerate(sample[j].tolist())} for j in owners}
    sub = {j: rings[j][sample[j]] for j in owners}
    rays = shapely.linestrings(_rays(shapes, owners, sub, tree, r_min, r_max))
    sizes = np.array([len(sample[j]) for j in owners])
    offset = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    owner = np.repeat(np.array(owners), sizes)
    local = np.arange(len(owner)) - np.repeat(offset, sizes)
    nxt = np.repeat(offset, sizes) + (local + 1) % np.repeat(sizes, sizes)
    n_chain = len(gvg.chains)
    lines = [shapely.LineString(c.points) for c in gvg.chains]
    lines += [shapely.LineString([gvg.nodes[n], rings[j][i]]) for n, j, i in cand]
    lines += [shapely.LineString([gvg.nodes[a], gvg.nodes[b]]) for a, b, _ in direct]
    line_obj = np.array([-1] * n_chain + [j for _, j, _ in cand] + [j for _, _, j in direct])
    aux_nodes = [(n,) for n, _, _ in cand] + [(a, b) for a, b, _ in direct]
    ri, li = STRtree(lines).query(rays, predicate="intersects")
    ok = (line_obj[li] < 0) | (line_obj[li] == owner[ri])
    ri, li = ri[ok], li[ok]
    # A tangent candidate touches its S_min sample's ray at its very end, which
    # the intersection test may miss by rounding: add those crossings.
    ray_of = {j: o for j, o in zip(owners, offset.tolist())}
    own_r = [ray_of[j] + pos[j][i] for _, j, i in cand if j in ray_of]
    own_l = [n_chain + k for k, (_, j, _) in enumerate(cand) if j in ray_of]
    ri = np.concatenate([ri, np.asarray(own_r, dtype=ri.dtype)])
    li = np.concatenate([li, np.asarray(own_l, dtype=li.dtype)])
    # Per ray: node -> (a chain at that node crosses the ray, tangents from that node crossing it).
    at: dict[int, dict[int, list]] = {}
    for r, ln in zip(ri.tolist(), li.tolist()):
        d = at.setdefault(r, {})
        if ln < n_chain:
            for node in (gvg.chains[ln].u, gvg.chains[ln].v):
                d.setdefault(node, [False, set()])[0] = True
        else:
            for node in aux_nodes[ln - n_chain]:
                d.setdefault(node, [False, set()])[1].add(ln - n_chain)
    # A step from a sample to the next is covered when the polylines crossing
    # the two rays are one and the same or meet at a GVG node.
    step_gvg = np.zeros(len(owner), dtype=bool)
    step_any = np.zeros(len(owner), dtype=bool)
    tan_steps: dict[int, list[int]] = {}
    nxt_list = nxt.tolist()
    for r, d1 in at.items():
        d2 = at.get(nxt_list[r])
        if not d2:
            continue
        opts: set[int] = set()
        free = False
        for node, (c1, t1) in d1.items():
            hit = d2.get(node)
            if hit is None:
                continue
            c2, t2 = hit
            if c1 and c2:
                free = True
                break
            if c2:
                opts |= t1
            if c1:
                opts |= t2
            opts |= t1 & t2
        if free:
            step_gvg[r] = step_any[r] = True
        elif opts:
            step_any[r] = True
            for t in opts:
                tan_steps.setdefault(t, []).append(r)
    chosen: set[int] = set()
    need_all: set[int] = set()
    dropped_of: dict[int, tuple[list[tuple[int, int]], list[bool]]] = {}
    for j, off, n in zip(owners, offset.tolist(), sizes.tolist()):
        splits = sorted({cand[k][2] for k in by_object[j]})
        pieces = [(splits[k], splits[(k + 1) % len(splits)]) for k in range(len(splits))]
        dropped = []
        for a, c in pieces:
            pa, pc = pos[j][a], pos[j][c]
            steps = off + np.arange(pa, pc if pc > pa else pc + n) % n
            dropped.append(bool(step_any[steps].all()))
            if dropped[-1]:
                need_all.update((steps[~step_gvg[steps]]).tolist())
        dropped_of[j] = (pieces, dropped)
    sets = {t: set(v) & need_all for t, v in tan_steps.items()}
    # Weighted greedy set cover: most newly covered steps per unit length.
    # Lazy evaluation (a set's gain only shrinks as steps get covered): the
    # heap's top, once re-scored and still on top, is the set a full scan
    # would pick, ties to the lowest index as before.
    aux_len = {t: max(float(lines[n_chain + t].length), 1e-9) for t in sets}
    todo = set(need_all)
    heap = [(-len(v) / aux_len[t], t) for t, v in sets.items()]
    heapq.heapify(heap)
    while todo and heap:
        score, t = heap[0]
        fresh = -len(sets[t] & todo) / aux_len[t]
        if fresh != score:
            heapq.heapreplace(heap, (fresh, t))
            continue
        heapq.heappop(heap)
        gain = sets.pop(t) & todo
        if not gain:
            break
        todo -= gain
        selected.append(t)
        chosen.add(t)
    ends_of_object: dict[int, set[int]] = {}
    for t in chosen:
        if t < len(cand):
            ends_of_object.setdefault(cand[t][1], set()).add(cand[t][2])
    for j, (pieces, dropped) in dropped_of.items():
        if not any(dropped):
            continue
        ends = ends_of_object.get(j, set())
        runs: list[tuple[int, int]] = []
        k0 = dropped.index(True)
        cur: list[tuple[int, int]] = []
        for s in range(len(pieces)):
            k = (k0 + 1 + s) % len(pieces)
            if dropped[k] or (cur and pieces[k][0] in ends):
                if cur:
                    runs.append((cur[0][0], cur[-1][1]))
                    cur = []
            if not dropped[k]:
                cur.append(pieces[k])
        if cur:
            runs.append((cur[0][0], cur[-1][1]))
        plans[j] = runs
    return selected, plans


GraphKind = Literal["cover", "paper"]
"""Which required edges: ``cover`` (default, beyond the paper: ``planner.cover``) or ``paper`` (Section III)."""



_DIRECT_TEST_MAX = 600
"""Up to this many vertices every pair's segment is tested directly (cheaper
than the z-buffer of ``planner.visibility.free_pairs`` there; same pairs)."""


def _free_pairs(xy: np.ndarray, objects, shapes) -> tuple[np.ndarray, np.ndarray]:
    """Every vertex pair whose straight segment meets no object (the connectivity of Section III)."""
    if len(xy) > _DIRECT_TEST_MAX:
        return free_pairs(xy, objects, shapes)
    iu, iv = np.triu_indices(len(xy), k=1)
    blocked = segments_cross_objects(xy[iu], xy[iv], objects, shapes)
    return iu[~blocked], iv[~blocked]


CONNECT_SPANNER_MIN = SPANNER_MIN_EDGES
"""From this many edges on (required plus free pairs) the connectivity edges
are thinned to a greedy path spanner of stretch ``SPANNER_STRETCH``
(``planner.spanner.path_spanner_edges``, required edges always kept): the
1,000-object field's 1,346,514 free pairs become 65,644 edges, every graph
distance provably within 1 % of the complete graph's, and the graph, its
network and every process holding them (supervisor, agents) get 20x smaller.
Below it (every shipped mission, so the paper's |V| / |E| comparison) all
free pairs are kept."""


def _connectivity(xy: np.ndarray, required, objects, shapes) -> tuple[np.ndarray, np.ndarray, float]:
    """The connectivity edges ``(iu, iv)`` and the distance stretch they keep (Section III)."""
    iu, iv = _free_pairs(xy, objects, shapes)
    if len(iu) + len(required) < CONNECT_SPANNER_MIN:
        return iu, iv, 1.0
    ru = np.array([e[0] for e in required], dtype=np.int64)
    rv = np.array([e[1] for e in required], dtype=np.int64)
    rc = np.array([polyline_length(e[4]) for e in required], dtype=float)
    fc = np.hypot(xy[iv, 0] - xy[iu, 0], xy[iv, 1] - xy[iu, 1])
    keep = path_spanner_edges(
        len(xy), np.concatenate([ru, iu]), np.concatenate([rv, iv]), np.concatenate([rc, fc]), SPANNER_STRETCH, xy,
        np.arange(len(ru) + len(iu)) < len(ru),
    )[len(ru):]
    return iu[keep], iv[keep], SPANNER_STRETCH


class _Shared(NamedTuple):
    """What the graphs of one mission have in common, whatever the cover (Section III up to
    the candidates): its shapes, regions, GVG, S_min curves and tangent / direct candidates."""

    shapes: list
    tree: STRtree
    groups: list
    mv: list
    gvg: object
    rings: list
    cand: list
    direct: list
    selected: list
    plans: list


class MissionGraphs:
    """The inspection graphs of one mission under one or several covers (Section III; beyond
    the paper for the cover graph), built one at a time, sharing what they have in common.

    ``planner.cover_choice`` builds the graph of each of four covers.  Their shapes, regions,
    GVG and tangent candidates are the same, and so is what each candidate piece inspects
    (``planner.cover.CoverCandidates``), so those are computed by the first :meth:`build` and
    reused by the others; each graph is the one ``build_graph`` returns for its cover.
    A value cache, no IO: pure like the rest of the planner.

    Parameters
    ----------
    mission : a validated mission (``planner.mission.load``).
    covers : the covers that will be built (``COVER_VARIANTS`` names).
    graph : "cover" or "paper" (:func:`build_graph`).
    """

    def __init__(self, mission: Mission, covers: Sequence[CoverName] = ("standard",), graph: GraphKind = "cover"):
        self.mission, self.covers, self.graph = mission, tuple(covers), graph
        self._shared: _Shared | None = None
        self._cands = None  # planner.cover.CoverCandidates of every cover, made by the first cover graph

    def steps(self) -> tuple[str, ...]:
        """The steps (``GRAPH_STEPS``) the next :meth:`build` runs: the shared ones once."""
        return GRAPH_STEPS if self._shared is None else _OWN_STEPS

    def build(self, cover: CoverName = "standard", clock: Callable[[], float] | None = None,
              on_step: Callable[[str, float], None] | None = None) -> tuple[InspectionGraph, dict[str, float]]:
        """The graph of ``cover`` (one of ``covers``) and the duration of each step it ran,
        measured with ``clock`` (seconds; none without one); ``on_step(name, seconds)`` is called
        as each step ends (progress display)."""
        if cover not in self.covers:
            raise ValueError(f"cover {cover!r} is not one of {self.covers}")
        timings: dict[str, float] = {}
        last = [clock() if clock else 0.0]

        def lap(name: str) -> None:
            if clock:
                now = clock()
                timings[name] = now - last[0]
                last[0] = now
                if on_step is not None:
                    on_step(name, timings[name])

        mission, graph_kind = self.mission, self.graph
        if self._shared is None:
            self._shared = self._common(lap)
        shapes, tree, groups, mv, gvg, rings, cand, direct, selected, plans = self._shared
        objects = mission.objects
        ids = [o.id for o in objects]
        r_min = mission.sensor.r_min
        b = _Builder()
        if graph_kind == "cover":  # beyond the paper: E_R chosen as a covering problem out of all candidates
            from planner.cover import CoverCandidates

            if self._cands is None:
                variants = [COVER_VARIANTS[c] for c in self.covers]
                self._cands = CoverCandidates(objects, mission.sensor, groups, rings, [_cardinal(r) for r in rings], gvg,
                                              cand, direct, [(v.piece * r_min, None if v.bridges else 0.0) for v in variants])
            for e in self._cands.edges(self.covers.index(cover)):
                b.edge(b.vertex(e.u, e.points[0]), b.vertex(e.v, e.points[-1]), e.kind, tuple(ids[j] for j in e.objects), e.points)
        else:
            for c in gvg.chains:
                u = b.vertex(("gvg", c.u), gvg.nodes[c.u])
                v = b.vertex(("gvg", c.v), gvg.nodes[c.v])
                b.edge(u, v, "gvg", (ids[c.objects[0]], ids[c.objects[1]]), c.points)
            for t in selected:
                if t >= len(cand):
                    na, nb, j = direct[t - len(cand)]
                    u = b.vertex(("gvg", na), gvg.nodes[na])
                    v = b.vertex(("gvg", nb), gvg.nodes[nb])
                    b.edge(u, v, "direct", (ids[j],), np.array([gvg.nodes[na], gvg.nodes[nb]]))
                    continue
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
        iu, iv, stretch = _connectivity(xy, b.edges, objects, shapes)
        lap("connectivity")

        vertices = tuple(Vertex(i, x, y) for i, (x, y) in enumerate(b.xy))
        edges: list[Edge] = []
        for u, v, kind, objs, pts in b.edges:
            wp = tuple(map(tuple, np.asarray(pts, dtype=float).tolist()))  # the same Python floats
            edges.append(Edge(len(edges), u, v, True, kind, polyline_length(pts), objs, wp))
        lengths = np.hypot(xy[iv, 0] - xy[iu, 0], xy[iv, 1] - xy[iu, 1])
        base = len(edges)
        edges.extend(
            Edge(base + k, int(u), int(v), False, "connect", float(c), (), (b.xy[u], b.xy[v]))
            for k, (u, v, c) in enumerate(zip(iu.tolist(), iv.tolist(), lengths.tolist()))
        )
        graph = InspectionGraph(tuple(vertices), tuple(edges), depot, len(groups), len(mv), stretch)
        lap("assemble")
        return graph, timings

    def _common(self, lap: Callable[[str], None]) -> _Shared:
        """The steps every cover's graph shares, from the shapes to the candidates."""
        mission, graph = self.mission, self.graph
        r_min, r_max = mission.sensor.r_min, mission.sensor.r_max
        objects = mission.objects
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

        from planner.gvg import gvg_edges  # scipy: loaded on the first build, not on import (messages import this module)

        gvg = gvg_edges(
            shapes, tree, mv_objects, group_of, hulls, r_min, r_max,
            spacing=sample, min_clearance=r_min * (1.0 + 2e-3), min_spur=3.0 * sample,
        )
        lap("gvg")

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

        # Direct candidates: straight free segments between two GVG cut points of one object.
        direct: list[tuple[int, int, int]] = []  # (node, node, object)
        ends_of: dict[int, list[int]] = {}
        for node, objs in end_objects.items():
            for j in objs:
                ends_of.setdefault(j, []).append(node)
        chain_pairs = {frozenset((c.u, c.v)) for c in gvg.chains}
        for j, nodes in ends_of.items():
            nodes = sorted(nodes)
            for x in range(len(nodes)):
                for y in range(x + 1, len(nodes)):
                    if frozenset((nodes[x], nodes[y])) not in chain_pairs:
                        direct.append((nodes[x], nodes[y], j))
        if direct:
            ds = np.array([gvg.nodes[a] for a, _, _ in direct])
            de = np.array([gvg.nodes[b] for _, b, _ in direct])
            bad = segments_near(ds, de, tree, r_min * (1.0 - 5e-4))
            direct = [d for d, bd in zip(direct, bad) if not bd]
        if graph == "paper":
            selected, plans = _plan_boundaries(shapes, tree, rings, gvg, cand, direct, by_object, r_min, r_max)
        else:  # the cover graph chooses its own required edges (below): the paper's split is not needed
            selected, plans = [], [[] for _ in shapes]
        lap("coverage_split")
        return _Shared(shapes, tree, groups, mv, gvg, rings, cand, direct, selected, plans)


def build_graph(mission: Mission, *, graph: GraphKind = "cover", cover: CoverName = "standard") -> InspectionGraph:
    """The inspection graph of a mission (Section III).

    Parameters
    ----------
    mission : a validated mission (``planner.mission.load``).
    graph : "cover" (default, beyond the paper): the required edges are the
        cheapest cover out of all the candidates below and pieces of S_min
        (``planner.cover``); "paper": Section III exactly as described below.
    cover : which candidates the cover graph chooses from (``COVER_VARIANTS``; ignored by "paper").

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
    their whole S_min loop, split at its four cardinal extreme points ("paper").
    The cover graph leaves out the arc around every sharp polygon corner (it
    inspects the corner point only), so a lone polygon's required edges are its
    sides' offset segments and a robot cuts each corner on a connectivity edge.
    """
    return MissionGraphs(mission, (cover,), graph).build(cover)[0]


def build_graph_timed(
    mission: Mission, clock: Callable[[], float], on_step: Callable[[str, float], None] | None = None, *,
    graph: GraphKind = "cover", cover: CoverName = "standard",
) -> tuple[InspectionGraph, dict[str, float]]:
    """``build_graph`` plus the duration of each step, measured with ``clock`` (seconds);
    ``on_step(name, seconds)`` is called as each step ends (progress display)."""
    return MissionGraphs(mission, (cover,), graph).build(cover, clock, on_step)
