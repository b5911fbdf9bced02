"""Partitions in the mission core (issue 12 pt 3): a robot cut from the supervisor keeps driving,
is declared lost and revised away; back, it reports what it inspected meanwhile
(``planner.mission_core.CutReported``).  Only what it genuinely held and drove is credited,
it rejoins, and no edge is then held twice under one plan_seq."""

from __future__ import annotations

import pytest

from planner import mission_core as core
from planner.graph import driven_waypoints
from planner.mission import load
from tests.executive.procs import MISSIONS


@pytest.fixture(scope="module")
def cut_state():
    """sparse, 3 robots; r1 finishes its first step, is cut (token dropped) and revised away."""
    mission = load(MISSIONS / "sparse.toml")
    s, _ = core.start(core.Started(t=0.0, config=core.CoreConfig(robots=3), mission=mission))
    evs = []
    for n in ("r1", "r2", "r3"):
        evs += [core.Joined(t=0.1, robot=n), core.Beat(t=0.1, robot=n, state="driving", plan_seq=1, session=f"zid-{n}")]
    first = s.robots["r1"].tour.steps[0]
    evs += [core.Moved(t=0.2, robot="r1", plan_seq=1, tour_index=0, edge=first.edge, event="finish",
                       edges_done=(first.edge,) if s.net.edges[first.edge].required else (), from_vertex=first.start,
                       to_vertex=first.end),
            core.Gone(t=0.3, robot="r1"), core.Tick(t=0.4)]
    for ev in evs:
        s, _ = core.step(s, ev)
    assert s.robots["r1"].status is core.Member.LOST and s.plan_seq == 2
    return s


def _report(s, robot="r1", plan_seq=1, n=4, session="zid-r1", trail=None, steps=None, t=1.0):
    """r1's honest report: the next ``n`` steps of the tour it was driving under plan 1."""
    tour = s.robots["r1"].tour
    steps = tuple((x.edge, x.start, x.end) for x in tour.steps[1:1 + n]) if steps is None else steps
    if trail is None:
        trail = [p for e, a, _ in steps for p in driven_waypoints(s.graph.edges[e], a)]
    return core.CutReported(t=t, robot=robot, plan_seq=plan_seq, steps=steps, trail=tuple(trail),
                            vertex=steps[-1][2] if steps else -1, session=session)


def _required_held(s, ev):
    return {e for e, _, _ in ev.steps if s.net.edges[e].required and e in s.robots[ev.robot].held.get(ev.plan_seq, ())}


def _no_double_booking(orders):
    seen: dict[tuple[int, int], str] = {}
    for o in orders:
        for e in o.edges if o.active else ():
            assert seen.setdefault((o.plan_seq, e), o.robot) == o.robot, (o.plan_seq, e, o.robot)


def test_the_lost_robots_edges_went_to_the_others(cut_state):
    s = cut_state
    left = set(s.robots["r1"].held[1]) - s.inspected
    assert left and left <= {e for n in ("r2", "r3") for e in s.robots[n].group}


def test_an_honest_report_is_credited_and_the_robot_rejoins(cut_state):
    s, _ = core.step(cut_state, core.Joined(t=0.9, robot="r1"))
    ev = _report(s)
    want = _required_held(s, ev)
    assert want, "the report must name required edges r1 held"
    assert not want & s.inspected
    s2, acts = core.step(s, ev)
    assert want <= s2.inspected and want <= s2.robots["r1"].edges_done
    kinds = [a.kind for a in acts if isinstance(a, core.Emit)]
    assert "credited" in kinds and "rejoined" in kinds and "credit_refused" not in kinds, acts
    assert s2.robots["r1"].status is core.Member.ACTIVE and s2.plan_seq == s.plan_seq + 1
    orders = [a.order for a in acts if isinstance(a, core.Publish)]
    assert any(o.robot == "r1" and o.active for o in orders)
    # nothing credited is booked again, and nothing is booked twice under the new plan
    assert not want & {e for o in orders for e in o.edges}
    _no_double_booking(s2.orders.values())
    # idempotent: the same report again changes nothing and revises nothing
    s3, acts3 = core.step(s2, ev)
    assert s3.inspected == s2.inspected and s3.plan_seq == s2.plan_seq
    assert not [a for a in acts3 if isinstance(a, core.Publish)]


def _not_a_walk(s, steps):
    """``steps`` reversed, after a step on a non-required edge of the graph that does not end where
    the first of them starts: no step then follows on from the one before it (checked here; the
    reversal alone leaves the first step with nothing before it, so it would count as a walk)."""
    bad = tuple(reversed(steps))
    lead = next((i, g.u, g.v) for i, (g, e) in enumerate(zip(s.graph.edges, s.net.edges))
                if not e.required and g.u != g.v and bad[0][1] not in (g.u, g.v))
    bad = (lead, *bad)
    assert all(b != a for (_, _, b), (_, a, _) in zip(bad, bad[1:])), "the forged steps must not chain"
    return bad


