"""Figure of a k-robot plan in the spirit of Fig. 3(a) of Williams & Burdick
(ICRA 2006, Section VI): the objects, and each robot's tour in its own colour
with arrows showing the driving direction.  Matplotlib Agg; no file IO here
(the CLI saves the figure).
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from planner.shapes import shape_of  # noqa: E402

__all__ = ["plan_figure"]


def _arrows(ax, pts: np.ndarray, colour, every: float) -> None:
    """Arrow heads spaced ``every`` apart along the polyline."""
    if len(pts) < 2:
        return
    seg = np.diff(pts, axis=0)
    seg_len = np.hypot(seg[:, 0], seg[:, 1])
    s = np.concatenate(([0.0], np.cumsum(seg_len)))
    if s[-1] <= 0:
        return
    for mark in np.arange(every / 2, s[-1], every):
        i = int(np.searchsorted(s, mark, side="right") - 1)
        i = min(i, len(seg) - 1)
        if seg_len[i] <= 0:
            continue
        f = (mark - s[i]) / seg_len[i]
        p = pts[i] + f * seg[i]
        d = seg[i] / seg_len[i] * every * 0.01
        ax.annotate("", xy=p + d, xytext=p, arrowprops=dict(arrowstyle="-|>", color=colour, lw=0, mutation_scale=9))


def _colours(k: int) -> list:
    """One distinct colour per robot: tab10 / tab20, evenly spaced turbo beyond 20."""
    if k <= 10:
        return [matplotlib.colormaps["tab10"](i) for i in range(k)]
    if k <= 20:
        return [matplotlib.colormaps["tab20"](i) for i in range(k)]
    return [matplotlib.colormaps["turbo"](x) for x in np.linspace(0.05, 0.95, k)]


def plan_figure(mission, paths, lengths=None, *, title: str | None = None) -> Figure:
    """Objects plus one coloured, directed polyline per robot.

    Parameters
    ----------
    mission : Mission
    paths : sequence of polylines, one per robot (``r1``, ``r2``, ...)
    lengths : sequence of float, optional
        Tour lengths for the legend.
    title : str, optional
    """
    fig = Figure(figsize=(8, 6), dpi=120)
    ax = fig.add_subplot(1, 1, 1)
    for obj in mission.objects:
        g = shape_of(obj)
        x, y = g.exterior.xy
        ax.fill(x, y, color="0.35", lw=0)
    colours = _colours(len(paths))
    span = 1.0
    allp = [np.asarray(p, dtype=float) for p in paths if len(p)]
    if allp:
        stack = np.vstack(allp)
        span = float(max(np.ptp(stack[:, 0]), np.ptp(stack[:, 1]), 1.0))
    for i, p in enumerate(paths):
        pts = np.asarray(p, dtype=float).reshape(-1, 2)
        colour = colours[i]
        label = f"r{i + 1}" + (f" ({lengths[i]:.0f})" if lengths is not None else "")
        if len(pts) >= 2:
            ax.plot(pts[:, 0], pts[:, 1], "-", color=colour, lw=1.4, label=label, alpha=0.9)
            _arrows(ax, pts, colour, every=span / 12)
        else:
            ax.plot([], [], "-", color=colour, label=label + " idle")
    dx, dy = mission.depot.position
    ax.plot([dx], [dy], marker="s", color="k", ms=7, zorder=5, label="depot")
    ax.set_aspect("equal")
    ax.legend(loc="best", fontsize=7)
    ax.set_title(title or f"{mission.name}: {len(paths)} robots")
    fig.tight_layout()
    return fig
