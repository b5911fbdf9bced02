"""Required edges chosen as a covering problem (beyond the paper).

Williams & Burdick (ICRA 2006), Section III, make every GVG edge of the
truncated multiview regions required, add tangent edges from the GVG cut
points to the S_min curves, and keep S_min boundary-following edges where the
GVG does not see the boundary.  The sensor model of Section II says which
boundary each of those curves inspects, so the choice can be made on what the
curves actually inspect: on dense sites the paper's edges are longer than one
S_min loop per object (GVG pieces running midway between objects that are
already seen from elsewhere, tangent edges that only connect).

Here the candidates are all the curves the paper's construction offers (GVG
chains, every tangent and direct edge), the S_min curve of every object cut
into short pieces (at the tangent points, the four cardinal points, both ends
of the arc around every sharp polygon corner and regularly in between), and
the two outer common tangents of every pair of S_min curves less than
r_max - r_min apart (issue 10: "any other candidate worth adding").  With the
outer arcs, those two segments close one curve around the pair that inspects
the facing sides from the gap's two mouths, so a cover can be a closed loop
around a close pair instead of both loops minus their facing arcs, whose
loose ends the router then has to pair by deadheading (measured with
benchmarks/baselines.py on the 20 seeded dense fields and the shipped
missions, tangents of curves less than 2 r_min apart: mean longest tour /
loops baseline 0.924 -> 0.914, dense 0.855 -> 0.834; reaching r_max - r_min
instead, with the covers chosen among (``planner.cover_choice``): 11 -> 13 of
the 23 cases <= 0.9, field-120 at k = 6 2490 -> 2437; reaching r_max: 11, and
field-120 2548).

The arc of S_min around a polygon corner inspects the corner point only: all
its points lie in the corner's normal cone (Section II), and the two sides'
offset segments already inspect the corner, at their ends.  So each arc around
a corner turning by at least ``CORNER_TURN`` is a piece of its own, a cover
leaves it out unless it inspects a neighbour, and the router may cut the
corner on the straight chord (a connectivity edge, shorter than the arc); a
lone polygon's cover is its sides' offset segments.  Any tour on the arcs maps
to one on the chords that is no longer, and the one-loop-per-object baseline
pays every arc.  Measured (benchmarks/baselines.py, with the choice among
covers): 10 -> 11 of the 23 cases <= 0.9, required length up to 7% less on fields
with polygons; 6 of the 23 longer by up to 1.6% (the search lands elsewhere).
Circles and ellipses (128-gons, corners of 2.8 degrees) are not cut.

What each candidate inspects is computed exactly with
``planner.coverage.inspected_intervals_of_unions`` (Section II), each object's
boundary is cut into the elementary intervals of those inspected arcs, and a
minimum-cost cover is solved per inspection region as a small integer
program (``scipy.optimize.milp``, HiGHS): every elementary interval that some
candidate inspects must be inspected by a chosen one.

Cost is length.  Connectivity can be priced too: with ``odd_cost > 0`` a
vertex where an odd number of chosen curves meet costs ``odd_cost`` (about
what the postman tour of Section IV-A.3 pays to pair it with another odd
vertex), modelled exactly with an integer parity variable per vertex, so a
cover of closed chains beats one of loose ends.  Measured on the shipped
missions and seeded dense fields (benchmarks/baselines.py), that price made
the longest tours longer, not shorter (odd_cost = 2 r_min: +2% mean, and the
integer program 10x slower): the cover's pieces of neighbouring S_min curves
are a few metres apart, the router pairs their ends cheaply, and the length
saved by the minimum cover outweighs it.  So the default is 0; the option
stays for sites where the pieces lie far apart.  Regions with one object get
their whole S_min loop, as in the paper, less the arcs around sharp corners.

The choice is deterministic (no time limit on the solver), so every process
that builds the graph of a mission gets the same one.

``piece`` and ``bridge`` set the candidates; ``planner.cover_variants`` names four
such sets, and ``planner.cover_choice`` plans on each and keeps the one whose
plan has the shortest longest tour (the shortest cover is not always the one
that routes best).  :class:`CoverCandidates` holds the candidates of one or
several such sets and evaluates what they inspect once for all of them.
"""

from __future__ import annotations

from typing import Hashable, NamedTuple, Sequence

import numpy as np
import shapely
from scipy.optimize import Bounds, LinearConstraint, milp
from scipy.sparse import csr_matrix, hstack, identity
from scipy.spatial import ConvexHull

