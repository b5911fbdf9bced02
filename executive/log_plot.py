"""``log plot``: a figure of a recorded mission for people without Foxglove (issue 6).

Draws the site of Section II-III of Williams & Burdick (ICRA 2006): the
objects, their r_max sensor regions and S_min curves, and the required edges;
then each robot's executed path in its scene colour, the robots' positions at
every plan revision (Section V) and where lost robots stopped.

The site comes from the best source the log holds (:func:`log_site`): the
mission file recorded in the metadata (``--mission``), else the last
``/scene/site`` message (objects as filled triangles, S_min / S_max curves),
else the supervisor's GraphMessage (required edges only: the objects are then
unknown and only labelled).
"""

from __future__ import annotations

import bisect
import json
from dataclasses import dataclass, field
from typing import Any

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import shapely  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.patches import PathPatch  # noqa: E402
from matplotlib.path import Path as MplPath  # noqa: E402

from executive import messages as m  # noqa: E402
from executive.log_tools import Log, typed_messages, driven_paths, log_graph, log_mission, site_objects  # noqa: E402
from executive.scene import robot_colour  # noqa: E402
from planner.geometry import offset_ring  # noqa: E402
from planner.schema import robot_order  # noqa: E402
from planner.shapes import shape_of  # noqa: E402

__all__ = ["SiteView", "log_site", "log_figure", "revision_points"]

_MAX_LEGEND_ROBOTS = 12
_SCENE_SITE = "/scene/site"  # executive.recorder.SCENE_SITE (not imported: the recorder pulls in zenoh)


@dataclass
class SiteView:
    """What ``log plot`` draws of the site, whatever part of the log it came from."""

    source: str
    """"mission" (metadata), "scene" (/scene/site), "graph" (GraphMessage only) or "" (nothing)."""
    objects: list[tuple[str, shapely.Polygon]] = field(default_factory=list)
    ignored: set[str] = field(default_factory=set)
    r_min_rings: list[np.ndarray] = field(default_factory=list)
    r_max_rings: list[np.ndarray] = field(default_factory=list)
    required: list[list[tuple[float, float]]] = field(default_factory=list)
    depot: tuple[float, float] | None = None
    labels: list[tuple[str, float, float]] = field(default_factory=list)
    """Object ids placed amid their required edges (when the shapes are unknown)."""
    name: str = ""


def _scene_site(log: Log) -> dict[str, Any] | None:
    for lm in reversed(log.messages):
        if lm.topic == _SCENE_SITE:
            try:
                return json.loads(lm.data)
            except ValueError:
                return None
    return None


def _xy(points: list[dict[str, float]]) -> list[tuple[float, float]]:
    return [(float(p["x"]), float(p["y"])) for p in points]


def _from_scene(view: SiteView, upd: dict[str, Any]) -> None:
    """Objects, bands, required edges and depot of a recorded ``/scene/site`` update."""
    for e in upd.get("entities", []):
        ident = str(e.get("id", ""))
        meta = {kv["key"]: kv["value"] for kv in e.get("metadata", [])}
        if ident.startswith("object/"):
            pts = [p for tri in e.get("triangles", []) for p in _xy(tri.get("points", []))]
            if len(pts) >= 3:
                # objects are convex (Section II), so the hull of the triangles is the object
                hull = shapely.MultiPoint(pts).convex_hull
                if isinstance(hull, shapely.Polygon):
                    view.objects.append((ident[len("object/"):], hull))
        elif ident.startswith("band/"):
            lines = [np.asarray(_xy(ln.get("points", []))) for ln in e.get("lines", [])]
            names = [k for k in ("r_min", "r_max") if meta.get(k, "None") != "None"]
            for k, ring in zip(names, lines):
                if len(ring) >= 3:
                    (view.r_min_rings if k == "r_min" else view.r_max_rings).append(ring)
        elif ident == "edges/required":
            view.required = [_xy(ln.get("points", [])) for ln in e.get("lines", [])]
        elif ident == "depot" and e.get("cubes"):
            p = e["cubes"][0]["pose"]["position"]
            view.depot = (float(p["x"]), float(p["y"]))


