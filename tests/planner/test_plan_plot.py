"""The plan figure (Fig. 3(a) of Section VI): objects, one colour per robot, arrows in the driving direction."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from matplotlib.colors import to_rgba

from planner.graph import build_graph
from planner.krpp import solve
from planner.mission import load
from planner.network import network_from_graph, shortest_paths
from planner.plan_plot import plan_figure
from planner.tour import tour_waypoints

MISSIONS = Path(__file__).resolve().parents[2] / "missions"


def _plan(name: str, k: int):
    mission = load(MISSIONS / f"{name}.toml")
    graph = build_graph(mission)
    net = network_from_graph(graph)
    plan = solve(net, shortest_paths(net), k, method="paper")
    return mission, [tour_waypoints(graph, t) for t in plan.tours], [t.length for t in plan.tours]


def _segments_through(p, pts, tol=1e-6):
    """Direction vectors of the polyline's segments passing within ``tol`` of ``p``."""
    a, b = pts[:-1], pts[1:]
    ab = b - a
    L2 = np.maximum((ab ** 2).sum(axis=1), 1e-18)
    t = np.clip(((p - a) * ab).sum(axis=1) / L2, 0, 1)
    d = np.hypot(*(a + t[:, None] * ab - p).T)
    return ab[d < tol]


@pytest.mark.parametrize("name,k", [("sparse", 3), ("lone", 12)])
def test_figure_shows_objects_tours_in_own_colours_and_directions(name, k):
    mission, paths, lengths = _plan(name, k)
    fig = plan_figure(mission, paths, lengths)
    (ax,) = fig.axes
    assert len(ax.patches) == len(mission.objects), "each object drawn filled"
    lines = {ln.get_label(): ln for ln in ax.lines}
    colours = []
    for i, p in enumerate(paths):
        label = next(lab for lab in lines if lab.split(" ")[0] == f"r{i + 1}")
        ln = lines[label]
        colours.append(to_rgba(ln.get_color()))
        if len(p) >= 2:
            assert np.allclose(np.column_stack(ln.get_data()), np.asarray(p)), "the robot's full polyline"
        else:
            assert "idle" in label
    assert len(set(colours)) == k, "every robot its own colour"
    assert "depot" in lines and tuple(lines["depot"].get_xydata()[0]) == tuple(mission.depot.position)
    # arrows: on the robot's path, in its colour, pointing along the driving direction
    arrows = [a for a in ax.texts if getattr(a, "arrow_patch", None) is not None]
    driven = [i for i, p in enumerate(paths) if len(p) >= 2]
    seen = set()
    for a in arrows:
        c = to_rgba(a.arrow_patch.get_edgecolor())
        i = colours.index(next(x for x in colours if np.allclose(x, c)))
        pts = np.asarray(paths[i], dtype=float)
        tail, head = np.asarray(a.xyann, dtype=float), np.asarray(a.xy, dtype=float)
        segs = _segments_through(tail, pts)
        assert len(segs), "arrow on the robot's path"
        # a retraced stretch is driven both ways: some segment through the arrow agrees with it
        assert (segs @ (head - tail) > 0).any(), "arrow points the way the robot drives"
        seen.add(i)
    assert seen == set(driven), "every driving robot has direction arrows"