from planner.coverage import inspected_intervals_of_unions
from planner.geometry import polyline_length, ring_slice, segments_near, unwrap_ring_run
from planner.gvg import Gvg
from planner.mission import Sensor, SiteObject
from planner.shapes import shapes_of

__all__ = ["CoverCandidates", "CoverEdge"]

Key = Hashable

MIP_GAP = 5e-3
"""Relative optimality gap of the cover's integer program.  With the common
tangents among the candidates, HiGHS's branch and bound at 1e-3 took up to 6.5 s
on a 24-object field with r_max 50 (tests/planner/test_graph.py's random fields)
and 2.4 s at 5e-3, for a cover 0.05% longer; on the other fields measured the
cover was the same."""


class CoverEdge(NamedTuple):
    """A chosen required edge: end vertex keys (as ``planner.graph`` keys its
    vertices: ``("gvg", node)`` or ``("ring", object, index)``), kind, the
    indices of the objects it inspects and its waypoint polyline."""

    u: Key
    v: Key
    kind: str
    objects: tuple[int, ...]
    points: np.ndarray


class _Cand(NamedTuple):
    u: Key
    v: Key
    kind: str
    objects: tuple[int, ...]
    points: np.ndarray
    region: int


def _ring_splits(ring: np.ndarray, must: set[int], piece: float) -> list[int]:
    """Ring indices cutting the S_min curve: ``must`` plus one about every ``piece`` of arc length."""
    seg = np.hypot(*np.diff(np.vstack([ring, ring[:1]]), axis=0).T)
    s_at = np.concatenate([[0.0], np.cumsum(seg)[:-1]])
    bucket = np.floor(s_at / piece).astype(int)
    regular = np.flatnonzero(np.diff(bucket, prepend=-1) != 0)
    return sorted(must | set(regular.tolist()))


def _bridges(shapes, groups, rings, r_min: float, reach: float) -> list[tuple[int, int, int, int]]:
    """Outer common tangents of neighbouring S_min curves: ``(a, ia, b, ib)``, the
    segment from ring index ia of object a to ring index ib of object b.

    Two S_min curves whose gap is below ``reach`` (same inspection region) give
    the two segments where the convex hull of both curves passes from one to the
    other.  With the outer arcs they make one closed curve around the pair, so a
    cover can inspect the facing sides from the gap's two mouths instead of
    driving both facing arcs and deadheading between their ends.  Segments that
    come closer than r_min to an object are dropped."""
    region_of = {j: gi for gi, g in enumerate(groups) for j in g}
    geoms = np.array([shapely.LinearRing(r) for r in rings], dtype=object)
    tree = shapely.STRtree(geoms)
    left, right = tree.query(geoms, predicate="dwithin", distance=reach)
    out: list[tuple[int, int, int, int]] = []
    for a, b in zip(left.tolist(), right.tolist()):
        if a >= b or region_of[a] != region_of[b]:
            continue
        pts = np.vstack([rings[a], rings[b]])
        hull = ConvexHull(pts).vertices.tolist()  # counter-clockwise; plain ints for the walk
        na = len(rings[a])
        for x, y in zip(hull, hull[1:] + hull[:1]):
            if (x < na) != (y < na):
                p, q = (x, y) if x < na else (y, x)
                out.append((a, int(p), b, int(q - na)))
    if out:
        starts = np.array([rings[a][ia] for a, ia, _, _ in out])
        ends = np.array([rings[b][ib] for _, _, b, ib in out])
        bad = segments_near(starts, ends, shapely.STRtree(shapes), r_min * (1.0 - 5e-4))
        out = [x for x, bd in zip(out, bad) if not bd]
    return out


CORNER_TURN = np.pi / 6.0
"""Corners of an object's polygon that turn by at least this much get their S_min arc as a
piece of its own (:func:`_corner_runs`)."""


