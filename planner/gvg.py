"""Generalized Voronoi graph edges in the multiview regions (Williams & Burdick, ICRA 2006, Section III).

A point of the GVG is equidistant from its two nearest object boundaries; a
robot there sees both objects at once, which is what makes the multiview
regions cheap to inspect.  The GVG is approximated by a Voronoi diagram of
dense boundary samples (``scipy.spatial.Voronoi``): the ridges whose two sites
belong to different objects form polylines that converge to the GVG as the
sampling gets denser.  Ridges are kept only inside the truncated multiview
region, that is where the nearest object is between r_min and r_max away and
inside the hull of the S_min curves of the inspection region; the kept ridges
are merged into polylines with a vertex at every junction (degree >= 3) and
at every cut point (degree 1).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import shapely
from scipy.spatial import QhullError, Voronoi
from shapely import STRtree
from shapely.geometry import Polygon

__all__ = ["GvgChain", "Gvg", "gvg_edges"]


@dataclass(frozen=True)
class GvgChain:
    """One GVG polyline between two nodes."""

    u: int
    v: int
    """Node indices of the ends (``u == v`` never happens: loops are split)."""
    points: np.ndarray
    """``(m, 2)`` polyline from node ``u`` to node ``v``."""
    objects: tuple[int, int]
    """The two objects the chain separates (indices, ascending)."""


@dataclass(frozen=True)
class Gvg:
    nodes: np.ndarray
    """``(k, 2)`` node coordinates."""
    degree: np.ndarray
    """Number of chains at each node."""
    chains: tuple[GvgChain, ...]

    def end_nodes(self) -> np.ndarray:
        """Nodes of degree 1: the cut points of the truncated GVG."""
        return np.flatnonzero(self.degree == 1)


def _samples(
    shapes: Sequence[Polygon], tree: STRtree, objects: Sequence[int], spacing: float, reach: float
) -> tuple[np.ndarray, np.ndarray]:
    """Boundary samples about ``spacing`` apart (polygon corners kept), only
    where another object is within ``reach``: farther samples cannot be the
    nearest site of a GVG point within r_max of two objects."""
    pts, labels = [], []
    for j in objects:
        ring = np.asarray(shapes[j].exterior.coords)
        seg = np.hypot(*np.diff(ring, axis=0).T)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        n = max(8, int(np.ceil(s[-1] / spacing)))
        t = np.linspace(0.0, s[-1], n, endpoint=False)
        c = np.column_stack([np.interp(t, s, ring[:, 0]), np.interp(t, s, ring[:, 1])])
        if len(ring) <= 33:  # a true polygon: its corners shape the GVG
            c = np.vstack([c, ring[:-1]])
        others = [k for k in tree.query(shapes[j], predicate="dwithin", distance=reach).tolist() if k != j]
        if others:
            near = np.zeros(len(c), dtype=bool)
            cp = shapely.points(c)
            for k in others:
                near |= shapely.dwithin(cp, shapes[k], reach)
            c = c[near]
        pts.append(c)
        labels.append(np.full(len(c), j, dtype=int))
    return np.concatenate(pts), np.concatenate(labels)


def gvg_edges(
    shapes: Sequence[Polygon],
    tree: STRtree,
    objects: Sequence[int],
    group_of: np.ndarray,
    hulls: Sequence[Polygon],
    r_min: float,
    r_max: float,
    *,
    spacing: float,
    min_clearance: float,
    min_spur: float = 0.0,
) -> Gvg:
    """GVG polylines of ``objects`` inside their truncated multiview regions.

    Parameters
    ----------
    shapes : all object polygons.
    tree : STRtree of ``shapes`` (clearance from every object is checked).
    objects : indices of the objects that share a multiview region with another.
    group_of : inspection region index of each object.
    hulls : per inspection region, the hull of its S_min curves.
    r_min, r_max : sensor band; GVG points must be within r_max of their nearest
        objects (so inside some M_i) and at least ``min_clearance`` from every object.
    spacing : boundary sample spacing (accuracy of the approximation).
    min_spur : dangling chains shorter than this are pruned (sampling noise).
    """
    empty = Gvg(np.zeros((0, 2)), np.zeros(0, dtype=int), ())
    if len(objects) < 2:
        return empty
    pts, labels = _samples(shapes, tree, objects, spacing, 2.0 * r_max + 3.0 * spacing)
    if len(np.unique(labels)) < 2 or len(pts) < 4:
        return empty
    try:
        vor = Voronoi(pts)
    except QhullError:  # degenerate samples (all collinear): no GVG, S_min loops cover
        return empty
    rp = vor.ridge_points
    rv = np.asarray(vor.ridge_vertices, dtype=int)
    la, lb = labels[rp[:, 0]], labels[rp[:, 1]]
    keep = (la != lb) & (rv[:, 0] >= 0) & (rv[:, 1] >= 0)
    rp, rv, la, lb = rp[keep], rv[keep], la[keep], lb[keep]
    # Cheap prefilter: a Voronoi vertex is as far from its ridge's sites as from
    # its nearest samples, which bounds its distance to the objects from above
    # (samples lie on the boundary) and from below up to the sampling sag.
    vx = vor.vertices
    site_d = np.hypot(*(vx[rv[:, 0]] - pts[rp[:, 0]]).T), np.hypot(*(vx[rv[:, 1]] - pts[rp[:, 0]]).T)
    near_ok = (np.maximum(*site_d) <= r_max + spacing) & (np.minimum(*site_d) >= min_clearance - spacing)
    rp, rv, la, lb = rp[near_ok], rv[near_ok], la[near_ok], lb[near_ok]
    if len(rv) == 0:
        return empty
    # Exact clearance of every ridge end from every object, and exact
    # distance (<= r_max) from the two objects the ridge separates.
    shapes_arr = np.array(list(shapes), dtype=object)
    used_v, inv = np.unique(rv.ravel(), return_inverse=True)
    vp = shapely.points(vx[used_v])
    near = tree.query(vp, predicate="dwithin", distance=min_clearance)[0]
    clear = np.ones(len(used_v), dtype=bool)
    clear[near] = False
    ends_clear = clear[inv].reshape(-1, 2)
    ea = np.repeat(la, 2)
    eb = np.repeat(lb, 2)
    pts_e = shapely.points(vx[rv.ravel()])
    far = np.maximum(shapely.distance(pts_e, shapes_arr[ea]), shapely.distance(pts_e, shapes_arr[eb]))
    far = far.reshape(-1, 2) <= r_max
    ok = ends_clear[:, 0] & ends_clear[:, 1] & far[:, 0] & far[:, 1]
    # Hull of the inspection region (both objects are in the same one here).
    g = group_of[la]
    inside = np.zeros((len(rv), 2), dtype=bool)
    for gi in np.unique(g):
        sel = g == gi
        for c in (0, 1):
            xy = vx[rv[sel, c]]
            inside[sel, c] = shapely.contains_xy(hulls[gi], xy[:, 0], xy[:, 1])
    ok &= inside[:, 0] & inside[:, 1]
    rv, la, lb = rv[ok], la[ok], lb[ok]
    if len(rv) == 0:
        return empty
    pair = np.column_stack([np.minimum(la, lb), np.maximum(la, lb)])
    return _chains(vx, rv, pair, min_spur)


def _chains(vx: np.ndarray, rv: np.ndarray, pair: np.ndarray, min_spur: float) -> Gvg:
    """Merge ridge segments into polylines between nodes of degree != 2."""
    adj: dict[int, list[tuple[int, int]]] = {}
    for ei, (a, b) in enumerate(rv):
        a, b = int(a), int(b)
        if a == b:
            continue
        adj.setdefault(a, []).append((b, ei))
        adj.setdefault(b, []).append((a, ei))

    def walk(start: int, first: tuple[int, int], used: set[int]) -> tuple[list[int], list[int]]:
        path, eids = [start], []
        nxt, ei = first
        while True:
            used.add(ei)
            eids.append(ei)
            path.append(nxt)
            if len(adj[nxt]) != 2 or nxt == start:
                return path, eids
            cands = [(w, e) for (w, e) in adj[nxt] if e not in used]
            if not cands:
                return path, eids
            nxt, ei = cands[0]

    used: set[int] = set()
    raw: list[tuple[list[int], list[int]]] = []
    for node, nb in adj.items():
        if len(nb) == 2:
            continue
        for item in nb:
            if item[1] not in used:
                raw.append(walk(node, item, used))
    for node, nb in adj.items():  # pure cycles: every node of degree 2
        for item in nb:
            if item[1] not in used:
                raw.append(walk(node, item, used))

    def length(path: list[int]) -> float:
        p = vx[path]
        return float(np.hypot(*np.diff(p, axis=0).T).sum())

    # Prune short dangling spurs (sampling noise), one pass.
    if min_spur > 0.0:
        deg: dict[int, int] = {}
        for path, _ in raw:
            for end in (path[0], path[-1]):
                deg[end] = deg.get(end, 0) + 1
        kept = []
        for path, eids in raw:
            dangling = deg[path[0]] == 1 or deg[path[-1]] == 1
            both = deg[path[0]] == 1 and deg[path[-1]] == 1
            if dangling and not both and length(path) < min_spur:
                continue
            if both and length(path) < min_spur * 0.25:
                continue
            kept.append((path, eids))
        raw = kept

    # Split where the pair of separated objects changes (a GVG junction whose
    # third branch left the region), ignoring flicker shorter than 3 ridges.
    by_pair: list[tuple[list[int], list[int]]] = []
    for path, eids in raw:
        code = pair[eids, 0] * (int(pair.max()) + 1) + pair[eids, 1]
        cuts = [0]
        for k in range(1, len(code)):
            if code[k] != code[cuts[-1]] and k + 3 <= len(code) and (code[k : k + 3] == code[k]).all():
                cuts.append(k)
        cuts.append(len(code))
        for a, b in zip(cuts[:-1], cuts[1:]):
            by_pair.append((path[a : b + 1], eids[a:b]))
    raw = by_pair

    # Split closed loops so no chain is a self-loop.
    split: list[tuple[list[int], list[int]]] = []
    for path, eids in raw:
        if path[0] == path[-1]:
            if len(path) < 4:
                continue
            m = len(path) // 2
            split.append((path[: m + 1], eids[:m]))
            split.append((path[m:], eids[m:]))
        else:
            split.append((path, eids))

    node_ids: dict[int, int] = {}
    chains = []
    for path, eids in split:
        a, b = path[0], path[-1]
        u = node_ids.setdefault(a, len(node_ids))
        v = node_ids.setdefault(b, len(node_ids))
        pr = pair[eids]
        vals, counts = np.unique(pr, axis=0, return_counts=True)
        best = vals[int(np.argmax(counts))]
        chains.append(GvgChain(u, v, vx[path].copy(), (int(best[0]), int(best[1]))))
    nodes = np.zeros((len(node_ids), 2))
    for vid, nid in node_ids.items():
        nodes[nid] = vx[vid]
    degree = np.zeros(len(node_ids), dtype=int)
    for c in chains:
        degree[c.u] += 1
        degree[c.v] += 1
    return Gvg(nodes, degree, tuple(chains))
