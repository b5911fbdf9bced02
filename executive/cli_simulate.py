"""`bcov-mission simulate`: offline mission with events and plan revision (Section V)."""

from __future__ import annotations

import json
import time
from pathlib import Path

import typer

from executive.cli_common import fail, handles_errors
from planner.errors import EventError, MissionError
from planner.events import Event, parse_ids, parse_time, split_at

__all__ = ["register", "parse_events", "result_json"]


def parse_events(
    planned_makespan: float,
    *,
    fails: list[str] = (),
    retasks: list[str] = (),
    add_robots: list[str] = (),
    ignores: list[str] = (),
    add_objects: list[str] = (),
    load_objects=None,
) -> list[Event]:
    """Events from the flag values (T: fraction of the planned makespan, or seconds with 's')."""
    out: list[Event] = []
    for kind, flag, values in (("fail", "--fail", fails), ("retask", "--retask", retasks)):
        for v in values:
            robot, when = split_at(v, flag)
            out.append(Event(parse_time(when, planned_makespan, f"{flag} {v}"), kind, robot=robot))
    for v in add_robots:
        out.append(Event(parse_time(v, planned_makespan, f"--add-robot {v}"), "add_robot"))
    for v in ignores:
        ids, when = split_at(v, "--ignore")
        out.append(Event(parse_time(when, planned_makespan, f"--ignore {v}"), "ignore", ids=parse_ids(ids, f"--ignore {v}")))
    for v in add_objects:
        path, when = split_at(v, "--add-object")
        t = parse_time(when, planned_makespan, f"--add-object {v}")
        try:
            objs = load_objects(path)
        except MissionError as exc:
            raise EventError(f"--add-object {v}: {exc}") from None
        out.append(Event(t, "add_object", objects=tuple(objs), source=path))
    return out


def result_json(result) -> dict:
    """The ``--json`` document of a SimResult."""
    revs = result.revisions
    return {
        "tours": [
            {"robot": r.robot, "partial": r.partial, "status": r.status, "length": r.length, "waypoints": [list(p) for p in r.waypoints]}
            for r in result.robots
        ],
        "events": [
            {
                "t": e.t,
                "kind": e.kind,
                "detail": e.detail,
                "applied": e.applied,
                "revision_ms": revs[e.revision].revision_ms if e.revision is not None else None,
                "result": revs[e.revision].result if e.revision is not None else None,
                "tour_lengths": revs[e.revision].lengths if e.revision is not None else {},
                "kept": list(revs[e.revision].kept) if e.revision is not None else [],
            }
            for e in result.events
        ],
        "planned_makespan": result.planned_makespan,
        "makespan": result.makespan,
        "coverage": result.coverage_pct / 100.0,  # a fraction in JSON, percent in the text
        "required_objects": list(result.required_objects),
        "uninspected_edges": list(result.uninspected),
        "all_lost": result.all_lost,
    }


def _timeline(mission, k: int, method: str, result, cover: str = "standard") -> str:
    on = "" if method == "paper" else f", cover {cover}"
    lines = [f"{mission.name}: {k} robot{'s' if k != 1 else ''}, method {method}{on}, planned makespan {result.planned_makespan:.1f} s"]
    evs = result.events
    for i, e in enumerate(evs):
        lines.append(f"  t = {e.t:8.1f} s  {e.kind:<10} {e.detail}")
        # the revision of an instant is printed after its last event
        if e.revision is None or any(x.revision == e.revision for x in evs[i + 1 :]):
            continue
        rv = result.revisions[e.revision]
        ms = f"{rv.revision_ms:.1f} ms" if rv.revision_ms is not None else "-"
        if rv.result == "all_lost":
            lines.append(f"  {'':13}revision {ms}: every robot lost; {len(rv.uninspected)} required edges uninspected")
            continue
        tours = ", ".join(f"{n} {L:.1f}" + (" (kept)" if n in rv.kept else "") for n, L in rv.lengths.items())
        extra = " (graph rebuilt)" if rv.rebuilt else ""
        if rv.stranded:
            extra += f" (stranded: {', '.join(rv.stranded)})"
        lines.append(f"  {'':13}revision {ms}{extra}: new tour lengths {tours}")
    delta = result.makespan - result.planned_makespan
    pct = 100.0 * delta / result.planned_makespan if result.planned_makespan > 0 else 0.0
    lines.append(f"makespan {result.makespan:.1f} s vs planned {result.planned_makespan:.1f} s ({pct:+.1f}%)")
    for r in result.robots:
        lines.append(f"  {r.robot}: {r.status}, drove {r.length:.1f}" + (" (partial)" if r.partial else ""))
    lines.append(f"coverage {result.coverage_pct:.1f}% of the {len(result.required_objects)} objects still required")
    if result.uninspected:
        lines.append(f"every robot lost: {len(result.uninspected)} required edges uninspected: {list(result.uninspected)}")
    return "\n".join(lines)