def test_forged_reports_are_refused(cut_state):
    s, _ = core.step(cut_state, core.Joined(t=0.9, robot="r1"))
    honest = _report(s)
    want = _required_held(s, honest)
    away = s.graph.vertices[s.graph.depot]
    forged = [
        ("another robot claims r1's edges", _report(s, robot="r2", session="zid-r2")),
        ("a plan_seq never issued", _report(s, plan_seq=99)),
        ("another process with r1's id", _report(s, session="zid-intruder")),
        ("a trail that never left the depot", _report(s, trail=[(away.x, away.y), (away.x + 0.1, away.y)])),
        ("steps that do not make a walk", _report(s, steps=_not_a_walk(s, honest.steps))),
    ]
    for what, ev in forged:
        s2, acts = core.step(s, ev)
        assert not (want & s2.inspected), what
        if ev.robot == "r1" and ev.session != "zid-r1":
            assert s2.robots["r1"].status is core.Member.LOST and s2.plan_seq == s.plan_seq, what  # not let back in
        if ev.robot == "r1" and ev.session == "zid-r1" and ev.plan_seq == 1 and len(want) > 1:
            assert "credit_refused" in [a.kind for a in acts if isinstance(a, core.Emit)], what


def test_a_report_under_the_current_plan_of_a_robot_never_lost_credits_without_revising(cut_state):
    s = cut_state
    r2 = s.robots["r2"]
    steps = tuple((x.edge, x.start, x.end) for x in r2.tour.steps[:3])
    trail = [p for e, a, _ in steps for p in driven_waypoints(s.graph.edges[e], a)]
    ev = core.CutReported(t=1.0, robot="r2", plan_seq=r2.assigned_seq, steps=steps, trail=tuple(trail), vertex=steps[-1][2],
                          session="zid-r2")
    want = {e for e, _, _ in steps if s.net.edges[e].required and e in r2.held[r2.assigned_seq]}
    s2, acts = core.step(s, ev)
    assert want <= s2.inspected
    assert s2.plan_seq == s.plan_seq  # its own edges: nobody else holds them, no revision
    assert s2.robots["r2"].status is core.Member.ACTIVE


def test_crediting_never_changes_its_input_state(cut_state):
    s, _ = core.step(cut_state, core.Joined(t=0.9, robot="r1"))
    before = s.fingerprint()
    core.step(s, _report(s))
    assert s.fingerprint() == before


def test_stale_progress_of_a_revised_away_robot_revises_its_credited_edges_away(cut_state):
    """A short cut (no report, only its next Progress, cumulative): what it held is credited, and
    the robots given those edges meanwhile are revised so that they do not drive them again."""
    s = cut_state
    ev = _report(s)
    done = tuple(sorted(_required_held(s, ev) | s.robots["r1"].edges_done))
    last = ev.steps[-1]
    s2, acts = core.step(s, core.Moved(t=1.0, robot="r1", plan_seq=1, tour_index=4, edge=last[0], event="finish", edges_done=done,
                                       from_vertex=last[1], to_vertex=last[2]))
    new = set(done) - s.inspected
    assert new and new <= s2.inspected
    assert s2.plan_seq == s.plan_seq + 1 and s2.robots["r1"].status is core.Member.LOST
    orders = [a.order for a in acts if isinstance(a, core.Publish)]
    assert orders and not new & {e for o in orders for e in o.edges}
    _no_double_booking(s2.orders.values())


def test_a_rejoined_robot_is_not_lost_again_before_its_next_heartbeat(cut_state):
    """The report is contact: a tick after it, before the robot's next beat reaches the core, must
    not declare it lost for the silence of the partition (it did: "no heartbeat for 1.42 s", a
    spurious loss and revision right after the rejoin, in a live partition test)."""
    s, _ = core.step(cut_state, core.Joined(t=0.9, robot="r1"))
    timeout, silent_since = s.config.heartbeat_timeout, s.robots["r1"].last_hb
    s, _ = core.step(s, _report(s, t=1.0))
    assert s.robots["r1"].status is core.Member.ACTIVE

    def beats_of_the_others(s, t):
        for n in ("r2", "r3"):
            s, _ = core.step(s, core.Beat(t=t, robot=n, state="driving", plan_seq=s.plan_seq, session=f"zid-{n}"))
        return s

    t = 1.0 + 0.9 * timeout
    assert t - silent_since > core.heartbeat_timeout(s, s.robots["r1"])  # late, counted from before the cut
    s2, acts = core.step(beats_of_the_others(s, t), core.Tick(t=t))
    assert s2.robots["r1"].status is core.Member.ACTIVE and "r1" not in s2.pending_lost
    assert not [a for a in acts if isinstance(a, core.Emit) and a.kind == "lost"], acts
    # its silence does count from the report on
    t = 1.0 + 3.5 * timeout
    s3, acts3 = core.step(beats_of_the_others(s2, t), core.Tick(t=t))
    assert [a.robot for a in acts3 if isinstance(a, core.Emit) and a.kind == "lost"] == ["r1"], acts3
