"""The inspection-graph figure (Fig. 1 of Section III): what is drawn, checked on the axes' artists."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.collections import LineCollection
from matplotlib.colors import to_rgba
from matplotlib.patches import Polygon as MplPolygon

from planner.plots import KIND_COLOURS, graph_figure
from planner.shapes import shapes_of
from tests.common import planned


@pytest.fixture(scope="module")
def sparse():
    return planned("sparse")[:2]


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


def test_simulation_figure_shows_progress_at_the_first_event_then_the_complete_paths(sparse):
    import math

    from planner.events import Event
    from planner.sim_plot import path_until, simulation_figure
    from planner.simulate import simulate

    m, g, net, sp, plan = planned("sparse", 3, "paper")
    t_fail = 0.4 * plan.max_length / m.team.speed
    res = simulate(m, g, net, sp, plan, [Event(t_fail, "fail", robot="r1")], method="paper")
    fig = simulation_figure(res, tuple(m.depot.position))
    left, right = fig.axes
    assert f"t = {t_fail:.1f} s" in left.get_title() and "fail" in left.get_title()
    assert f"makespan {res.makespan:.1f} s" in right.get_title() and "coverage 100.0%" in right.get_title()

    def paths(ax):
        return {ln.get_label(): ln.get_xydata() for ln in ax.get_lines() if not ln.get_label().startswith("_")}

    # left: each robot's path up to the event, which is shorter than what it drove in all
    got = paths(left)
    assert set(got) == {"r1", "r2", "r3"}
    for r in res.robots:
        xy = got[r.robot]
        assert np.allclose(xy, path_until(r.waypoints, r.times, t_fail))
        drove_then = float(np.hypot(*np.diff(xy, axis=0).T).sum())
        assert drove_then == pytest.approx(min(r.length, t_fail * m.team.speed), rel=1e-6)
    # right: the complete driven paths, the failed robot marked with an x where it stopped
    full = paths(right)
    for r in res.robots:
        assert np.allclose(full[f"{r.robot} ({r.status})"], r.waypoints)
    (cross,) = [ln for ln in right.get_lines() if ln.get_marker() == "x"]
    assert math.dist(tuple(np.ravel(cross.get_xydata())), res.robots[0].waypoints[-1]) < 1e-9