def log_site(log: Log) -> SiteView:
    """The site as recorded: mission metadata first, then ``/scene/site``, then the graph."""
    mission = log_mission(log)
    gm = log_graph(log)
    upd = _scene_site(log)
    view = SiteView(source="")
    if mission is not None:
        objects, view.ignored = site_objects(log, mission)
        for obj in objects:
            s = shape_of(obj)
            view.objects.append((obj.id, s))
            view.r_min_rings.append(offset_ring(s, mission.sensor.r_min))
            view.r_max_rings.append(offset_ring(s, mission.sensor.r_max))
        view.depot = tuple(mission.depot.position)
        view.source, view.name = "mission", mission.name
    elif upd is not None:
        _from_scene(view, upd)
        _added, view.ignored = site_objects(log, None)
        if view.objects:
            view.source = "scene"
    if gm is not None:
        g = gm.graph
        view.required = [[(float(x), float(y)) for x, y in e.waypoints] for e in g.edges
                         if e.required and len(e.waypoints) >= 2]
        if view.depot is None and 0 <= g.depot < len(g.vertices):
            view.depot = (g.vertices[g.depot].x, g.vertices[g.depot].y)
        view.name = view.name or gm.mission
        if not view.objects:
            pts: dict[str, list[tuple[float, float]]] = {}
            for e in g.edges:
                if e.required:  # S_min arcs of one object, GVG edges between two: the object sits inside
                    for oid in e.objects:
                        pts.setdefault(oid, []).extend((float(x), float(y)) for x, y in e.waypoints)
            for oid, ps in sorted(pts.items()):
                c = shapely.MultiPoint(ps).convex_hull.centroid
                view.labels.append((oid, c.x, c.y))
            view.source = view.source or "graph"
    elif upd is not None and not view.source and view.required:
        view.source = "scene"
    return view


def revision_points(log: Log) -> list[tuple[int, float, list[tuple[str, float, float]]]]:
    """``(plan_seq, time_s, [(robot, x, y), ...])`` for each revision after the first plan:
    every robot's last recorded pose when the first assignment of that plan_seq arrived."""
    firsts: dict[int, int] = {}
    for lm, a in typed_messages(log, m.Assignment):
        firsts.setdefault(a.plan_seq, lm.log_time)
    seqs = sorted(firsts)[1:]
    poses: dict[str, tuple[list[int], list[tuple[float, float]]]] = {}
    for lm, p in typed_messages(log, m.Pose):
        ts, xy = poses.setdefault(p.robot, ([], []))
        ts.append(lm.log_time)
        xy.append((p.x, p.y))
    out = []
    for seq in seqs:
        t = firsts[seq]
        where = []
        for robot, (ts, xy) in sorted(poses.items(), key=lambda kv: robot_order(kv[0])):
            i = bisect.bisect_right(ts, t) - 1
            if i >= 0:
                where.append((robot, xy[i][0], xy[i][1]))
        out.append((seq, t / 1e9, where))
    return out


def _poly_patch(poly: shapely.Polygon, **kw: Any) -> PathPatch:
    """A patch of a polygon (holes kept), for shapely (multi)polygons."""
    verts: list[Any] = []
    codes: list[int] = []
    for ring in [poly.exterior, *poly.interiors]:
        xy = np.asarray(ring.coords)
        verts.extend(xy)
        codes += [MplPath.MOVETO] + [MplPath.LINETO] * (len(xy) - 2) + [MplPath.CLOSEPOLY]
    return PathPatch(MplPath(np.asarray(verts), codes), **kw)


def _draw_site(ax: Any, view: SiteView) -> None:
    regions = [shapely.Polygon(r) for r in view.r_max_rings if len(r) >= 3]
    if regions:
        union = shapely.union_all(regions)
        for i, part in enumerate(getattr(union, "geoms", [union])):
            if isinstance(part, shapely.Polygon) and not part.is_empty:
                ax.add_patch(_poly_patch(part, facecolor=(0.2, 0.55, 0.85, 0.07), edgecolor=(0.2, 0.55, 0.85, 0.45),
                                         lw=0.6, ls=(0, (2, 2)), zorder=0, gid="region",
                                         label="sensor range r_max" if i == 0 else None))
    if view.r_min_rings:
        ax.add_collection(LineCollection([np.vstack([r, r[:1]]) for r in view.r_min_rings], colors=[(0.8, 0.25, 0.2, 0.6)],
                                         linewidths=0.6, zorder=1, label="S_min (r_min)"))
    if view.required:
        ax.add_collection(LineCollection(view.required, colors=[(0.0, 0.0, 0.0, 0.18)], linewidths=3.0, zorder=2,
                                         capstyle="round", label="required edges", gid="required"))
    first = True
    for oid, poly in view.objects:
        ignored = oid in view.ignored
        ax.add_patch(_poly_patch(poly, facecolor="0.8" if ignored else "0.35", edgecolor="0.15", lw=0.6, zorder=4,
                                 gid=f"object/{oid}",
                                 label=("objects" if first else None), hatch="////" if ignored else None))
        first = False
    for oid, x, y in view.labels:
        ax.annotate(oid, (x, y), ha="center", va="center", fontsize=6, color="0.25", zorder=4)
    if view.depot is not None:
        ax.plot([view.depot[0]], [view.depot[1]], marker="s", ms=9, color="black", ls="none", zorder=9,
                label="depot")


