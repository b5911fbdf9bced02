"""`bcov-mission graph`: build the inspection graph (Section III), print a summary or JSON, plot it."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer

from executive.cli_common import fail, handles_errors

if TYPE_CHECKING:  # planner.graph pulls in scipy and shapely: imported in the command only
    from planner.graph import InspectionGraph

__all__ = ["register", "graph_json", "summary_lines", "timed_graph"]


def graph_json(graph: InspectionGraph) -> dict[str, Any]:
    """The ``--json`` document: vertices, depot, edges with waypoints, stats."""
    return {
        "vertices": [{"id": v.id, "x": v.x, "y": v.y} for v in graph.vertices],
        "depot": graph.depot,
        "edges": [
            {
                "id": e.id,
                "u": e.u,
                "v": e.v,
                "required": e.required,
                "kind": e.kind,
                "cost": e.cost,
                "objects": list(e.objects),
                "waypoints": [list(p) for p in e.waypoints],
            }
            for e in graph.edges
        ],
        "stats": _stats(graph),
    }


def _stats(graph: InspectionGraph) -> dict[str, int]:
    return {
        "vertices": len(graph.vertices),
        "edges": len(graph.edges),
        "required_edges": sum(1 for e in graph.edges if e.required),
        "inspection_regions": graph.inspection_regions,
        "multiview_regions": graph.multiview_regions,
    }


def summary_lines(name: str, graph: InspectionGraph, timings: dict[str, float]) -> list[str]:
    """Human summary: sizes, regions, edges by kind, time of each step."""
    s = _stats(graph)
    kinds: dict[str, int] = {}
    for e in graph.edges:
        kinds[e.kind] = kinds.get(e.kind, 0) + 1
    lines = [
        f"{name}: |V| = {s['vertices']}, |E| = {s['edges']}, |E_R| = {s['required_edges']}",
        f"regions: {s['inspection_regions']} inspection, {s['multiview_regions']} multiview",
        "edges by kind: " + ", ".join(f"{k} {kinds[k]}" for k in ("gvg", "direct", "tangent", "boundary", "connect") if k in kinds),
        "step times (ms): " + ", ".join(f"{k} {v * 1e3:.1f}" for k, v in timings.items()),
        f"total: {sum(timings.values()) * 1e3:.1f} ms",
    ]
    return lines


def timed_graph(mission, progress, *, graph: str = "cover", cover: str = "standard",
                label: str = "graph", graphs=None) -> tuple[InspectionGraph, dict[str, float]]:
    """The graph of kind ``graph``, cover ``cover`` (``planner.graph.MissionGraphs.build``, of
    ``graphs`` when given: the steps the covers share are run by the first) with each step shown
    on ``progress`` (an ``executive.progress.Progress``) as ``label: step``."""
    from planner.graph import MissionGraphs

    if graphs is None:
        graphs = MissionGraphs(mission, (cover,), graph)  # type: ignore[arg-type]
    steps = graphs.steps()
    following = dict(zip(steps, steps[1:]))

    def on_step(name: str, seconds: float) -> None:
        progress.done(f"{label}: {name}", seconds)
        if name in following:
            progress.phase(f"{label}: {following[name]}")

    progress.phase(f"{label}: {steps[0]}")
    return graphs.build(cover, time.perf_counter, on_step)  # type: ignore[arg-type]


@handles_errors
def graph_cmd(
    mission: Path = typer.Argument(..., help="Mission file (TOML).", metavar="MISSION", show_default=False),
    as_json: bool = typer.Option(False, "--json", help="Print the graph as JSON."),
    plot: Path | None = typer.Option(None, "--plot", help="Save a figure (.png or .svg).", metavar="FILE"),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No phase progress on stderr (also off when stderr is not a terminal)."),
    method: str = typer.Option("improved", "--method", help="improved (default: required edges chosen as a cover) or paper (Section III exactly)."),
    cover: str = typer.Option("standard", "--cover", help="The cover's candidates: standard, no-bridges, fine or coarse (`plan` chooses among them by their tours).", metavar="NAME"),
) -> None:
    """Build the inspection graph of MISSION (Section III) and print a summary, or JSON."""
    if method not in ("improved", "paper"):
        fail(f"--method {method!r}: use 'improved' or 'paper'")
    from planner.cover_choice import covers_to_try
    if plot is not None and plot.suffix.lower() not in (".png", ".svg"):
        fail(f"{plot}: --plot needs a .png or .svg file name")
    from executive.progress import Progress
    from planner.mission import load

    with Progress(quiet) as progress:
        progress.phase("load mission")
        t0 = time.perf_counter()
        m = load(mission)
        progress.done(f"load mission ({len(m.objects)} objects)", time.perf_counter() - t0)
        if cover == "best":
            fail("--cover best: `graph` builds one graph; `plan` chooses the best cover by its tours")
        (name,) = covers_to_try(m, method, cover)
        graph, timings = timed_graph(m, progress, graph="paper" if method == "paper" else "cover", cover=name)
    if as_json:
        typer.echo(json.dumps(graph_json(graph)))
    else:
        for line in summary_lines(m.name, graph, timings):
            typer.echo(line)
    if plot is not None:
        from planner.plots import graph_figure

        fig = graph_figure(m, graph)
        try:
            fig.savefig(plot)
        except OSError as exc:
            fail(f"{plot}: cannot write the figure ({exc.strerror or exc})")
        if not as_json:
            typer.echo(f"figure: {plot}")


def register(app: typer.Typer) -> None:
    app.command("graph")(graph_cmd)
