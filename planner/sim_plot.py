"""Figures of a simulated mission with plan revision, like Fig. 3(b)-(d) of
Williams & Burdick (ICRA 2006, Section VI-B/C): the robots' progress at the
first event, then the complete paths driven after revision.

Pure figure building (matplotlib, Agg backend); the CLI saves the figure.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

from matplotlib.axes import Axes  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from planner.shapes import shape_of  # noqa: E402

__all__ = ["simulation_figure", "path_until"]

_COLOURS = ["tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan", "0.3"]


def path_until(waypoints, times, t: float) -> list[tuple[float, float]]:
    """The part of a driven path reached by time ``t`` (interpolated at ``t``)."""
    out = []
    for i, (p, ti) in enumerate(zip(waypoints, times)):
        if ti <= t:
            out.append(tuple(p))
            continue
        if i > 0:
            (x0, y0), t0 = waypoints[i - 1], times[i - 1]
            a = (t - t0) / (ti - t0) if ti > t0 else 0.0
            out.append((x0 + a * (p[0] - x0), y0 + a * (p[1] - y0)))
        break
    return out


def _draw_site(ax: Axes, objects, ignored, added_at, t: float | None, depot) -> None:
    for o in objects:
        if t is not None and o.id in added_at and added_at[o.id] > t:
            continue
        s = shape_of(o)
        x, y = s.exterior.xy
        faded = o.id in ignored and t is None
        ax.fill(x, y, color="0.8" if faded else "0.35", lw=0, hatch="//" if o.id in added_at else None)
        c = s.centroid
        ax.annotate(o.id, (c.x, c.y), ha="center", va="center", fontsize=5, color="black" if faded else "white")
    ax.plot([depot[0]], [depot[1]], "s", ms=7, color="tab:green", zorder=6)
    ax.set_aspect("equal")


def simulation_figure(result, depot: tuple[float, float]) -> Figure:
    """Progress at the first applied event (left) and the complete driven paths (right).

    ``result`` is a ``planner.simulate.SimResult``.  Failed robots end with an
    ``x``; objects added during the mission are hatched, ignored ones faded.
    """
    first = next((e.t for e in result.events if e.applied), None)
    panels = 2 if first is not None else 1
    fig = Figure(figsize=(6.5 * panels, 5.0))
    axes = [fig.add_subplot(1, panels, i + 1) for i in range(panels)]
    ignored = set(result.ignored)
    if first is not None:
        ax = axes[0]
        _draw_site(ax, result.objects, set(), result.added_at, first, depot)
        for i, r in enumerate(result.robots):
            pts = path_until(r.waypoints, r.times, first)
            if len(pts) >= 2:
                xs, ys = zip(*pts)
                ax.plot(xs, ys, color=_COLOURS[i % len(_COLOURS)], lw=1.2, label=r.robot)
                ax.plot([xs[-1]], [ys[-1]], "o", ms=4, color=_COLOURS[i % len(_COLOURS)])
        kinds = ", ".join(f"{e.kind}" for e in result.events if e.applied and abs(e.t - first) < 1e-9)
        ax.set_title(f"progress at t = {first:.1f} s ({kinds})", fontsize=9)
        ax.legend(loc="upper right", fontsize=6)
    ax = axes[-1]
    _draw_site(ax, result.objects, ignored, result.added_at, None, depot)
    for i, r in enumerate(result.robots):
        if len(r.waypoints) >= 2:
            xs, ys = zip(*r.waypoints)
            ax.plot(xs, ys, color=_COLOURS[i % len(_COLOURS)], lw=1.0, label=f"{r.robot} ({r.status})")
            if r.partial:
                ax.plot([xs[-1]], [ys[-1]], "x", ms=8, mew=2, color=_COLOURS[i % len(_COLOURS)])
    ax.set_title(f"complete paths: makespan {result.makespan:.1f} s (planned {result.planned_makespan:.1f} s), coverage {result.coverage_pct:.1f}%", fontsize=9)
    ax.legend(loc="upper right", fontsize=6)
    fig.tight_layout()
    return fig