def _corner_runs(shape, ring: np.ndarray, min_turn: float = CORNER_TURN) -> list[tuple[int, int]]:
    """The S_min arcs around the sharp corners of ``shape``: ``(first, last)`` ring indices.

    Every point of the arc around a polygon corner lies in the corner's normal cone, so it
    inspects that one corner point and no length of its own object's boundary (Section II's
    sensor model, coverage by boundary length); the two sides' offset segments inspect the
    whole boundary, their ends included, between them.  So the arc is a piece of its own: a
    cover may leave it out and the router may cut the corner on the chord (issue 10: the
    loops baseline pays every arc)."""
    coords = np.asarray(shape.exterior.coords)[:-1]
    if len(coords) < 3:
        return []
    d1 = coords - np.roll(coords, 1, axis=0)
    d2 = np.roll(coords, -1, axis=0) - coords
    turn = np.abs(np.arctan2(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0], np.einsum("ij,ij->i", d1, d2)))
    m = len(ring)
    out: list[tuple[int, int]] = []
    for corner in coords[turn >= min_turn]:
        # the arc's points are the ring points nearest the corner, all at the offset distance
        # (the sides' offset segments are farther, but for their ends, the arc's ends)
        dist = np.hypot(ring[:, 0] - corner[0], ring[:, 1] - corner[1])
        at = np.flatnonzero(dist <= dist.min() * (1.0 + 1e-7))
        if len(at) < 2:
            continue
        at = unwrap_ring_run(at, m)
        if at[-1] - at[0] != len(at) - 1:
            continue  # not one run of the ring: leave the corner to the regular pieces
        out.append((int(at[0]) % m, int(at[-1]) % m))
    return out


def _in_run(a: int, c: int, run: tuple[int, int], m: int) -> bool:
    """Whether the ring piece a -> c (counter-clockwise) lies within the run (cyclic indices)."""
    lo, hi = run
    span = (hi - lo) % m
    return (a - lo) % m <= span and (c - lo) % m <= span and (c - a) % m <= span


def _candidates(groups, rings, anchors, gvg: Gvg, tangents, directs, piece: float, bridges=(),
                corners=None) -> list[_Cand]:
    region_of = {j: gi for gi, g in enumerate(groups) for j in g}
    corners = corners if corners is not None else [[] for _ in rings]
    out: list[_Cand] = []
    for c in gvg.chains:
        out.append(_Cand(("gvg", c.u), ("gvg", c.v), "gvg", tuple(c.objects), c.points, region_of[c.objects[0]]))
    must: dict[int, set[int]] = {j: set(anchors[j]) for j in range(len(rings))}
    for node, j, i in tangents:
        must[j].add(i)
        pts = np.array([gvg.nodes[node], rings[j][i]])
        out.append(_Cand(("gvg", node), ("ring", j, i), "tangent", (j,), pts, region_of[j]))
    for a, b, j in directs:
        pts = np.array([gvg.nodes[a], gvg.nodes[b]])
        out.append(_Cand(("gvg", a), ("gvg", b), "direct", (j,), pts, region_of[j]))
    for a, ia, b, ib in bridges:
        must[a].add(ia)
        must[b].add(ib)
        pts = np.array([rings[a][ia], rings[b][ib]])
        out.append(_Cand(("ring", a, ia), ("ring", b, ib), "tangent", (a, b), pts, region_of[a]))
    for j, ring in enumerate(rings):
        for run in corners[j]:
            must[j].update(run)
        cuts = _ring_splits(ring, must[j], piece)
        for k, a in enumerate(cuts):
            c = cuts[(k + 1) % len(cuts)]
            kind = "corner" if any(_in_run(a, c, run, len(ring)) for run in corners[j]) else "boundary"
            out.append(_Cand(("ring", j, a), ("ring", j, c), kind, (j,), ring_slice(ring, a, c), region_of[j]))
    return out


