"""``log plot``: a figure of a recorded mission for people without Foxglove (issue 6).

Draws the site (objects, S_min / S_max curves and required edges of Section III
of Williams & Burdick, ICRA 2006, when the log holds the mission and graph),
each robot's executed path in its scene colour, the robots' positions at every
plan revision (Section V) and where lost robots stopped.
"""

from __future__ import annotations

import bisect

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from executive import messages as m  # noqa: E402
from executive.log_tools import Log, _typed, driven_paths, log_graph, log_mission, site_objects  # noqa: E402
from executive.scene import robot_colour  # noqa: E402
from planner.geometry import offset_ring  # noqa: E402
from planner.shapes import shape_of  # noqa: E402

__all__ = ["log_figure", "revision_points"]


def revision_points(log: Log) -> list[tuple[int, float, list[tuple[str, float, float]]]]:
    """``(plan_seq, time_s, [(robot, x, y), ...])`` for each revision after the first plan:
    every robot's last recorded pose when the first assignment of that plan_seq arrived."""
    firsts: dict[int, int] = {}
    for lm, a in _typed(log, m.Assignment):
        firsts.setdefault(a.plan_seq, lm.log_time)
    seqs = sorted(firsts)[1:]
    poses: dict[str, tuple[list[int], list[tuple[float, float]]]] = {}
    for lm, p in _typed(log, m.Pose):
        ts, xy = poses.setdefault(p.robot, ([], []))
        ts.append(lm.log_time)
        xy.append((p.x, p.y))
    out = []
    for seq in seqs:
        t = firsts[seq]
        where = []
        for robot, (ts, xy) in sorted(poses.items()):
            i = bisect.bisect_right(ts, t) - 1
            if i >= 0:
                where.append((robot, xy[i][0], xy[i][1]))
        out.append((seq, t / 1e9, where))
    return out


def log_figure(log: Log) -> Figure:
    """A new Figure: site, executed paths, revision points, lost robots."""
    fig = Figure(figsize=(9, 7), dpi=120)
    ax = fig.add_subplot(1, 1, 1)
    mission = log_mission(log)
    gm = log_graph(log)
    if mission is not None:
        objects, ignored = site_objects(log, mission)
        for obj in objects:
            s = shape_of(obj)
            x, y = s.exterior.xy
            ax.fill(x, y, color="0.75" if obj.id in ignored else "0.4", lw=0, zorder=1)
            for r, style in ((mission.sensor.r_min, "-"), (mission.sensor.r_max, ":")):
                ring = offset_ring(s, r)
                ring = np.vstack([ring, ring[:1]])
                ax.plot(ring[:, 0], ring[:, 1], style, color="0.6", lw=0.5, zorder=1)
        dx, dy = mission.depot.position
        ax.plot([dx], [dy], "s", ms=8, color="tab:green", zorder=6, label="depot")
    if gm is not None:
        segs = [e.waypoints for e in gm.graph.edges if e.required and len(e.waypoints) >= 2]
        if segs:
            ax.add_collection(LineCollection(segs, colors="0.15", linewidths=0.6, alpha=0.5, zorder=2,
                                             label="required edges"))
        if mission is None:
            d = gm.graph.vertices[gm.graph.depot]
            ax.plot([d.x], [d.y], "s", ms=8, color="tab:green", zorder=6, label="depot")
    paths = driven_paths(log)
    for p in paths:
        if len(p.waypoints) < 1:
            continue
        xy = np.asarray(p.waypoints)
        col = robot_colour(p.robot)
        ax.plot(xy[:, 0], xy[:, 1], "-", color=col, lw=1.6, alpha=0.9, zorder=3,
                label=f"{p.robot}{' (lost)' if p.partial else ''}")
        if p.partial:
            ax.plot([xy[-1, 0]], [xy[-1, 1]], "X", ms=11, color=col, mec="black", zorder=7)
    for i, (seq, _t, where) in enumerate(revision_points(log)):
        if not where:
            continue
        xs = [w[1] for w in where]
        ys = [w[2] for w in where]
        ax.plot(xs, ys, "o", ms=9, mfc="none", mec="black", mew=1.5, zorder=8,
                label="revision points" if i == 0 else None)
        for _robot, x, y in where:
            ax.annotate(f"plan {seq}", (x, y), xytext=(4, 4), textcoords="offset points", fontsize=6, zorder=9)
    ax.set_aspect("equal")
    ax.autoscale_view()
    title = mission.name if mission is not None else (gm.mission if gm is not None else log.path)
    n_rev = len(revision_points(log))
    ax.set_title(f"{title}: executed paths of {len(paths)} robots, {n_rev} revision(s)", fontsize=9)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper right", fontsize=7)
    fig.tight_layout()
    return fig
