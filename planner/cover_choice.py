"""The routing chooses among alternative covers (issue 10, What to build 4; beyond the paper).

The cover graph's required edges are the exact minimum-length cover of a set of
candidate curves (``planner.cover``).  The shortest cover is not always the one
whose min-max plan is shortest: coarser pieces of S_min leave fewer loose ends
for the postman step (Section IV-A.3) to pair, finer ones let a cover follow a
neighbour's multiview curve more closely, and the outer common tangents of close
pairs (the "bridges") close a loop around a pair that a router may not want.
So each of the named candidate sets of ``planner.graph.COVER_VARIANTS`` is
built and planned (Sections III-IV, the same solver and settings), and the plan
with the shortest longest tour is kept (then the shortest total; ties keep the
earlier cover, ``standard`` first).  Never worse than the standard cover alone:
it is one of the candidates.

Measured (benchmarks/baselines.py, one core): on the shipped missions and the
20 seeded dense fields at k = 3 the chosen plan is up to 6% shorter than the
standard cover's, and each of the four covers wins on some field.  The covers'
graphs share their shapes, regions, GVG, tangents and what every candidate piece
inspects (``planner.graph.MissionGraphs``), so a further cover costs its integer
programs, its connectivity and a plan (sparse: the four graphs 590 -> 350 ms).
It is done on sites of at most ``CHOICE_MAX_OBJECTS`` objects (where a plan
takes about a second); larger sites, and ``--method paper`` (the paper's graph
exactly), use the standard cover only.

The choice is a pure function of the mission, k and the solver settings, and
it is recorded (``planner.mission_core.CoreConfig.cover``), so that a replay of
the mission's log, ``simulate`` and a standby supervisor build the same graph.
"""

from __future__ import annotations

from typing import Callable, NamedTuple, Sequence

from planner.cover_variants import COVER_VARIANTS, CoverName
from planner.errors import PlannerError
from planner.graph import InspectionGraph, MissionGraphs
from planner.krpp import Plan
from planner.mission import Mission
from planner.network import Network, ShortestPaths, network_from_graph, shortest_paths

__all__ = ["CHOICE_MAX_OBJECTS", "CoverChoice", "choose_cover", "covers_to_try"]

CHOICE_MAX_OBJECTS = 40
"""Sites with more objects use the standard cover only.  Each cover tried costs a plan and its
graph's own steps (the integer programs of its cover and its connectivity; the rest is shared):
about 0.2-1 s each for 10-20 objects, 4-7 s at 120 objects (field-120, k = 6), minutes at 1,000
(the 60 s target of issue 10 is for one graph and one plan)."""


class CoverChoice(NamedTuple):
    """The chosen cover, its graph, network, shortest paths and plan, and what was tried."""

    cover: CoverName
    graph: InspectionGraph
    net: Network
    sp: ShortestPaths
    plan: Plan
    tried: tuple[tuple[CoverName, float | None], ...]
    """Each cover tried, in order, with its plan's longest tour (None: the same graph as an earlier cover's, not planned again)."""


def covers_to_try(mission: Mission, method: str, requested: str = "best") -> tuple[CoverName, ...]:
    """The covers the routing chooses among.

    ``requested`` "best" (the default): all of ``COVER_VARIANTS`` on a site of at most
    ``CHOICE_MAX_OBJECTS`` objects with the cover graph, else ``standard`` only (module
    docstring); a name: that cover only.  ``--method paper`` has the paper's graph, no cover.
    """
    names = ", ".join(COVER_VARIANTS)
    if requested != "best" and requested not in COVER_VARIANTS:
        raise PlannerError(f"--cover {requested!r}: use best or one of {names}")
    if method == "paper":
        if requested not in ("best", "standard"):
            raise PlannerError(f"--cover {requested}: --method paper uses the paper's graph (Section III), not a cover")
        return ("standard",)
    if requested != "best":
        return (requested,)  # type: ignore[return-value]
    if len(mission.objects) > CHOICE_MAX_OBJECTS:
        return ("standard",)
    return tuple(COVER_VARIANTS)  # type: ignore[return-value]


def _key(plan: Plan) -> tuple[float, float]:
    return (plan.max_length, plan.total_length)


def choose_cover(
    mission: Mission,
    covers: Sequence[CoverName],
    plan: Callable[[Network, ShortestPaths], Plan],
    *,
    build: Callable[[Mission, CoverName], InspectionGraph] | None = None,
) -> CoverChoice:
    """Build the graph of each of ``covers`` and ``plan(net, sp)`` on it; keep the shortest.

    Parameters
    ----------
    mission : the mission.
    covers : names of ``planner.graph.COVER_VARIANTS`` (e.g. :func:`covers_to_try`), at least one.
        The first is kept on ties.
    plan : the planner, e.g. ``lambda net, sp: planner.krpp.solve(net, sp, k)``.
    build : ``build(mission, cover) -> InspectionGraph`` (default: the cover graphs of
        ``planner.graph.MissionGraphs``, which share their common steps); the shell injects a
        timed one.
    """
    if not covers:
        raise ValueError("choose_cover needs at least one cover")
    if build is None:
        graphs = MissionGraphs(mission, covers)
        build = lambda m, c: graphs.build(c)[0]  # noqa: E731
    best: CoverChoice | None = None
    seen: list[InspectionGraph] = []
    tried: list[tuple[CoverName, float | None]] = []
    for name in covers:
        graph = build(mission, name)
        if any(graph == g for g in seen):  # same required edges (e.g. no close pair: no bridges)
            tried.append((name, None))
            continue
        seen.append(graph)
        net = network_from_graph(graph)
        sp = shortest_paths(net)
        p = plan(net, sp)
        tried.append((name, p.max_length))
        if best is None or _key(p) < _key(best.plan):
            best = CoverChoice(name, graph, net, sp, p, ())
    assert best is not None
    return best._replace(tried=tuple(tried))