def _region_arcs(objects, sensor, members: Sequence[int], rings, cand_sets: Sequence[Sequence[_Cand]]):
    """What each candidate of each of ``cand_sets`` (one region's, one set per cover) inspects:
    ``result[set][candidate]`` maps object ids to intervals (``inspected_intervals``).

    The sets share their GVG, tangent and direct candidates, and their S_min pieces are cut
    from the same curves at different points.  So every curve is cut at the union of the sets'
    cuts, each part evaluated once, and a piece's intervals are those of its parts together
    (``planner.coverage.inspected_intervals_of_unions``): the same intervals as evaluating
    each piece on its own, at about the cost of one set."""
    parts: list[np.ndarray] = []
    index: dict[Key, int] = {}

    def part(key: Key, points: np.ndarray) -> int:
        if key not in index:
            index[key] = len(parts)
            parts.append(points)
        return index[key]

    cut_sets: dict[int, set[int]] = {}
    for cands in cand_sets:
        for c in cands:
            if c.kind in ("boundary", "corner"):
                cut_sets.setdefault(c.u[1], set()).add(c.u[2])
    cuts = {j: sorted(x) for j, x in cut_sets.items()}
    at = {j: {a: k for k, a in enumerate(x)} for j, x in cuts.items()}
    unions: list[list[int]] = []
    for cands in cand_sets:
        for c in cands:
            if c.kind not in ("boundary", "corner"):
                unions.append([part((c.kind, c.u, c.v, c.points.tobytes()), c.points)])
                continue
            j, end = c.u[1], c.v[2]
            x, k = cuts[j], at[j][c.u[2]]
            members_of: list[int] = []
            while True:  # the parts from c's first cut round to its last (once round if they meet)
                a, b = x[k], x[(k + 1) % len(x)]
                members_of.append(part(("ring", j, a, b), ring_slice(rings[j], a, b)))
                k = (k + 1) % len(x)
                if x[k] == end:
                    break
            unions.append(members_of)
    sub = [objects[j] for j in members]
    arcs = inspected_intervals_of_unions(sub, sensor, [[p] for p in parts], unions)
    out, lo = [], 0
    for cands in cand_sets:
        out.append(arcs[lo:lo + len(cands)])
        lo += len(cands)
    return out


def _coverage_matrix(objects, members: Sequence[int], arcs):
    """Rows: elementary boundary intervals that some candidate inspects; columns: candidates
    (``arcs[candidate]``: what it inspects, :func:`_region_arcs`)."""
    sub = [objects[j] for j in members]
    rows: list[np.ndarray] = []
    cols: list[np.ndarray] = []
    n_rows = 0
    row_obj: list[int] = []
    for k, obj in enumerate(sub):
        per = [(ci, np.asarray(a[obj.id], dtype=float).reshape(-1, 2)) for ci, a in enumerate(arcs) if a.get(obj.id)]
        if not per:
            continue
        marks = np.unique(np.concatenate([iv.ravel() for _, iv in per]))
        mids = 0.5 * (marks[1:] + marks[:-1])
        keep = (marks[1:] - marks[:-1]) > 1e-9
        index = np.cumsum(keep) - 1
        # every interval (a, b) of candidate ci hits the elementary intervals whose
        # midpoints lie in it: mids[lo:hi], in the order of the candidates and intervals
        iv_all = np.concatenate([iv for _, iv in per])
        ci_all = np.repeat([ci for ci, _ in per], [len(iv) for _, iv in per])
        lo = np.searchsorted(mids, iv_all[:, 0])
        count = np.searchsorted(mids, iv_all[:, 1]) - lo
        count = np.maximum(count, 0)
        starts = np.cumsum(count) - count
        hit = np.repeat(lo, count) + (np.arange(int(count.sum())) - np.repeat(starts, count))
        ok = keep[hit]
        rows.append(n_rows + index[hit[ok]])
        cols.append(np.repeat(ci_all, count)[ok])
        n_rows += int(keep.sum())
        row_obj.extend([members[k]] * int(keep.sum()))
    # Elementary intervals inspected by the same candidates are one constraint;
    # ``owners`` keeps which objects' boundary each constraint is about.
    # (each row's candidates in ascending order: one lexsort, then runs of equal rows)
    owners: dict[tuple[int, ...], set[int]] = {}
    r_all = np.concatenate(rows) if rows else np.zeros(0, dtype=np.int64)
    if len(r_all):
        c_all = np.concatenate(cols)
        order = np.lexsort((c_all, r_all))
        r_s = r_all[order]
        c_s = c_all[order].tolist()
        cut = np.flatnonzero(np.diff(r_s)) + 1
        for lo, hi, r in zip([0, *cut.tolist()], [*cut.tolist(), len(c_s)], r_s[np.concatenate(([0], cut))].tolist()):
            owners.setdefault(tuple(c_s[lo:hi]), set()).add(row_obj[r])
    unique = sorted(owners)
    rows_u = [r for r, cs in enumerate(unique) for _ in cs]
    cols_u = [c for cs in unique for c in cs]
    return (len(unique), np.asarray(rows_u, dtype=np.int64), np.asarray(cols_u, dtype=np.int64),
            [(cs, owners[cs]) for cs in unique])


