"""The Easton & Burdick (2005) subdivision graph, the baseline of Section III."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from planner.coverage import coverage
from planner.errors import PlannerError
from planner.graph import build_graph
from planner.mission import load
from planner.shapes import shapes_of
from planner.subdivision import subdivision_graph
from tests.common import CANONICAL, ROOT, mission_from


def test_vertices_on_s_min_at_the_step_and_required_loops():
    m = mission_from(CANONICAL)
    g = subdivision_graph(m, step=5.0, weed=50.0)
    shapes = shapes_of(list(m.objects))
    req = [e for e in g.edges if e.required]
    # Each object's required edges form one closed loop along its S_min curve.
    for obj, s in zip(m.objects, shapes):
        mine = [e for e in req if e.objects == (obj.id,)]
        assert sorted(e.u for e in mine) == sorted(e.v for e in mine)
        loop = sum(e.cost for e in mine)
        assert loop == pytest.approx(shapely.buffer(s, m.sensor.r_min, quad_segs=32).exterior.length, rel=2e-3)
        assert max(e.cost for e in mine) <= 5.0 * 1.2
        pts = shapely.points(np.array([(g.vertices[e.u].x, g.vertices[e.u].y) for e in mine]))
        assert shapely.distance(pts, s) == pytest.approx(m.sensor.r_min, rel=1e-3)
    assert g.depot == len(g.vertices) - 1
    rep = coverage(m.objects, m.sensor, [e.waypoints for e in req])
    assert rep.overall_pct == pytest.approx(100.0) and not rep.intrusions


def test_connectivity_edges_are_free_and_weeded():
    m = mission_from(CANONICAL)
    g = subdivision_graph(m, step=5.0, weed=30.0)
    conn = [e for e in g.edges if not e.required]
    assert conn and max(e.cost for e in conn) <= 30.0
    lines = shapely.linestrings(np.array([e.waypoints for e in conn]))
    tree = shapely.STRtree(shapes_of(list(m.objects)))
    assert len(tree.query(lines, predicate="intersects")[0]) == 0
    # Not weeded below the weeding distance: every free short pair is there.
    xy = np.array([(v.x, v.y) for v in g.vertices])
    have = {(min(e.u, e.v), max(e.u, e.v)) for e in conn}
    iu, iv = np.triu_indices(len(xy), 1)
    short = np.hypot(*(xy[iv] - xy[iu]).T) <= 30.0 * (1 - 1e-9)
    iu, iv = iu[short], iv[short]
    seg = shapely.linestrings(np.stack([xy[iu], xy[iv]], axis=1))
    free = np.ones(len(iu), dtype=bool)
    free[tree.query(seg, predicate="intersects")[0]] = False
    assert all((a, b) in have for a, b, f in zip(iu.tolist(), iv.tolist(), free.tolist()) if f)


def test_inspection_graph_has_far_fewer_vertices_than_the_subdivision():
    m = load(ROOT / "missions" / "sparse.toml")
    assert len(subdivision_graph(m).vertices) > 3 * len(build_graph(m, graph="paper").vertices)  # the paper's claim


def test_bad_parameters():
    with pytest.raises(PlannerError, match="step .0.0. and weed"):
        subdivision_graph(mission_from(CANONICAL), step=0.0)