def _status_coverage(log: Log) -> float | None:
    statuses = typed_messages(log, m.MissionStatus)
    return statuses[-1][1].coverage if statuses else None


def log_figure(log: Log) -> Figure:
    """A new Figure: site, executed paths, revision points, lost robots."""
    view = log_site(log)
    paths = driven_paths(log)
    revisions = revision_points(log)
    xs: list[float] = []
    ys: list[float] = []
    for ring in view.r_max_rings:
        xs += list(ring[:, 0])
        ys += list(ring[:, 1])
    for line in view.required:
        xs += [p[0] for p in line]
        ys += [p[1] for p in line]
    for p in paths:
        xs += [w[0] for w in p.waypoints]
        ys += [w[1] for w in p.waypoints]
    w = (max(xs) - min(xs)) if xs else 1.0
    h = (max(ys) - min(ys)) if ys else 1.0
    aspect = min(max(h / w if w > 0 else 1.0, 0.35), 1.6)
    fig = Figure(figsize=(11, max(4.0, 8.2 * aspect + 1.2)), dpi=110)
    ax = fig.add_subplot(1, 1, 1)
    _draw_site(ax, view)
    many = len(paths) > _MAX_LEGEND_ROBOTS  # one legend entry for all paths, lost ones still marked
    for k, p in enumerate(paths):
        if not p.waypoints:
            continue
        xy = np.asarray(p.waypoints)
        col = robot_colour(p.robot)
        label = (f"robot paths ({len(paths)})" if k == 0 else None) if many else \
            f"{p.robot} path{' (lost)' if p.partial else ''}"
        for j, piece in enumerate(p.pieces()):  # a hole in the log is drawn as a hole
            pxy = np.asarray(piece)
            ax.plot(pxy[:, 0], pxy[:, 1], "-", color=col, lw=1.7, alpha=0.95, zorder=5, solid_capstyle="round",
                    label=label if j == 0 else None, gid=f"path/{p.robot}" if j == 0 else f"path/{p.robot}/{j}")
        if p.partial:
            ax.plot([xy[-1, 0]], [xy[-1, 1]], marker="X", ms=14, color=col, mec="black", mew=1.2, ls="none",
                    zorder=8, gid=f"lost/{p.robot}")
            ax.annotate(f"{p.robot} lost", (xy[-1, 0], xy[-1, 1]), xytext=(8, -12), textcoords="offset points",
                        fontsize=8, fontweight="bold", color=col, zorder=10,
                        bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": col, "alpha": 0.85})
    lost = [p.robot for p in paths if p.partial]
    for i, (seq, _t, where) in enumerate(revisions):
        if not where:
            continue
        ax.plot([q[1] for q in where], [q[2] for q in where], "o", ms=10, mfc="none", mec="black", mew=1.6,
                zorder=9, label="robots at a revision" if i == 0 else None, gid=f"revision/{seq}")
        for robot, x, y in where:
            if robot in lost:
                continue  # the lost marker says it
            ax.annotate(f"{robot}: plan {seq}", (x, y), xytext=(7, 5), textcoords="offset points", fontsize=7,
                        zorder=10, bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.75})
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.margins(0.03)
    ax.grid(True, color="0.92", lw=0.5, zorder=-1)
    ax.set_axisbelow(True)
    ax.tick_params(labelsize=8)
    title = view.name or log.path
    parts = [f"{len(paths)} robots", f"lost: {', '.join(lost)}" if lost else "none lost",
             f"{len(revisions)} revision(s)"]
    cov = _status_coverage(log)
    if cov is not None:
        parts.append(f"{100.0 * cov:.0f}% of required edges inspected")
    note = {"graph": "\n(the log has no objects: site drawn from the inspection graph, objects named)",
            "": "\n(the log has no site)"}.get(view.source, "")
    ax.set_title(f"mission {title}: executed paths ({'; '.join(parts)}){note}", fontsize=10)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False, borderaxespad=0.0)
    fig.tight_layout()
    return fig