def _solve_region(n_rows, rows, cols, cands: Sequence[_Cand], odd_cost: float) -> np.ndarray:
    """Minimum ``length + odd_cost * (odd-degree vertices)`` cover, within MIP_GAP
    (HiGHS branch and bound, deterministic: no time limit); returns chosen flags."""
    n = len(cands)
    length = np.array([polyline_length(c.points) for c in cands])
    if n_rows == 0:
        return np.zeros(n, dtype=bool)
    m = 0
    constraints = []
    if odd_cost > 0.0:
        # deg(v) = 2 z_v + o_v: z integer, o the odd flag, priced odd_cost.
        keys = sorted({c.u for c in cands} | {c.v for c in cands}, key=repr)
        vid = {k: i for i, k in enumerate(keys)}
        m = len(keys)
        pr = [vid[c.u] for c in cands] + [vid[c.v] for c in cands]
        inc = csr_matrix((np.ones(2 * n), (pr, list(range(n)) * 2)), shape=(m, n))
        eye = identity(m, format="csr")
        constraints.append(LinearConstraint(hstack([inc, -2.0 * eye, -eye]), 0.0, 0.0))
        deg = np.asarray(inc.sum(axis=1)).ravel()
    cover = csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n_rows, n + 2 * m))
    constraints.append(LinearConstraint(cover, 1.0, np.inf))
    cost = np.concatenate([length, np.zeros(m), np.full(m, odd_cost)])
    ub = np.concatenate([np.ones(n), np.floor(deg / 2.0), np.ones(m)]) if m else np.ones(n)
    res = milp(cost, constraints=constraints, integrality=np.ones(n + 2 * m), bounds=Bounds(0.0, ub),
               options={"mip_rel_gap": MIP_GAP})
    if res.x is None:  # cannot happen (choosing every candidate is feasible); be safe anyway
        return np.ones(n, dtype=bool)
    return res.x[:n] > 0.5


def _duties(cands: Sequence[_Cand], flags: np.ndarray, constraints) -> dict[int, set[int]]:
    """Which objects each chosen candidate is answerable for (its ``Edge.objects``).

    Every inspected piece of boundary is given to one chosen candidate that
    inspects it, preferring one built for that object (its own S_min piece,
    a GVG chain of its pair), then the lowest index.  So when objects are
    ignored (Section V drops the edges all of whose objects are ignored), every
    piece of a remaining object keeps the edge it was given to, and an edge
    that only glimpses a neighbour already inspected from elsewhere goes with
    its own object."""
    duty: dict[int, set[int]] = {i: set() for i in np.flatnonzero(flags).tolist()}
    for cs, objs in constraints:
        live = [c for c in cs if flags[c]]
        for j in objs:
            own = [c for c in live if j in cands[c].objects]
            duty[(own or live)[0]].add(j)
    return duty


def _merge_runs(chosen: list[_Cand], anchors) -> list[_Cand]:
    """Join consecutive chosen pieces of one curve (an S_min curve or an offset
    curve) at vertices no other chosen edge uses: fewer vertices and edges for
    the router.  Never across an object's cardinal points, so a whole S_min
    loop stays four edges as in the paper; a whole offset curve stays in pieces."""
    degree: dict[Key, int] = {}
    for c in chosen:
        degree[c.u] = degree.get(c.u, 0) + 1
        degree[c.v] = degree.get(c.v, 0) + 1
    out = [c for c in chosen if c.kind != "boundary"]
    by_curve: dict[Key, dict[int, _Cand]] = {}
    for c in chosen:
        if c.kind == "boundary":
            by_curve.setdefault(c.u[:-1], {})[c.u[-1]] = c
    for curve, start_at in by_curve.items():
        cut = set(anchors[curve[1]]) if curve[0] == "ring" else set()
        ends = {c.v[-1] for c in start_at.values()}

        def joinable(key: Key) -> bool:
            i = key[-1]
            return degree[key] == 2 and i not in cut and i in start_at and i in ends

        seen: set[int] = set()
        for head in [c for c in start_at.values() if not joinable(c.u)]:
            cur, pts, objs = head, [head.points], set(head.objects)
            seen.add(head.u[-1])
            while joinable(cur.v) and cur.v[-1] not in seen:
                cur = start_at[cur.v[-1]]
                seen.add(cur.u[-1])
                pts.append(cur.points[1:])
                objs.update(cur.objects)
            out.append(head._replace(v=cur.v, points=np.vstack(pts), objects=tuple(sorted(objs))))
        out.extend(c for i, c in start_at.items() if i not in seen)  # a closed curve with no cut left
    return out


