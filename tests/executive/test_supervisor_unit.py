"""The supervisor shell in-process (one real router session, no agents): add-object and --resume through the core."""

from __future__ import annotations

import pytest

from executive import bus
from executive.supervisor import Supervisor, SupervisorConfig
from tests.executive.procs import MISSIONS


def _member(s, name, state="driving"):
    """Make ``name`` a joined member through the core's own events (token, heartbeat)."""
    from planner import mission_core as core

    t = s.now()
    s.apply(core.Joined(t=t, robot=name))
    s.apply(core.Beat(t=t, robot=name, state=state, plan_seq=s.plan_seq))
    return s.core.robots[name]


def test_add_object_on_the_edge_a_robot_drives_replans_it_from_where_it_turns_back():
    """The supervisor's side of add-object (the agent turns back rather than enter the object,
    tests/agents): the blocked edge is not counted as driven and the robot's new start is the
    free vertex nearest the edge's start, not its end."""
    import math

    from shapely.geometry import Point

    from executive.messages import AddObject, decode
    from planner import mission_core as core
    from planner.mission import Circle, SiteObject, check_new_objects
    from planner.revision import nearest_free_vertex
    from planner.shapes import shapes_of

    s = Supervisor(SupervisorConfig(mission=str(MISSIONS / "sparse.toml"), listen=[f"tcp/127.0.0.1:{bus.free_port()}"], robots=1))
    s.load()
    s.open()
    try:
        s.initial_plan()
        _member(s, "r1", "driving")
        shapes = shapes_of(s.mission.objects)
        depot = s.mission.depot.position
        # a long connectivity edge whose middle is far from every object and the depot
        far = 2 * s.mission.sensor.r_min + 4.0
        candidates = []
        for e in s.core.graph.edges:
            if e.required or len(e.waypoints) < 2:
                continue
            mid = e.waypoints[len(e.waypoints) // 2] if len(e.waypoints) > 2 else tuple((a + b) / 2 for a, b in zip(*e.waypoints[:2]))
            clear = min(sh.distance(Point(mid)) for sh in shapes)
            if clear > far and math.dist(mid, depot) > far:
                candidates.append((e, mid))
        e, mid = max(candidates, key=lambda c: s.core.graph.edges[c[0].id].cost)
        blocker = SiteObject(id="blocker", circle=Circle(tuple(mid), 2.0))
        check_new_objects(s.mission, [blocker], "test")
        s.apply(core.Moved(t=s.now(), robot="r1", plan_seq=s.plan_seq, tour_index=0, edge=e.id, event="start", edges_done=(),
                           from_vertex=e.u, to_vertex=e.v))
        u = s.core.graph.vertices[e.u]
        reply = s.handle_command(AddObject(objects=[blocker]))
        assert reply.ok, reply.message
        a, _ = decode("assign", s.assignments["r1"])
        expected = nearest_free_vertex(s.core.graph, (u.x, u.y), shapes_of(s.core.mission.objects))
        assert a.start_vertex == expected and a.graph_digest == s.core.digest
        assert s.core.graph_seq == s.plan_seq  # progress of older plans (old edge ids) is dropped from now on
    finally:
        s.close()


@pytest.mark.parametrize("cover", ["standard", "fine"])
def test_resume_rebuilds_the_edited_graph_from_the_agents(monkeypatch, cover):
    """``--resume`` after add-object and ignore: the objects and ignored ids the agents hold give the
    same graph (digest), the same required set, and what was inspected before the change; on
    whichever cover the killed supervisor had chosen (``planner.cover_choice``), which is adopted."""
    import msgspec

    from executive.messages import AgentState, encode, graph_digest
    from planner.graph import build_graph
    from planner.mission import Circle, SiteObject, load

    mission = load(MISSIONS / "sparse.toml")
    new = SiteObject(id="new-tank", circle=Circle((120.0, 10.0), 6.0))
    edited = msgspec.structs.replace(mission, objects=list(mission.objects) + [new])
    graph = build_graph(edited, cover=cover)
    digest = graph_digest(graph)
    ign = {"east-2"}
    required = {e.id for e in graph.edges if e.required and not (e.objects and set(e.objects) <= ign)}
    hint = sorted(required)[:5]
    done = sorted(required)[5:8]
    depot = graph.depot
    states = [
        AgentState(robot=name, plan_seq=4, state="driving", assigned=[], edges_done=done if name == "r1" else [],
                   tour_index=0, edge=-1, to_vertex=depot, x=0.0, y=0.0, graph_digest=digest, active=True,
                   steps=[], end_vertex=depot, objects=list(edited.objects), ignored=sorted(ign), inspected=hint)
        for name in ("r1", "r2")
    ]
    s = Supervisor(SupervisorConfig(mission=str(MISSIONS / "sparse.toml"), listen=[f"tcp/127.0.0.1:{bus.free_port()}"],
                                    resume=True, resume_wait=0.2))
    s.load()
    s.open()
    try:
        monkeypatch.setattr("executive.supervisor.busmod.query", lambda *a, **k: [encode(st) for st in states])
        s.resume_state()
        c = s.core
        assert c.digest == digest and c.ignored == ("east-2",) and c.config.cover == cover
        assert set(hint) | set(done) <= c.inspected
        assert {r.status.value for r in c.robots.values()} == {"active"}
        assert set(c.required) == required
    finally:
        s.close()


def test_a_standby_following_the_core_stream_holds_the_active_state_in_any_arrival_order():
    """The standby's replica (issue 12): the active's CoreRecords, delivered out of order and with
    duplicates, replay to the same state (fingerprint) and the same orders; stale epochs are ignored."""
    import random

    from executive.messages import CoreRecord, decode
    from planner import mission_core as core

    cfg = dict(mission=str(MISSIONS / "sparse.toml"), robots=2)
    act = Supervisor(SupervisorConfig(**cfg))  # no session: nothing is published
    act.load()
    act.initial_plan()
    for name in ("r1", "r2"):
        _member(act, name)
    act.apply(core.Tick(t=act.now() + 0.01))
    act.apply(core.Gone(t=act.now(), robot="r2"))
    act.apply(core.Tick(t=act.now() + 0.01))  # r2 lost: a revision
    assert act.plan_seq >= 2
    recs = [decode("core", b)[0] for b in act.record_bytes]
    assert [r.seq for r in recs] == list(range(1, len(recs) + 1))
    sb = Supervisor(SupervisorConfig(**cfg, standby=True))
    sb.load()
    mixed = recs + recs[: len(recs) // 2]
    random.Random(3).shuffle(mixed)
    for r in mixed:
        sb._follow_sample("sup_core", r)
        sb.max_epoch = max(sb.max_epoch, r.epoch)
    assert sb.core.fingerprint() == act.core.fingerprint()
    assert sb.core.orders == act.core.orders and sb._record_seq == len(recs)
    # a record of an older epoch than the one followed is not applied
    sb.max_epoch = 1
    sb._follow_sample("sup_core", CoreRecord(seq=len(recs) + 1, event=core.Tick(t=99.0), epoch=0))
    assert sb._record_seq == len(recs) and sb.stale_epoch == 1


def test_a_heartbeat_before_the_plan_is_dropped_not_fatal():
    """``start --log`` plans when the first agent's token arrives (plan_on_join). Zenoh does not
    order a token against data, so a heartbeat can be drained first: it is dropped and counted
    (it crashed the supervisor with an AttributeError once, under load in the suite)."""
    from executive.messages import Heartbeat, encode

    s = Supervisor(SupervisorConfig(mission=str(MISSIONS / "sparse.toml"), listen=[f"tcp/127.0.0.1:{bus.free_port()}"],
                                    robots=1, plan_on_join=True))
    s.load()
    s.open()
    try:
        beat = encode(Heartbeat(robot="r1", seq=1, state="starting", plan_seq=0))
        s.inbox.put(("heartbeat", s.ks.robot("r1", "heartbeat"), beat, s.t0))
        s.inbox.put(("gone", s.ks.alive("r2"), b"", s.t0))  # a token dropped before the plan: nothing to lose yet
        s._drain()
        assert s.core is None and s.drops.counts.get("unknown_robot") == 2
        s.inbox.put(("alive", s.ks.alive("r1"), b"", s.t0))  # the token plans
        s.inbox.put(("heartbeat", s.ks.robot("r1", "heartbeat"), beat, s.t0))
        s._drain()
        assert s.core is not None and s.core.robots["r1"].seen
    finally:
        s.close()


def test_a_freeze_inside_the_loop_body_judges_no_heartbeat_that_queued_behind_it(monkeypatch):
    """A SIGSTOP can land after the loop's stall check (in the drain, say). On waking, the tick ran
    at once while the heartbeats were still in Zenoh's (also frozen) threads, and every robot was
    declared lost (CI: a supervisor frozen for 3 s ended 'failed no robot left'). The loop now
    measures its own body before the tick, so the gap is forgiven and the robot stays a member."""
    import threading
    import time

    from executive.messages import Heartbeat, encode
    from planner import mission_core as core

    s = Supervisor(SupervisorConfig(mission=str(MISSIONS / "sparse.toml"), listen=[f"tcp/127.0.0.1:{bus.free_port()}"], robots=1))
    s.load()
    s.open()
    beats_after = threading.Event()
    frozen = threading.Event()
    woke_at: list[float] = []
    stop = threading.Event()
    try:
        s.initial_plan()
        _member(s, "r1", "driving")
        drain = s._drain
        calls = [0]

        def drain_then_freeze():
            drain()
            calls[0] += 1
            if calls[0] == 5:  # the process is stopped right after a drain
                frozen.set()
                time.sleep(2.5)  # the freeze is the scenario
                woke_at.append(time.monotonic())

        monkeypatch.setattr(s, "_drain", drain_then_freeze)

        def robot():  # r1 beats at 10 Hz; its beats reach us only 0.2 s after we wake (Zenoh catching up)
            n_after = 0
            while not stop.wait(0.1):
                if frozen.is_set() and (not woke_at or time.monotonic() < woke_at[0] + 0.2):
                    continue
                s.inbox.put(("heartbeat", s.ks.robot("r1", "heartbeat"),
                             encode(Heartbeat(robot="r1", seq=1, state="driving", plan_seq=s.plan_seq)), time.monotonic()))
                n_after += bool(woke_at)
                if n_after >= 15:
                    beats_after.set()

        feeder = threading.Thread(target=robot, daemon=True)
        loop = threading.Thread(target=s.run, args=(stop,), daemon=True)
        feeder.start()
        loop.start()
        assert beats_after.wait(20), "the robot's heartbeats after the freeze"
        stop.set()
        loop.join(10)
        feeder.join(10)
        assert s.core.robots["r1"].status is core.Member.ACTIVE, s.core.message
        assert s.stalls and max(s.stalls) >= 2.4
    finally:
        stop.set()
        s.close()


def test_a_frozen_standby_does_not_take_over_from_an_active_it_hears_again(monkeypatch):
    """A standby stopped for longer than takeover_timeout wakes before Zenoh has delivered the
    active's statuses that queued meanwhile: it counts the active's silence from its own wake, so
    it takes over only from an active that stays silent (here the active is heard again)."""
    import threading
    import time

    from executive.messages import encode
    from planner import mission_core as core

    cfg = dict(mission=str(MISSIONS / "sparse.toml"), robots=1)
    act = Supervisor(SupervisorConfig(**cfg))  # no session: nothing is published
    act.load()
    act.initial_plan()
    _member(act, "r1")
    act.apply(core.Tick(t=act.now() + 0.01))
    sb = Supervisor(SupervisorConfig(**cfg, standby=True))
    sb.load()
    for b in act.record_bytes:
        sb._supervisor_sample("sup_core", b)
    assert sb.core is not None
    sb._tokens["r1"] = True  # the robot is reachable: only the active's silence decides
    monkeypatch.setattr(sb, "_catch_up", lambda: None)
    took = []
    monkeypatch.setattr(sb, "take_over", lambda why: took.append(why))
    status = encode(act.status())

    class FreezingStop(threading.Event):
        """The standby's loop waits here; its 5th wait is a 2.5 s freeze (> takeover_timeout)."""

        calls = 0
        woke: float | None = None

        def wait(self, timeout=None):
            FreezingStop.calls += 1
            if FreezingStop.calls == 5:
                time.sleep(2.5)  # the freeze is the scenario
                FreezingStop.woke = time.monotonic()
            return super().wait(timeout)

    stop = FreezingStop()
    heard_after = threading.Event()

    def active():  # statuses at 10 Hz; during the freeze and 0.3 s after it none is delivered
        n = 0
        while not heard_after.is_set():
            time.sleep(0.1)  # the active's status rate
            if FreezingStop.calls >= 5 and (FreezingStop.woke is None or time.monotonic() < FreezingStop.woke + 0.3):
                continue
            sb.inbox.put(("sup_status", "k", status, time.monotonic()))
            n += FreezingStop.woke is not None
            if n >= 15:
                heard_after.set()
                stop.set()

    feeder = threading.Thread(target=active, daemon=True)
    feeder.start()
    assert sb.follow(stop) is False and not took, took
    assert heard_after.is_set() and sb.stalls and max(sb.stalls) >= 2.4
    feeder.join(10)


def test_the_active_steps_down_only_when_the_standby_went_and_it_reaches_fewer_than_half_the_robots():
    """The active's half of the partition rule (``_check_quorum``, the mirror of the standby's strict
    majority): after the standby's token drops, it steps down when it reaches fewer than half of the
    robots that were in the plan then, and only then (a crashed standby, an even split: it stays)."""

    def active_with(robots: int) -> Supervisor:
        s = Supervisor(SupervisorConfig(mission=str(MISSIONS / "sparse.toml"), robots=robots))  # no session
        s.load()
        s.initial_plan()
        for i in range(1, robots + 1):
            _member(s, f"r{i}")
            s._tokens[f"r{i}"] = True
        return s

    for robots, reached, steps_down in ((3, 1, True), (3, 2, False), (2, 1, False), (4, 1, True), (5, 2, True), (5, 3, False)):
        s = active_with(robots)
        t = 100.0
        s._on_standby_token(False, t)
        for i in range(reached + 1, robots + 1):
            s._tokens[f"r{i}"] = False  # went with the standby's side of the cut
        s._check_quorum(t + 0.5 * s._QUORUM_SETTLE)
        assert s.role == "active"  # not before the tokens that went with the same link had time to arrive
        s._check_quorum(t + 2 * s._QUORUM_SETTLE)
        assert (s.role == "stepped_down") is steps_down, (robots, reached)
        assert s._own_history is steps_down
    # the standby back (a restart, a heal) ends the watch; a watch runs out after takeover_timeout + 1 s
    s = active_with(3)
    s._on_standby_token(False, 100.0)
    s._on_standby_token(True, 100.05)
    s._tokens["r2"] = s._tokens["r3"] = False
    s._check_quorum(100.5)
    assert s.role == "active"
    s._on_standby_token(False, 200.0)
    s._check_quorum(200.0 + s.config.takeover_timeout + 1.5)
    assert s.role == "active" and s._quorum_watch is None
    # at the end of the mission the standby and the robots leave: no watch
    s.core.phase = "finished"  # (the state as the core leaves it when the mission ends)
    s._on_standby_token(False, 300.0)
    s._check_quorum(300.5)
    assert s.role == "active" and s._quorum_watch is None


def test_the_join_window_and_mission_time_start_once_the_graph_is_built():
    """The graph and its shortest paths are built before the session opens (``load``), and no agent
    can join before the graph is served, so the join window (``join_timeout``, robots lost as "never
    joined") and mission time start at ``open``: field-120 planned 58 s after the supervisor started
    under two test suites at once, and every robot was lost at 61 s when the build counted."""
    import time

    s = Supervisor(SupervisorConfig(mission=str(MISSIONS / "sparse.toml"), listen=[f"tcp/127.0.0.1:{bus.free_port()}"], robots=1))
    s.load()
    built = time.monotonic()
    s.open()
    try:
        assert s.t0 >= built
        assert 0.0 <= s.now() < 5.0
    finally:
        s.close()
