"""The inspection-graph figure (Fig. 1 of Section III): what is drawn, checked on the axes' artists."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.collections import LineCollection
from matplotlib.colors import to_rgba
from matplotlib.patches import Polygon as MplPolygon

from planner.graph import build_graph
from planner.mission import load
from planner.plots import KIND_COLOURS, graph_figure
from planner.shapes import shapes_of
from tests.common import ROOT


@pytest.fixture(scope="module")
def sparse():
    m = load(ROOT / "missions" / "sparse.toml")
    return m, build_graph(m)


def _close(rgba, colour) -> bool:
    return np.allclose(to_rgba(rgba)[:3], to_rgba(colour)[:3])


def test_graph_figure_draws_every_element_of_fig_1(sparse):
    m, g = sparse
    ax = graph_figure(m, g).axes[0]
    # required edges: one collection per kind, coloured by kind, one segment per edge
    by_label = {c.get_label(): c for c in ax.collections if isinstance(c, LineCollection)}
    kinds = {e.kind for e in g.edges if e.required}
    assert kinds >= {"gvg", "tangent", "boundary"}
    for kind in kinds:
        coll = by_label[kind]
        assert len(coll.get_segments()) == sum(1 for e in g.edges if e.required and e.kind == kind)
        assert _close(coll.get_colors()[0], KIND_COLOURS[kind])
    # connectivity edges: all of them, faint
    faint = [c for c in ax.collections if isinstance(c, LineCollection) and c.get_label() not in kinds]
    assert len(faint) == 1
    assert len(faint[0].get_segments()) == sum(1 for e in g.edges if not e.required)
    assert faint[0].get_alpha() < 0.5
    # objects filled: one dark patch per object, with the object's area
    patches = [p for p in ax.patches if isinstance(p, MplPolygon)]
    dark = [p for p in patches if _close(p.get_facecolor(), "0.35")]
    assert len(dark) == len(m.objects)
    areas = sorted(abs(_area(p.get_xy())) for p in dark)
    assert areas == pytest.approx(sorted(s.area for s in shapes_of(list(m.objects))), rel=1e-6)
    # multiview regions shaded (the region and its truncation)
    gold = [p for p in patches if _close(p.get_facecolor(), "gold")]
    assert len(gold) >= 2 * g.multiview_regions > 0
    # S_min (solid) and S_max (dotted) curves of every object
    lines = ax.get_lines()
    curves = [ln for ln in lines if ln.get_marker() in ("None", "", None) and _close(ln.get_color(), "0.55")]
    assert sorted(ln.get_linestyle() for ln in curves) == sorted(["-", ":"] * len(m.objects))
    # the depot marked where it is, and every vertex drawn
    (depot,) = [ln for ln in lines if ln.get_marker() == "s"]
    assert tuple(np.ravel(depot.get_xydata())) == pytest.approx(tuple(m.depot.position))
    (verts,) = [ln for ln in lines if ln.get_marker() == "o"]
    assert len(verts.get_xdata()) == len(g.vertices)


def test_connectivity_edges_can_be_left_out(sparse):
    m, g = sparse
    ax = graph_figure(m, g, connect=False).axes[0]
    labels = {c.get_label() for c in ax.collections if isinstance(c, LineCollection)}
    assert labels == {e.kind for e in g.edges if e.required}


def _area(xy) -> float:
    x, y = np.asarray(xy).T
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