class CoverCandidates:
    """The candidates of one or several covers of a site and what each inspects (beyond the
    paper; see the module docstring), evaluated once: :meth:`edges` solves one cover.

    The covers differ in how finely the S_min curves are cut (``piece``) and in the common
    tangents (``bridge``); what their candidates inspect is evaluated once for all of them
    (:func:`_region_arcs`), so building the graphs of the four covers that
    ``planner.cover_choice`` chooses among costs one coverage evaluation, not four.

    Parameters
    ----------
    objects, sensor : the mission's objects and sensor (Section II).
    groups : inspection regions, as object index tuples (``planner.regions.inspection_regions``).
    rings : each object's S_min curve (``planner.geometry.offset_ring``), the one the vertex keys index.
    anchors : per object, ring indices the S_min curve is always cut at (its cardinal points).
    gvg : the truncated GVG (``planner.gvg.gvg_edges``).
    tangents : ``(gvg node, object, ring index)`` tangent candidates (Section III).
    directs : ``(gvg node, gvg node, object)`` direct candidates (Section III).
    covers : ``(piece, bridge)`` of each cover: S_min curves are cut about every ``piece`` of
        arc length (None: ``2 * r_min``), and curves closer than ``bridge`` get their outer
        common tangents as candidates (None: ``r_max - r_min``; 0: none).
    """

    def __init__(
        self,
        objects: Sequence[SiteObject],
        sensor: Sensor,
        groups: Sequence[Sequence[int]],
        rings: Sequence[np.ndarray],
        anchors: Sequence[Sequence[int]],
        gvg: Gvg,
        tangents: Sequence[tuple[int, int, int]],
        directs: Sequence[tuple[int, int, int]],
        covers: Sequence[tuple[float | None, float | None]] = ((None, None),),
    ):
        r_min = sensor.r_min
        shapes = shapes_of(list(objects))
        corners = [_corner_runs(sh, r) for sh, r in zip(shapes, rings)]
        bridges_at: dict[float, list] = {}
        self.cands: list[list[_Cand]] = []
        for piece, bridge in covers:
            piece = 2.0 * r_min if piece is None else piece
            bridge = (sensor.r_max - r_min) if bridge is None else bridge
            if bridge not in bridges_at:
                bridges_at[bridge] = _bridges(shapes, groups, rings, r_min, bridge) if bridge > 0 else []
            self.cands.append(_candidates(groups, rings, anchors, gvg, tangents, directs, piece, bridges_at[bridge], corners))
        self.objects, self.sensor, self.groups, self.rings, self.anchors = objects, sensor, groups, rings, anchors
        self._arcs: dict[int, list] = {}  # per region: what each cover's candidates there inspect

    def _region(self, gi: int) -> list:
        """What each cover's candidates in region ``gi`` inspect (:func:`_region_arcs`), evaluated
        on first use; kept for the other covers only when there are some (a site-scale graph of
        one cover holds one region's at a time)."""
        got = self._arcs.get(gi)
        if got is None:
            mine = [[c for c in cands if c.region == gi] for cands in self.cands]
            got = _region_arcs(self.objects, self.sensor, self.groups[gi], self.rings, mine)
            if len(self.cands) > 1:
                self._arcs[gi] = got
        return got

    def edges(self, cover: int = 0, *, odd_cost: float | None = None) -> list[CoverEdge]:
        """The required edges of cover number ``cover``: edges whose polylines together inspect
        every boundary point that its candidates inspect, which (the S_min loops being
        candidates) is all of it.  ``odd_cost``: price of an odd-degree vertex (default 0:
        length only; see the module docstring)."""
        odd_cost = 0.0 if odd_cost is None else odd_cost
        chosen: list[_Cand] = []
        for gi, members in enumerate(self.groups):
            mine = [c for c in self.cands[cover] if c.region == gi]
            if len(members) == 1:
                chosen.extend(c for c in mine if c.kind == "boundary")
                continue
            n_rows, rows, cols, constraints = _coverage_matrix(self.objects, members, self._region(gi)[cover])
            flags = _solve_region(n_rows, rows, cols, mine, odd_cost)
            duty = _duties(mine, flags, constraints)
            chosen.extend(c._replace(objects=tuple(sorted(duty[i])) or c.objects) for i, c in enumerate(mine) if flags[i])
        chosen = [c._replace(kind="boundary") if c.kind == "corner" else c for c in chosen]
        return [CoverEdge(c.u, c.v, c.kind, c.objects, c.points) for c in _merge_runs(chosen, self.anchors)]
