"""Figures of the planner (matplotlib, Agg backend; no file IO here, the CLI saves them).

``graph_figure`` draws the inspection graph in the spirit of Fig. 1 of
Williams & Burdick (ICRA 2006, Section III): objects filled, S_min and S_max
curves, multiview regions shaded, required edges coloured by kind,
connectivity edges faint and the depot marked.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from planner.geometry import offset_ring  # noqa: E402
from planner.graph import InspectionGraph  # noqa: E402
from planner.mission import Mission  # noqa: E402
from planner.regions import inspection_regions, multiview_regions, region_hulls  # noqa: E402
from planner.shapes import shapes_of  # noqa: E402

__all__ = ["KIND_COLOURS", "graph_figure", "draw_graph"]

KIND_COLOURS = {
    "gvg": "tab:red",
    "tangent": "tab:orange",
    "boundary": "tab:blue",
    "direct": "tab:purple",
    "connect": "0.75",
}


def _fill(ax: Axes, geom, **kw) -> None:
    for g in getattr(geom, "geoms", [geom]):
        if g.is_empty or g.geom_type != "Polygon":
            continue
        x, y = g.exterior.xy
        ax.fill(x, y, **kw)


def draw_graph(ax: Axes, mission: Mission, graph: InspectionGraph, *, connect: bool = True) -> None:
    """Draw ``graph`` of ``mission`` on ``ax`` (see the module docstring)."""
    r_min, r_max = mission.sensor.r_min, mission.sensor.r_max
    shapes = shapes_of(list(mission.objects))
    groups = inspection_regions(shapes, r_max)
    hulls = region_hulls(shapes, groups, r_min)
    for m in multiview_regions(shapes, groups, hulls, r_max):
        _fill(ax, m.polygon, color="gold", alpha=0.12, lw=0)
        _fill(ax, m.truncated, color="gold", alpha=0.25, lw=0)
    for obj, s in zip(mission.objects, shapes):
        _fill(ax, s, color="0.35", lw=0)
        for r, style in ((r_min, "-"), (r_max, ":")):
            ring = offset_ring(s, r)
            ring = np.vstack([ring, ring[:1]])
            ax.plot(ring[:, 0], ring[:, 1], style, color="0.55", lw=0.5)
        c = s.centroid
        ax.annotate(obj.id, (c.x, c.y), ha="center", va="center", fontsize=6, color="white")
    if connect:
        segs = [e.waypoints for e in graph.edges if not e.required]
        if segs:
            alpha = max(0.04, min(0.35, 400.0 / len(segs)))  # a complete graph swamps the figure
            ax.add_collection(LineCollection(segs, colors=KIND_COLOURS["connect"], linewidths=0.2, alpha=alpha))
    for kind in ("boundary", "tangent", "direct", "gvg"):
        segs = [e.waypoints for e in graph.edges if e.required and e.kind == kind]
        if segs:
            ax.add_collection(LineCollection(segs, colors=KIND_COLOURS[kind], linewidths=1.4, label=kind))
    xy = np.array([(v.x, v.y) for v in graph.vertices])
    ax.plot(xy[:, 0], xy[:, 1], "o", ms=2.5, color="black", zorder=5)
    d = graph.vertices[graph.depot]
    ax.plot([d.x], [d.y], "s", ms=8, color="tab:green", zorder=6, label="depot")
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.legend(loc="upper right", fontsize=7)


def graph_figure(mission: Mission, graph: InspectionGraph, *, connect: bool = True) -> Figure:
    """A new Figure with the inspection graph of ``mission``."""
    fig = Figure(figsize=(9, 9), dpi=120)
    ax = fig.add_subplot(1, 1, 1)
    draw_graph(ax, mission, graph, connect=connect)
    n_req = sum(e.required for e in graph.edges)
    ax.set_title(
        f"{mission.name}: |V|={len(graph.vertices)} |E|={len(graph.edges)} |E_R|={n_req}, "
        f"{graph.inspection_regions} inspection / {graph.multiview_regions} multiview regions",
        fontsize=9,
    )
    fig.tight_layout()
    return fig


