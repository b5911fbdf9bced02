"""`bcov-mission plan` (k robot tours for a mission, Section IV) and `bcov-mission krpp` (CARPLIB benchmarks)."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer

from executive.cli_common import fail, handles_errors

if TYPE_CHECKING:  # pragma: no cover
    from planner.krpp import Plan

# The planner (numpy, scipy, networkx, shapely) is imported inside the functions:
# every `bcov-mission` invocation, agent and recorder child loads this module,
# and a module-level import would add about half a second to each start-up.

__all__ = ["register", "cover_line", "krpp_json", "plan_json", "plan_mission"]

_METHODS = ("improved", "paper")


def _check(k: int, method: str) -> None:
    from planner.mission import MAX_ROBOTS

    if k < 1:
        fail(f"--robots must be at least 1 (got {k})")
    if k > MAX_ROBOTS:
        fail(f"--robots must be at most {MAX_ROBOTS} (got {k})")
    if method not in _METHODS:
        fail(f"--method must be one of {', '.join(_METHODS)} (got {method!r})")


def _gap(plan: Plan) -> float | None:
    if plan.lower_bound > 0:
        return 100.0 * (plan.max_length - plan.lower_bound) / plan.lower_bound
    return None


def krpp_json(plan: Plan, name: str, k: int, depot: int) -> dict[str, Any]:
    """The ``krpp --json`` document; vertex numbers as in the file (1-based)."""
    from planner.tour import tour_vertices

    tours = []
    for t in plan.tours:
        walk = [v + 1 for v in tour_vertices(t)] if t.steps else [depot + 1]
        tours.append({"walk": walk, "edges": [s.edge for s in t.steps], "length": t.length})
    return {
        "instance": name,
        "robots": k,
        "method": plan.method,
        "tours": tours,
        "max_tour_length": plan.max_length,
        "total_length": plan.total_length,
        "lower_bound": plan.lower_bound,
        "gap_to_lower_bound_pct": _gap(plan),
        "unreachable_edges": list(plan.unreachable),
        "timings_ms": plan.timings_ms,
    }


def _table(rows: list[tuple[str, str, str, str]], head: tuple[str, str, str, str]) -> list[str]:
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(4)]
    fmt = lambda r: "  ".join(c.rjust(w) if i else c.ljust(w) for i, (c, w) in enumerate(zip(r, widths)))  # noqa: E731
    return [fmt(head), fmt(tuple("-" * w for w in widths)), *map(fmt, rows)]


def _summary(plan: Plan, title: str, extra_timings: dict[str, float] | None = None) -> list[str]:
    rows = []
    for i, (g, t) in enumerate(zip(plan.groups, plan.tours)):
        rows.append((f"r{i + 1}", f"{t.length:.1f}", str(len(g)), str(len(t.steps))))
    lines = [title, *_table(rows, ("robot", "length", "required", "steps"))]
    gap = _gap(plan)
    lines.append(
        f"max tour {plan.max_length:.1f}, total {plan.total_length:.1f}, lower bound {plan.lower_bound:.1f}"
        + (f", gap {gap:.1f}%" if gap is not None else "")
    )
    timings = dict(extra_timings or {})
    timings.update(plan.timings_ms)
    if timings:
        lines.append("time (ms): " + ", ".join(f"{k} {v:.1f}" for k, v in timings.items()))
    return lines


def cover_line(choice) -> str:
    """Which cover the plan is on, and the longest tour of each cover tried."""
    if sum(m is not None for _, m in choice.tried) == 1:
        return f"cover {choice.cover}" + (" (the other covers give the same graph)" if len(choice.tried) > 1 else "")
    tried = ", ".join(f"{c} {m:.1f}" if m is not None else f"{c} (same graph as an earlier one)" for c, m in choice.tried)
    return f"cover {choice.cover}, the shortest longest tour of: {tried}"


def plan_mission(mission, k: int, method: str, *, seed: int = 0, iterations: int | None = None,
                 budget: float | None = None, progress=None, cover: str = "best"):
    """Build the graph and plan: (choice, timings_ms with graph/total), ``choice`` a
    ``planner.cover_choice.CoverChoice`` (the graph and plan of the chosen cover).

    ``cover``: "best" (the routing chooses among ``planner.cover_choice.covers_to_try``) or a
    cover's name.  With several covers the graph and shortest-path times are their sums, the kRPP
    phases are the chosen plan's, and ``other_covers`` is the planning of the others; a
    ``budget`` is shared evenly among the covers.
    ``progress``: an ``executive.progress.Progress`` shown each phase (default: none)."""
    from executive.cli_graph import timed_graph
    from executive.progress import Progress
    from planner.cover_choice import choose_cover, covers_to_try
    from planner.graph import MissionGraphs
    from planner.krpp import solve

    progress = Progress(quiet=True) if progress is None else progress
    covers = covers_to_try(mission, method, cover)
    kind = "paper" if method == "paper" else "cover"  # paper: the Section III graph too
    graphs = MissionGraphs(mission, covers, kind)  # type: ignore[arg-type]  # the covers share their common steps
    share = None if budget is None else budget / len(covers)
    spent = {"graph": 0.0, "shortest_paths": 0.0, "krpp": 0.0}
    t0 = time.perf_counter()

    def build(m, name):
        t = time.perf_counter()
        label = "graph" if len(covers) == 1 else f"graph ({name} cover)"
        g, _ = timed_graph(m, progress, cover=name, label=label, graphs=graphs)
        spent["built_at"] = time.perf_counter()
        spent["graph"] += spent["built_at"] - t
        return g

    def plan(net, sp):
        t = time.perf_counter()
        spent["shortest_paths"] += t - spent["built_at"]  # choose_cover's network and shortest paths
        progress.done(f"shortest paths ({net.n_vertices} vertices, {len(net.edges)} edges)", t - spent["built_at"])
        what = f"kRPP: {k} robots, method {method}"
        progress.phase(what)
        p = solve(net, sp, k, method=method, seed=seed, iterations=iterations, time_budget=share,  # type: ignore[arg-type]
                  clock=time.perf_counter)
        spent["krpp"] += time.perf_counter() - t
        progress.done(f"{what}: max tour {p.max_length:.1f}", time.perf_counter() - t)
        return p

    choice = choose_cover(mission, covers, plan, build=build)
    t3 = time.perf_counter()
    timings = {"graph": spent["graph"] * 1e3, "shortest_paths": spent["shortest_paths"] * 1e3}
    for key in ("partition", "connect", "postman", "refine", "improve", "lower_bound"):
        timings[key] = choice.plan.timings_ms.get(key, 0.0)
    if len(covers) > 1:
        timings["other_covers"] = spent["krpp"] * 1e3 - sum(choice.plan.timings_ms.get(key, 0.0) for key in (
            "partition", "connect", "postman", "refine", "improve", "lower_bound"))
    timings["total"] = (t3 - t0) * 1e3
    return choice, timings


def plan_json(mission, graph, plan: Plan, k: int, timings: dict[str, float]) -> dict[str, Any]:
    """The ``plan --json`` document (issue 3 shape, plus a few extra keys)."""
    from planner.tour import tour_waypoints

    tours = []
    for i, (g, t) in enumerate(zip(plan.groups, plan.tours)):
        tours.append({
            "robot": f"r{i + 1}",
            "length": t.length,
            "edges": [s.edge for s in t.steps],
            "required_edges": list(g),
            "waypoints": [list(p) for p in tour_waypoints(graph, t)],
        })
    return {
        "mission": mission.name,
        "robots": k,
        "method": plan.method,
        "graph": {
            "vertices": len(graph.vertices),
            "edges": len(graph.edges),
            "required_edges": sum(1 for e in graph.edges if e.required),
        },
        "tours": tours,
        "idle_robots": [f"r{i + 1}" for i, t in enumerate(plan.tours) if not t.steps],
        "unreachable_edges": list(plan.unreachable),
        "max_tour_length": plan.max_length,
        "total_length": plan.total_length,
        "lower_bound": plan.lower_bound,
        "gap_to_lower_bound_pct": _gap(plan),
        "timings_ms": timings,
    }


@handles_errors
def krpp_cmd(
    instance: Path = typer.Argument(..., help="CARPLIB instance file (.dat).", metavar="INSTANCE.dat", show_default=False),
    robots: int = typer.Option(..., "--robots", "-k", help="Number of robots k (>= 1)."),
    method: str = typer.Option("improved", "--method", help="improved (default) or paper (Section IV-A exactly)."),
    as_json: bool = typer.Option(False, "--json", help="Print the tours as JSON."),
    seed: int = typer.Option(0, "--seed", help="Seed of the balance phase."),
    iterations: int | None = typer.Option(None, "--iterations", help="Balance-phase rounds (default: by size)."),
    budget: float | None = typer.Option(None, "--budget", help="Stop the balance phase after this many seconds."),
) -> None:
    """Solve the min-max k-Rural-Postman problem on a CARPLIB instance (gdb, val, egl)."""
    from planner.carp import load_carp
    from planner.krpp import solve
    from planner.network import shortest_paths

    _check(robots, method)
    inst = load_carp(instance)
    net = inst.network
    t0 = time.perf_counter()
    sp = shortest_paths(net)
    sp_ms = (time.perf_counter() - t0) * 1e3
    if budget is not None and not budget > 0:
        fail(f"--budget must be positive (got {budget})")
    plan = solve(net, sp, robots, method=method, seed=seed, iterations=iterations,  # type: ignore[arg-type]
                 time_budget=budget, clock=time.perf_counter)
    if as_json:
        typer.echo(json.dumps(krpp_json(plan, inst.name, robots, net.depot)))
        return
    head = (f"{inst.name}: |V| = {net.n_vertices}, |E| = {len(net.edges)}, |E_R| = {len(net.required)}, "
            f"k = {robots}, method {method}")
    typer.echo("\n".join(_summary(plan, head, {"shortest_paths": sp_ms})))


@handles_errors
def plan_cmd(
    mission_file: Path = typer.Argument(..., help="Mission file (TOML or GeoJSON site).", metavar="MISSION", show_default=False),
    robots: int | None = typer.Option(None, "--robots", "-k", help="Number of robots (default: team.robots)."),
    method: str = typer.Option("improved", "--method", help="improved (default: cover graph + balance) or paper (Sections III and IV-A exactly)."),
    as_json: bool = typer.Option(False, "--json", help="Print the plan as JSON."),
    plot: Path | None = typer.Option(None, "--plot", help="Save a figure of the tours (.png or .svg).", metavar="FILE"),
    seed: int = typer.Option(0, "--seed", help="Seed of the balance phase."),
    iterations: int | None = typer.Option(None, "--iterations", help="Balance-phase rounds (default: by size)."),
    budget: float | None = typer.Option(None, "--budget", help="Stop the balance phase after this many seconds."),
    geojson: Path | None = typer.Option(None, "--geojson", help="Write the tours as WGS84 LineStrings (GeoJSON site only).", metavar="OUT"),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No phase progress on stderr (also off when stderr is not a terminal)."),
    cover: str = typer.Option("best", "--cover", help="best (default: plan on each cover of a small site, keep the shortest) or one cover: standard, no-bridges, fine, coarse.", metavar="NAME"),
) -> None:
    """Plan k robot tours that inspect every object boundary of MISSION (Sections III-IV)."""
    from executive.progress import Progress
    from planner.mission import load_site

    if plot is not None and plot.suffix.lower() not in (".png", ".svg"):
        fail(f"{plot}: --plot needs a .png or .svg file name")
    site = load_site(mission_file)
    mission = site.mission
    if geojson is not None and site.frame is None:
        fail(f"{mission_file}: --geojson needs a GeoJSON site (a TOML mission has no map frame)")
    k = mission.team.robots if robots is None else robots
    _check(k, method)
    if budget is not None and not budget > 0:
        fail(f"--budget must be positive (got {budget})")
    with Progress(quiet) as progress:
        choice, timings = plan_mission(mission, k, method, seed=seed, iterations=iterations, budget=budget,
                                       progress=progress, cover=cover)
    graph, plan = choice.graph, choice.plan
    doc = plan_json(mission, graph, plan, k, timings)
    doc["cover"] = choice.cover if method != "paper" else None
    doc["covers_tried"] = [{"cover": c, "max_tour_length": m} for c, m in choice.tried] if method != "paper" else []
    if plot is not None:
        from planner.plan_plot import plan_figure

        fig = plan_figure(mission, [t["waypoints"] for t in doc["tours"]], [t["length"] for t in doc["tours"]],
                          title=f"{mission.name}: {k} robots, {method}, max {plan.max_length:.0f}")
        try:
            fig.savefig(plot)
        except OSError as exc:
            fail(f"{plot}: cannot write figure: {exc.strerror or exc}")
    if geojson is not None:
        from executive.cli_convert import write_geojson
        from planner.geojson_site import lines_geojson

        write_geojson(geojson, lines_geojson(site.frame, [
            (t["waypoints"], {"robot": t["robot"], "length_m": t["length"], "edges": t["edges"]}) for t in doc["tours"]
        ], {"mission": mission.name, "max_tour_length_m": plan.max_length}))
    if as_json:
        typer.echo(json.dumps(doc))
        return
    head = (f"{mission.name}: |V| = {doc['graph']['vertices']}, |E| = {doc['graph']['edges']}, "
            f"|E_R| = {doc['graph']['required_edges']}, k = {k}, method {method}")
    lines = _summary(plan, head)
    lines[-1] = "time (ms): " + ", ".join(f"{key} {v:.1f}" for key, v in timings.items())
    if method != "paper":
        lines.insert(-1, cover_line(choice))
    if plan.unreachable:
        lines.append(f"WARNING: {len(plan.unreachable)} required edges cannot be reached from the depot: {list(plan.unreachable)[:20]}")
    if doc["idle_robots"]:
        lines.append(f"idle robots (more robots than required edges to share): {', '.join(doc['idle_robots'])}")
    if plot is not None:
        lines.append(f"figure: {plot}")
    if geojson is not None:
        lines.append(f"tours (WGS84 GeoJSON): {geojson}")
    typer.echo("\n".join(lines))


def register(app: typer.Typer) -> None:
    app.command("plan")(plan_cmd)
    app.command("krpp")(krpp_cmd)
