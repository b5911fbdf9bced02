"""Plan revision, Section V of Williams & Burdick (ICRA 2006).

When robots are lost (failed or retasked), robots join, objects stop needing
inspection or new objects appear, the plan is revised from the mission state
instead of being recomputed from scratch:

* V-1, unvisited edges: E'_R is the required edges not yet inspected (plus new
  ones).  A live robot finishes the edge it is on; a lost robot's current edge
  goes back into E'_R.
* V-2, representatives: a live robot's representative is its next required
  edge (in its tour) that is still in E'_R; a new robot's representative
  maximises the summed distance to the existing ones.  The partition step of
  Section IV-A.1 (``planner.partition.partition`` with ``representatives=``)
  groups E'_R around them.
* V-3, new depots: a live robot starts from the end vertex of its current edge
  (v'_depot,i); a new robot starts at the depot.
* V-4, tours: connect, postman tour and refine (``planner.krpp.route``) from that
  start vertex, ending at the original depot.  With ``method="improved"`` the
  balance phase of ``planner.krpp.improve`` runs on the revised groups first.

Beyond the paper:

* keep-or-revise (the paper leaves it to future work, end of VI-B): when a
  robot's remaining original tour still serves its whole new group and is no
  longer than the revised tour, the robot keeps the original remainder;
* the groups whose representatives the partition chose are paired with the
  robots that had none (new robots, robots with no work left) by least
  approach distance (the paper leaves the pairing open);
* with ``method="improved"`` a robot on an edge that needs no inspection may
  turn back when that is shorter;
* with ``method="improved"`` a single loss is a local repair instead of a
  re-partition (:func:`_local_repair`): the survivors keep their remainders,
  and the lost robot's edges go to the robots nearest them, the longest ones
  and some without work, the balance phase running on those only (at k = 100
  it routes a dozen tours instead of 99, and the agents re-route only those);
* every robot lost is a value (:class:`AllLost`) listing the uninspected edges;
* new objects: :func:`remap_state` maps the inspection state onto a rebuilt
  graph by boundary coverage (``planner.coverage``), and
  :func:`nearest_free_vertex` maps a robot's position onto it (see
  ``planner.simulate`` for the whole procedure).

Revision reuses the given all-pairs shortest paths; it never recomputes them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Literal

import msgspec

from planner.errors import EventError
from planner.tour import Tour

__all__ = [
    "RobotPlan",
    "CurrentPlan",
    "TourProgress",
    "MissionState",
    "Changes",
    "RobotRevision",
    "Revision",
    "AllLost",
    "RevisionResult",
    "IMPROVE_ITERATIONS",
    "initial_plan",
    "revise",
    "tour_remainder",
    "edge_views",
    "remap_state",
    "nearest_free_vertex",
]

_EPS = 1e-9
IMPROVE_ITERATIONS = 2
"""Perturbation rounds of the balance phase in a revision (default): revision
must be fast (benchmarks/revision.py); on the sparse mission 2 rounds reach
within a few percent of what 10 reach in about half the time."""
Method = Literal["improved", "paper"]


class RobotPlan(msgspec.Struct, frozen=True):
    """One robot of the current plan: its tour and the required edges it serves.

    ``group`` None means "the required edges its tour traverses".
    """

    robot: str
    tour: Tour
    group: tuple[int, ...] | None = None
    next_edge: int | None = None
    """Representative hint used when the tour itself names none (e.g. after a
    graph rebuild the tour is empty; this is its old next edge in the new graph)."""


class CurrentPlan(msgspec.Struct, frozen=True):
    """The plan being executed.

    ``required`` is the set of edges the mission still requires (after earlier
    drops and additions); None means every required edge of the network.
    """

    robots: tuple[RobotPlan, ...]
    required: frozenset[int] | None = None


class TourProgress(msgspec.Struct, frozen=True):
    """Where a robot is in its tour: driving step ``step`` with ``fraction`` of it done.

    ``step == len(tour.steps)`` means the tour is finished (the robot is at
    ``tour.end``).  ``fraction == 0`` means the robot is at the step's start
    vertex and has not committed to it.
    """

    step: int = 0
    fraction: float = 0.0


class MissionState(msgspec.Struct, frozen=True):
    """Progress of each robot (missing robots: not started) and the required
    edges already inspected."""

    progress: dict[str, TourProgress] = {}
    inspected: frozenset[int] = frozenset()


class Changes(msgspec.Struct, frozen=True):
    """What happened: robots lost (failed or retasked), robots added at the
    depot, required edges dropped (their objects are ignored), edges newly
    required."""

    lost: frozenset[str] = frozenset()
    added: tuple[str, ...] = ()
    dropped: frozenset[int] = frozenset()
    new_required: frozenset[int] = frozenset()


class RobotRevision(msgspec.Struct, frozen=True):
    """One live robot after revision.

    ``finishing`` is the edge it completes before its new tour (None when it
    is at a vertex); ``finish_length`` the distance left on it (see
    ``turned_back``).  ``tour``
    starts at ``start`` (v'_depot,i) and ends at the depot.  ``kept`` is True
    when the robot keeps the remainder of its original tour.
    """

    robot: str
    group: tuple[int, ...]
    start: int
    tour: Tour
    kept: bool
    representative: int | None
    finishing: int | None
    finish_length: float
    added: bool = False
    turned_back: bool = False
    """True: the robot drives back along its current edge (a deadhead, or an
    edge no longer needing inspection) to ``start`` instead of finishing it;
    ``finish_length`` is then the distance back."""
    routed: bool = True
    """True: ``tour`` is ``planner.krpp.route(net, sp, group, start, end, polish=...)`` (an agent
    reproduces it from its order); False: a kept or refined remainder (keep-or-revise), sent as is."""

    @property
    def remaining_length(self) -> float:
        """Distance left to drive: the rest of the current edge plus the tour."""
        return self.finish_length + self.tour.length


class Revision(msgspec.Struct, frozen=True, tag="revised"):
    """The revised plan (Section V).

    ``remaining`` is E'_R, ``committed`` the required edges live robots are
    finishing, ``returned`` the required edges lost robots were driving (now
    back in E'_R).  ``plan`` is the new :class:`CurrentPlan` (tours from the
    new start vertices) to feed into the next revision.
    """

    robots: tuple[RobotRevision, ...]
    remaining: tuple[int, ...]
    committed: tuple[int, ...]
    returned: tuple[int, ...]
    required: frozenset[int]
    plan: CurrentPlan

    @property
    def max_length(self) -> float:
        return max((r.remaining_length for r in self.robots), default=0.0)


class AllLost(msgspec.Struct, frozen=True, tag="all_lost"):
    """Every robot is lost: the required edges left uninspected (ascending)."""

    uninspected: tuple[int, ...]
    required: frozenset[int]


RevisionResult = Revision | AllLost


def initial_plan(robots: Sequence[str], tours: Sequence[Tour], groups: Sequence[Sequence[int]] | None = None, required: frozenset[int] | None = None) -> CurrentPlan:
    """A :class:`CurrentPlan` from a kRPP plan's tours (and groups), robot ``i`` driving ``tours[i]``."""
    if len(robots) != len(tours) or (groups is not None and len(groups) != len(tours)):
        raise EventError(f"{len(robots)} robots for {len(tours)} tours")
    return CurrentPlan(
        tuple(RobotPlan(r, t, None if groups is None else tuple(int(e) for e in g)) for r, t, g in zip(robots, tours, groups or [None] * len(tours))),
        required,
    )


def tour_remainder(net, tour: Tour, progress: TourProgress) -> tuple[int | None, float, Tour]:
    """Split a tour at a robot's position.

    Returns ``(finishing, finish_length, rest)``: the edge the robot is
    committed to (None at a vertex), the distance left on it, and the rest of
    the tour from the vertex where the robot is free again (v'_depot,i).
    """
    n = len(tour.steps)
    j, f = progress.step, progress.fraction
    if not 0 <= j <= n:
        raise EventError(f"progress step {j} is outside the tour (0..{n})")
    if not (0.0 <= f <= 1.0) or math.isnan(f):
        raise EventError(f"progress fraction {f} is outside [0, 1]")
    if j == n:
        return None, 0.0, Tour(tour.end, tour.end, (), 0.0)
    s = tour.steps[j]
    if f <= 0.0:
        rest = tour.steps[j:]
        start = s.start
        finishing, left = None, 0.0
    else:
        rest = tour.steps[j + 1 :]
        start = s.end
        finishing, left = s.edge, (1.0 - f) * net.edges[s.edge].cost
    return finishing, left, Tour(start, tour.end, rest, float(sum(net.edges[x.edge].cost for x in rest)))


def revise(
    net,
    sp,
    plan: CurrentPlan,
    state: MissionState,
    changes: Changes = Changes(),
    *,
    method: Method = "improved",
    end: int | None = None,
    keep: bool = True,
    improve_options: dict | None = None,
    turn_back: bool | None = None,
) -> RevisionResult:
    """Revise a plan after robots are lost or added and edges dropped or added (Section V).

    Parameters
    ----------
    net, sp : Network, ShortestPaths
        The routing network and its all-pairs shortest paths (reused, never
        recomputed).
    plan : CurrentPlan
        The plan being driven.
    state : MissionState
        Each robot's progress and the required edges already inspected.
    changes : Changes
        Robots lost and added, edges dropped and newly required.
    method : {"improved", "paper"}
        "paper": V-1..V-4 exactly.  "improved": also the balance phase of
        ``planner.krpp.improve`` from the new start vertices.
    end : int, optional
        Where every tour ends (default: the network's depot).
    keep : bool
        Apply keep-or-revise (default True).
    turn_back : bool
        Beyond the paper: a live robot on an edge that needs no inspection
        (a deadhead, or an edge already inspected or dropped) may drive back
        to the edge's start vertex when that makes its remaining route shorter.
        False: V-3 exactly (always finish the edge).  Default: True with
        ``method="improved"``, False with ``method="paper"``.
    improve_options : dict, optional
        Keyword arguments of ``planner.krpp.improve`` (default
        ``{"iterations": IMPROVE_ITERATIONS}``).

    Returns
    -------
    Revision or AllLost
        The revised plan, or (every robot lost) the uninspected edges.

    Raises
    ------
    EventError
        On an unknown robot, a duplicate robot name, a bad progress value, or
        an edge id that is not in the network.
    """
    from planner.krpp import route  # late: krpp imports the whole kRPP pipeline
    from planner.partition import partition

    depot = net.depot if end is None else int(end)
    if turn_back is None:
        turn_back = method == "improved"
    names = [r.robot for r in plan.robots]
    if len(set(names)) != len(names):
        raise EventError(f"duplicate robot names in the plan: {names}")
    known = set(names)
    for r in sorted(changes.lost):
        if r not in known:
            raise EventError(f"unknown robot {r!r}; robots are {', '.join(names) or 'none'}")
    for r in state.progress:
        if r not in known:
            raise EventError(f"progress given for unknown robot {r!r}")
    for r in changes.added:
        if r in known:
            raise EventError(f"robot {r!r} already exists")
    if len(set(changes.added)) != len(changes.added):
        raise EventError(f"duplicate added robots: {list(changes.added)}")
    m = len(net.edges)
    for what, ids in (("inspected", state.inspected), ("dropped", changes.dropped), ("new required", changes.new_required)):
        for e in ids:
            if not 0 <= int(e) < m:
                raise EventError(f"{what} edge {e} is not an edge of the network (0..{m - 1})")

    base = frozenset(net.required) if plan.required is None else frozenset(plan.required)
    required = (base | frozenset(changes.new_required)) - frozenset(changes.dropped)
    inspected = frozenset(state.inspected)

    # V-1 / V-3: where each robot is free again, and what it is finishing
    live: list[tuple[RobotPlan, int | None, float, Tour]] = []
    back_of: list[tuple[int, float] | None] = []  # (vertex, distance) if it may turn back
    lost_current: set[int] = set()
    lost_rests: list[Tour] = []
    for rp in plan.robots:
        prog = state.progress.get(rp.robot, TourProgress())
        finishing, left, rest = tour_remainder(net, rp.tour, prog)
        if rp.robot in changes.lost:
            if finishing is not None:
                lost_current.add(finishing)
            lost_rests.append(rest)
            continue
        live.append((rp, finishing, left, rest))
        if finishing is not None and turn_back:
            step = rp.tour.steps[prog.step]
            back_of.append((step.start, net.edges[step.edge].cost * prog.fraction))
        else:
            back_of.append(None)
    committed = {f for _, f, _, _ in live if f is not None and f in required and f not in inspected}
    remaining_set = required - inspected - committed
    returned = tuple(sorted(e for e in lost_current if e in remaining_set))

    if not live and not changes.added:
        return AllLost(tuple(sorted(required - inspected)), required)

    remaining = sorted(remaining_set)

    # V-2: representatives
    reps: list[int | None] = []
    used: set[int] = set()
    for rp, _, _, rest in live:
        group = set(rp.group) if rp.group is not None else required
        rep = None
        for s in rest.steps:
            if s.edge in group and s.edge in remaining_set and s.edge not in used:
                rep = s.edge
                break
        if rep is None and rp.next_edge is not None and rp.next_edge in remaining_set and rp.next_edge not in used:
            rep = int(rp.next_edge)
        if rep is not None:
            used.add(rep)
        reps.append(rep)
    if (method == "improved" and keep and len(changes.lost) == 1 and not changes.added and not changes.dropped
            and not changes.new_required):
        repaired = _local_repair(net, sp, live, lost_rests[0], remaining_set, required, depot, reps, improve_options)
        if repaired is not None:
            new_plan = CurrentPlan(tuple(RobotPlan(r.robot, r.tour, r.group) for r in repaired), required)
            return Revision(tuple(repaired), tuple(remaining), tuple(sorted(committed)), returned, required, new_plan)

    starts = [rest.start for _, _, _, rest in live] + [depot] * len(changes.added)
    reps.extend([None] * len(changes.added))
    k = len(starts)
    groups = partition(net, sp, remaining, k, depot=depot, representatives=reps)
    lefts = [left for _, _, left, _ in live] + [0.0] * len(changes.added)
    groups = _match_free_groups(net, sp, groups, reps, starts, lefts)

    routed: list[Tour] | None = None
    if method == "improved" and remaining:
        from planner.balance import improve_routed

        opts = {"iterations": IMPROVE_ITERATIONS} if improve_options is None else dict(improve_options)
        groups, routed = improve_routed(net, sp, groups, starts, depot, **opts)

    # V-4 and keep-or-revise
    polish = method == "improved"
    out: list[RobotRevision] = []
    for i in range(k):
        group = tuple(int(e) for e in groups[i])
        start = starts[i]
        # the balance phase's tours are route() of its groups already: not routed twice
        tour = routed[i] if routed is not None else route(net, sp, list(group), start, depot, polish=polish)
        kept = False
        if i < len(live):
            rp, finishing, left, rest = live[i]
            name = rp.robot
            if keep and rest.end == depot and set(group) <= {s.edge for s in rest.steps} and rest.length <= tour.length + _EPS:
                tour, kept = rest, True
            back = back_of[i] if finishing not in committed else None
            if back is not None and not kept:
                # the edge it is on needs no inspection: turning back may be shorter
                tour_b = route(net, sp, list(group), back[0], depot, polish=polish)
                if back[1] + tour_b.length < left + tour.length - _EPS:
                    out.append(RobotRevision(name, group, back[0], tour_b, False, reps[i], finishing, back[1], False, True))
                    continue
            out.append(RobotRevision(name, group, start, tour, kept, reps[i], finishing, left, False, routed=not kept))
        else:
            name = changes.added[i - len(live)]
            out.append(RobotRevision(name, group, start, tour, False, None, None, 0.0, True))
    if keep and not changes.added and live:
        held = _keep_all(net, sp, live, remaining_set, required, depot, reps)
        if held is not None and max(r.remaining_length for r in held) <= max(r.remaining_length for r in out) + _EPS:
            out = held
    new_plan = CurrentPlan(tuple(RobotPlan(r.robot, r.tour, r.group) for r in out), required)
    return Revision(tuple(out), tuple(remaining), tuple(sorted(committed)), returned, required, new_plan)


def _match_free_groups(net, sp, groups, reps, starts, lefts):
    """Hand the groups whose representative partition chose (robots without a
    next edge, new robots) to those robots so that the summed approach
    distance (rest of the current edge + start -> nearest edge of the group)
    is least; the paper leaves this pairing open."""
    free = [i for i in range(len(groups)) if reps[i] is None]
    if len(free) < 2:
        return groups
    import numpy as np
    from scipy.optimize import linear_sum_assignment

    cost = np.zeros((len(free), len(free)))
    for a, i in enumerate(free):
        for b, g in enumerate(free):
            if groups[g]:
                ends = [x for e in groups[g] for x in (net.edges[e].u, net.edges[e].v)]
                cost[a, b] = lefts[i] + float(np.min(sp.dist[starts[i], ends]))
    big = float(np.nanmax(np.where(np.isfinite(cost), cost, np.nan))) if np.isfinite(cost).any() else 0.0
    cost = np.where(np.isfinite(cost), cost, 2.0 * big + 1.0)
    rows, cols = linear_sum_assignment(cost)
    out = list(groups)
    for a, b in zip(rows, cols):
        out[free[a]] = groups[free[b]]
    return out


REPAIR_TOURS = 12
"""A local repair hands a lost robot's edges to this many live robots with work nearest them..."""
REPAIR_LONG = 8
"""...and to this many with the longest remaining tours (so that they can hand edges on)..."""
REPAIR_IDLE = 16
"""...and to this many robots without work (nearest first): the balance phase runs on these only.
On field-120 at k = 100 (27 losses, benchmarks in the README) 16 nearest or 4 idle gave the same median and worst
longest tour against the full revision."""


def _claims(live, remaining_set, required):
    """Each live robot's edges of E'_R that the rest of its tour serves (its own group's, in tour order)."""
    claimed: set[int] = set()
    out = []
    for rp, _, _, rest in live:
        mine = set(rp.group) if rp.group is not None else set(required)
        group = []
        for s in rest.steps:
            if s.edge in mine and s.edge in remaining_set and s.edge not in claimed:
                claimed.add(s.edge)
                group.append(s.edge)
        out.append(tuple(group))
    return out, claimed


def _local_repair(net, sp, live, lost_rest, remaining_set, required, depot, reps, improve_options) -> list[RobotRevision] | None:
    """One robot lost (beyond the paper, ``method="improved"``): a repair instead of a re-partition.

    Every live robot keeps the rest of its tour and the edges of E'_R it
    serves; the edges no one serves then (the lost robot's unvisited ones and
    the edge it was on, V-1) go to the REPAIR_TOURS live robots whose service
    edges or start are nearest them, the REPAIR_LONG longest and REPAIR_IDLE
    robots without work, and the balance phase (``planner.balance.improve_routed``)
    runs on those tours only, from their v'_depot (V-3), each counting the rest
    of the edge it is finishing, until their longest is no longer than the
    longest of the untouched ones.  Every other robot, and a chosen one whose
    edges did not change, keeps its tour (keep-or-revise), so the revision
    routes a dozen tours, not k.  None when a remainder does not end at the
    depot (then the full revision runs).
    """
    if not live or any(rest.end != depot for _, _, _, rest in live):
        return None
    groups, claimed = _claims(live, remaining_set, required)
    # the lost robot's edges in the order of the rest of its tour (a good service order), then the others
    loose = remaining_set - claimed
    orphans = [e for e in dict.fromkeys(s.edge for s in lost_rest.steps) if e in loose]
    orphans += sorted(loose - set(orphans))
    if not orphans:
        return _keep_all(net, sp, live, remaining_set, required, depot, reps)
    import numpy as np

    from planner.balance import improve_routed

    ends = np.array(sorted({x for e in orphans for x in (net.edges[e].u, net.edges[e].v)}), dtype=np.int64)
    D = sp.dist
    near_of = []
    for (_, _, _, rest), g in zip(live, groups):
        verts = [rest.start] + [x for e in g for x in (net.edges[e].u, net.edges[e].v)]
        near_of.append(float(np.min(D[np.ix_(np.asarray(verts, dtype=np.int64), ends)])))
    order = sorted(range(len(live)), key=lambda i: (near_of[i], i))
    working = [i for i in order if groups[i]][:REPAIR_TOURS]
    longest = sorted((i for i in range(len(live)) if groups[i]), key=lambda i: (-live[i][2] - live[i][3].length, i))[:REPAIR_LONG]
    working = sorted(set(working) | set(longest))
    idle = [i for i in order if not groups[i]][:REPAIR_IDLE]
    chosen = sorted(working + idle)
    if not chosen:  # pragma: no cover - live is not empty
        return None
    picked = set(chosen)
    fixed = [i for i in range(len(live)) if i not in picked]
    target = max((live[i][2] + live[i][3].length for i in fixed), default=0.0)
    opts = {"iterations": IMPROVE_ITERATIONS} if improve_options is None else dict(improve_options)
    new_groups, tours = improve_routed(net, sp, [list(groups[i]) for i in chosen], [live[i][3].start for i in chosen],
                                       depot, tours=[live[i][3] for i in chosen], extra=orphans,
                                       offsets=[live[i][2] for i in chosen], reuse=True, target=target, **opts)
    out: dict[int, RobotRevision] = {}
    for i, g, tour in zip(chosen, new_groups, tours):
        rp, finishing, left, rest = live[i]
        group = tuple(int(e) for e in g)
        if set(group) <= {s.edge for s in rest.steps} and rest.length <= tour.length + _EPS:
            out[i] = RobotRevision(rp.robot, group, rest.start, rest, True, reps[i] if reps[i] in group else None,
                                   finishing, left, routed=False)
        else:
            out[i] = RobotRevision(rp.robot, group, rest.start, tour, False, reps[i] if reps[i] in group else None,
                                   finishing, left)
    for i in fixed:
        rp, finishing, left, rest = live[i]
        out[i] = RobotRevision(rp.robot, groups[i], rest.start, rest, True, reps[i], finishing, left, routed=False)
    return [out[i] for i in range(len(live))]


def _keep_all(net, sp, live, remaining_set, required, depot, reps) -> list[RobotRevision] | None:
    """Plan-level keep-or-revise: every live robot keeps its own remaining
    edges and the rest of its tour (refined: deadheading shortcut, so never
    longer), if together they still serve all of E'_R."""
    from planner.refine import refine

    groups, claimed = _claims(live, remaining_set, required)
    out = [(rp, finishing, left, rest, group, rep) for (rp, finishing, left, rest), group, rep in zip(live, groups, reps)]
    if claimed != remaining_set or any(rest.end != depot for _, _, _, rest, _, _ in out):
        return None
    held = []
    for rp, finishing, left, rest, group, rep in out:
        tour = refine(net, sp, rest, group, depot) if rest.steps else rest
        kept = tour.steps == rest.steps
        if tour.length > rest.length + _EPS:  # pragma: no cover - refine never lengthens a tour ending at `end`
            tour, kept = rest, True
        held.append(RobotRevision(rp.robot, group, rest.start, tour, kept, rep if rep in group else (group[0] if group else None), finishing, left, False, routed=False))
    return held


# ---------------------------------------------------------------------------
# New objects (beyond the paper)
# ---------------------------------------------------------------------------


def edge_views(graph, objects, sensor, *, tolerance: float | None = None) -> dict[int, dict[str, list[tuple[float, float]]]]:
    """For each required edge, the boundary its own waypoints inspect (``planner.coverage``).

    Returns ``{edge id: {object id: arc-length intervals}}`` for the objects
    the edge names.  ``objects`` are all objects of the site (every one may
    block a sight line).  Depends only on the graph: compute it once per graph.
    """
    from planner.coverage import DEFAULT_TOLERANCE, inspected_intervals_each

    tol = DEFAULT_TOLERANCE if tolerance is None else tolerance
    ids = {o.id for o in objects}
    edges = [e for e in graph.edges if e.required and len(e.waypoints) >= 2 and any(o in ids for o in e.objects)]
    # one pass over all edges (each its own path set): objects prepared and segments indexed once
    got = inspected_intervals_each(objects, sensor, [[list(e.waypoints)] for e in edges], tolerance=tol)
    return {e.id: {oid: arcs[oid] for oid in e.objects if oid in ids} for e, arcs in zip(edges, got)}


def remap_state(
    graph,
    objects,
    sensor,
    paths,
    *,
    ignored: frozenset[str] = frozenset(),
    views: dict | None = None,
    tolerance: float | None = None,
) -> frozenset[int]:
    """Required edges of a (rebuilt) graph already inspected by the executed paths.

    A required edge counts as done when every stretch of boundary its own
    waypoints inspect (on objects not ``ignored``) is already inspected by
    ``paths``, by the sensor model of ``planner.coverage`` (gaps up to
    ``2 * tolerance * r_min`` ignored, as in ``planner.coverage.covered_fraction``).
    An edge that inspects nothing is not counted as done.

    Parameters
    ----------
    graph : InspectionGraph
    objects : list of SiteObject
        Every object of the site (ignored ones still block sight lines).
    sensor : Sensor
    paths : sequence of polylines
        What the robots drove (and, for live robots, what they are committed to drive).
    ignored : frozenset of str
        Objects that no longer need inspection.
    views : dict, optional
        ``edge_views(graph, objects, sensor)``, if already computed.
    """
    from planner.coverage import DEFAULT_TOLERANCE, inspected_intervals, interval_shortfall
    from planner.shapes import shape_of

    tol = DEFAULT_TOLERANCE if tolerance is None else tolerance
    gap = 2.0 * tol * float(sensor.r_min)
    paths = [list(p) for p in paths if len(p) >= 2]
    if not paths or not objects:
        return frozenset()
    if views is None:
        views = edge_views(graph, objects, sensor, tolerance=tol)
    have = inspected_intervals(objects, sensor, paths, tolerance=tol)
    perim = {o.id: shape_of(o).exterior.length for o in objects}
    done = set()
    for eid, mine in views.items():
        need = 0.0
        missing = 0.0
        for oid, arcs in mine.items():
            if oid in ignored:
                continue
            n, x = interval_shortfall(arcs, have.get(oid, []), perim[oid], gap)
            need += n
            missing += x
        if need > 0.0 and missing <= 0.0:
            done.add(eid)
    return frozenset(done)


def nearest_free_vertex(graph, point: tuple[float, float], shapes) -> int | None:
    """The vertex nearest ``point`` joined to it by a straight segment that enters no object.

    ``shapes`` are the objects' shapely polygons.  Returns None when no vertex
    is reachable that way.
    """
    import shapely
    from shapely.geometry import LineString, Point

    px, py = point
    order = sorted(graph.vertices, key=lambda v: (math.hypot(v.x - px, v.y - py), v.id))
    tree = shapely.STRtree(list(shapes)) if len(shapes) else None
    for v in order:
        d = math.hypot(v.x - px, v.y - py)
        geom = Point(px, py) if d < _EPS else LineString([(px, py), (v.x, v.y)])
        if tree is None:
            return v.id
        hits = tree.query(geom, predicate="intersects")
        # entering an object = meeting its interior; touching its boundary is allowed
        if not any(not shapes[int(h)].touches(geom) for h in hits):
            return v.id
    return None