@handles_errors
def simulate_cmd(
    mission: Path = typer.Argument(..., help="Mission file (TOML).", metavar="MISSION", show_default=False),
    robots: int = typer.Option(None, "--robots", help="Number of robots (default: team.robots).", metavar="K"),
    fail_: list[str] = typer.Option([], "--fail", help="Robot R fails at T: R@T (T a fraction 0..1 of the planned makespan, or seconds: 40s).", metavar="R@T"),
    retask: list[str] = typer.Option([], "--retask", help="Robot R leaves the mission at T and drives to the depot: R@T.", metavar="R@T"),
    add_robot: list[str] = typer.Option([], "--add-robot", help="A new robot joins at the depot at T.", metavar="T"),
    ignore: list[str] = typer.Option([], "--ignore", help="Objects no longer need inspection: ID,ID,...@T.", metavar="IDS@T"),
    add_object: list[str] = typer.Option([], "--add-object", help="The objects of FILE (TOML with objects tables, checked like a mission's) appear at T: FILE@T.", metavar="FILE@T"),
    method: str = typer.Option("improved", "--method", help="Revision method: improved or paper (Section V exactly).", metavar="METHOD"),
    cover: str = typer.Option("best", "--cover", help="best (default: the cover `plan` and `start` choose) or one of standard, no-bridges, fine, coarse.", metavar="NAME"),
    keep_or_revise: bool = typer.Option(None, "--keep-or-revise/--no-keep-or-revise",
                                        help="Keep-or-revise in revisions (beyond the paper); default: on for improved, off for paper."),
    as_json: bool = typer.Option(False, "--json", help="Print the result as JSON."),
    plot: Path = typer.Option(None, "--plot", help="Save a figure like Fig. 3(b)-(d) to FILE (.png or .svg).", metavar="FILE"),
    world: Path = typer.Option(None, "--world", help="World file ([[objects]]): objects the mission does not know, added when a robot first sees one (within r_max, line of sight).", metavar="FILE"),
) -> None:
    """Simulate a mission with robot failures, retasking, new robots, ignored and new objects."""
    from planner.cover_choice import choose_cover, covers_to_try
    from planner.graph import MissionGraphs, build_graph
    from planner.krpp import solve
    from planner.mission import MAX_ROBOTS, load, load_objects
    from planner.simulate import simulate

    if method not in ("improved", "paper"):
        fail(f"--method {method!r}: use 'improved' or 'paper'")
    if plot is not None and plot.suffix.lower() not in (".png", ".svg"):
        fail(f"{plot}: --plot needs a .png or .svg file name")
    m = load(mission)
    k = m.team.robots if robots is None else robots
    if not 1 <= k <= MAX_ROBOTS:
        fail(f"--robots must be between 1 and {MAX_ROBOTS} (got {k})")
    kind = "paper" if method == "paper" else "cover"  # --method paper: the paper's graph too
    # the cover `start` plans on (planner.cover_choice), with the plan its core makes on it
    covers = covers_to_try(m, method, cover)
    graphs = MissionGraphs(m, covers, kind)  # type: ignore[arg-type]  # the covers share their common steps
    choice = choose_cover(m, covers, lambda net, sp: solve(net, sp, k, method=method),
                          build=lambda mission, name: graphs.build(name)[0])
    graph, net, sp, plan = choice.graph, choice.net, choice.sp, choice.plan
    planned = plan.max_length / m.team.speed
    events = parse_events(planned, fails=fail_, retasks=retask, add_robots=add_robot, ignores=ignore, add_objects=add_object, load_objects=load_objects)

    def run(evs):
        return simulate(m, graph, net, sp, plan, evs, method=method, clock=time.perf_counter, keep=keep_or_revise,
                        build=lambda mission: build_graph(mission, graph=kind, cover=choice.cover), cover=choice.cover)

    world_line = ""
    if world is None:
        result = run(events)
    else:
        from planner.coverage import coverage
        from planner.discovery import discover

        truth = load_objects(world, m)
        events, result, refused = discover(m, truth, events, run)
        for why in refused:
            typer.echo(f"detection refused: {why}", err=True)
        world_pct = coverage(list(m.objects) + truth, m.sensor, [r.waypoints for r in result.robots]).overall_pct
        world_line = (f"world: coverage {world_pct:.1f}% of its {len(m.objects) + len(truth)} objects "
                      f"({sum(e.kind == 'add_object' and 'detected by' in e.source for e in events)} detected)")
    if plot is not None:
        from planner.sim_plot import simulation_figure

        try:
            simulation_figure(result, tuple(m.depot.position)).savefig(plot, dpi=150)
        except OSError as exc:
            fail(f"{plot}: cannot write the figure ({exc.strerror or exc})")
    if as_json:
        typer.echo(json.dumps({**result_json(result), "cover": None if method == "paper" else choice.cover}))
    else:
        typer.echo(_timeline(m, k, method, result, choice.cover))
    if world_line:
        typer.echo(world_line, err=as_json)


def register(app: typer.Typer) -> None:
    app.command("simulate")(simulate_cmd)
