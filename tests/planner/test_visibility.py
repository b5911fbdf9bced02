"""Connectivity edges at site scale (Section III): ``planner.visibility.free_pairs``
finds exactly the pairs that the direct test of every segment finds."""

from __future__ import annotations

import random

import numpy as np
import pytest
import shapely

from planner.geometry import segments_cross_objects
from planner.graph import build_graph
from planner.mission import load
from planner.shapes import shapes_of
from planner.visibility import free_pairs
from tests.common import SHIPPED_MISSIONS, random_mission


def _reference(xy, objects, shapes):
    iu, iv = np.triu_indices(len(xy), 1)
    blocked = segments_cross_objects(xy[iu], xy[iv], objects, shapes)
    return iu[~blocked], iv[~blocked]


def _check(xy, objects, shapes):
    got = free_pairs(xy, objects, shapes)
    want = _reference(xy, objects, shapes)
    assert len(want[0]) and len(want[0]) < len(xy) * (len(xy) - 1) // 2, "the case must have free and blocked pairs"
    assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1])


def _vertices(m):
    g = build_graph(m)
    return np.array([(v.x, v.y) for v in g.vertices])


@pytest.mark.parametrize("name", [p.stem for p in SHIPPED_MISSIONS])
def test_same_pairs_as_direct_test_on_shipped_missions(name):
    m = load(next(p for p in SHIPPED_MISSIONS if p.stem == name))
    _check(_vertices(m), m.objects, shapes_of(list(m.objects)))


@pytest.mark.parametrize("seed", range(4))
def test_same_pairs_on_random_fields(seed):
    m = random_mission(random.Random(seed), 25, tight=seed % 2 == 1)
    _check(_vertices(m), m.objects, shapes_of(list(m.objects)))


def test_same_pairs_for_random_free_points_and_grazing_segments():
    """Points anywhere in free space, close to objects or far, and segments that
    run along a polygon side (touching counts as blocked)."""
    m = random_mission(random.Random(11), 30)
    shapes = shapes_of(list(m.objects))
    union = shapely.union_all(shapes)
    rng = np.random.default_rng(5)
    x0, y0, x1, y1 = union.bounds
    pts = rng.uniform((x0 - 20, y0 - 20), (x1 + 20, y1 + 20), size=(1500, 2))
    pts = pts[~shapely.intersects(shapely.points(pts), union)][:700]
    # Points on the extension of polygon sides: their segments graze a side.
    for s in shapes[:5]:
        a, b = np.asarray(s.exterior.coords)[:2]
        pts = np.vstack([pts, a + 1.5 * (a - b), b + 1.5 * (b - a)])
    _check(pts, m.objects, shapes)


def test_no_objects_or_one_vertex():
    assert [len(a) for a in free_pairs(np.zeros((1, 2)), [], [])] == [0, 0]
    iu, iv = free_pairs(np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 3.0]]), [], [])
    assert list(zip(iu.tolist(), iv.tolist())) == [(0, 1), (0, 2), (1, 2)]


def _complete_distances(g, m):
    """All-pairs distances over E_R and the complete straight construction of Section III
    (every vertex pair whose segment shapely finds free), built independently."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import shortest_path

    xy = np.array([(v.x, v.y) for v in g.vertices])
    iu, iv = np.triu_indices(len(xy), 1)
    lines = shapely.linestrings(np.stack([xy[iu], xy[iv]], axis=1))
    blocked = np.zeros(len(iu), dtype=bool)
    blocked[shapely.STRtree(shapes_of(list(m.objects))).query(lines, predicate="intersects")[0]] = True
    req = [e for e in g.edges if e.required]
    u = np.concatenate([iu[~blocked], [e.u for e in req]]).astype(int)
    v = np.concatenate([iv[~blocked], [e.v for e in req]]).astype(int)
    c = np.concatenate([np.hypot(*(xy[iv] - xy[iu])[~blocked].T), [e.cost for e in req]])
    keep = u != v
    # Parallel edges: coo -> csr sums duplicates, so keep the cheapest of each pair first.
    order = np.lexsort((c[keep], np.minimum(u, v)[keep] * len(xy) + np.maximum(u, v)[keep]))
    uu, vv, cc = np.minimum(u, v)[keep][order], np.maximum(u, v)[keep][order], c[keep][order]
    first = np.ones(len(uu), dtype=bool)
    first[1:] = (uu[1:] != uu[:-1]) | (vv[1:] != vv[:-1])
    mat = coo_matrix((cc[first], (uu[first], vv[first])), shape=(len(xy), len(xy))).tocsr()
    return shortest_path(mat, directed=False)


@pytest.mark.parametrize("case", ["dense", "random-0", "random-1-tight"])
def test_graph_and_distances_are_the_same_through_the_z_buffer(case, monkeypatch):
    """build_graph takes free_pairs above _DIRECT_TEST_MAX vertices: forced here on
    smaller sites, the graph is identical and its shortest paths equal the complete
    straight construction's to 1e-9."""
    import planner.graph as graph_module
    from planner.network import network_from_graph, shortest_paths

    if case == "dense":
        m = load(next(p for p in SHIPPED_MISSIONS if p.stem == "dense"))
    else:
        seed = int(case.split("-")[1])
        m = random_mission(random.Random(seed), 30, tight=case.endswith("tight"))
    direct = build_graph(m)
    monkeypatch.setattr(graph_module, "_DIRECT_TEST_MAX", 0)
    zbuf = build_graph(m)
    assert zbuf == direct
    got = shortest_paths(network_from_graph(zbuf)).dist
    want = _complete_distances(zbuf, m)
    assert np.isfinite(want).all()
    assert np.allclose(got, want, rtol=1e-9, atol=1e-9)
