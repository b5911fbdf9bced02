"""Done-when 6 of issue 5: hostile traffic on every key during a mission."""

from __future__ import annotations

import random
import threading

import zenoh

from executive import bus
from executive.messages import (
    Assignment,
    Control,
    Heartbeat,
    Pause,
    Pose,
    Progress,
    encode,
)
from tests.executive.procs import MissionRun


def _hostile(ks: bus.KeySpace, rng: random.Random):
    """(key, payload) pairs: garbage, wrong types, wrong robot in key, unknown robot, stale plan."""
    robots = ["r1", "r2", "r3"]
    r = rng.choice(robots)
    other = rng.choice([x for x in robots if x != r])
    garbage = [rng.randbytes(rng.randint(0, 64)), b"{", b"null", b'{"type":"Heartbeat"}', b'[1,2,3]', "é".encode("latin-1"), b'{"type":"Nope","x":1}']
    pose = encode(Pose(robot=r, x=1e308, y=-1e308, heading=0, plan_seq=0, state="driving", remaining=1))
    hb_other = encode(Heartbeat(robot=other, seq=1, state="driving", plan_seq=0))
    prog_unknown = encode(Progress(robot="intruder", plan_seq=99, tour_index=0, edge=0, fraction=0, x=0, y=0, event="finish", edges_done=list(range(400))))
    stale = encode(Assignment(plan_seq=0, robot=r, edges=[], start_vertex=0, end_vertex=0, graph_digest="x", active=False))
    wrong_robot = encode(Assignment(plan_seq=10**9, robot=other, edges=[], start_vertex=0, end_vertex=0, graph_digest="x", active=False))
    old_control = encode(Control(seq=-5, paused=True))
    choices = [
        (ks.heartbeat(r), rng.choice(garbage)),
        (ks.heartbeat(r), pose),  # wrong type on the channel
        (ks.heartbeat(r), hb_other),  # another robot's heartbeat on r's key
        (ks.pose(r), rng.choice(garbage)),
        (ks.progress(r), rng.choice(garbage)),
        (ks.progress(r), encode(Pause())),
        (ks.tour(r), rng.choice(garbage)),
        (ks.progress("intruder"), prog_unknown),  # unknown robot
        (ks.heartbeat("intruder"), encode(Heartbeat(robot="intruder", seq=1, state="driving", plan_seq=0))),
        (ks.assign(r), rng.choice(garbage)),
        (ks.assign(r), stale),  # stale plan_seq
        (ks.assign(r), wrong_robot),  # addressed to another robot
        (ks.control, rng.choice(garbage)),
        (ks.control, old_control),  # stale control
        (ks.status, rng.choice(garbage)),
        (ks.events, rng.choice(garbage)),
        (ks.commands, rng.choice(garbage)),
    ]
    return rng.choice(choices)


def test_hostile_traffic_during_a_mission(tmp_path):
    with MissionRun(tmp_path) as run:
        ks = bus.KeySpace(run.mission.name)
        session = zenoh.open(bus.client_config([run.endpoint]))
        stop = threading.Event()
        sent = {"n": 0, "queries": 0}

        def fuzz() -> None:
            rng = random.Random(1234)
            while not stop.is_set():
                key, payload = _hostile(ks, rng)
                session.put(key, payload)
                sent["n"] += 1
                if sent["n"] % 25 == 0:
                    # garbage queries on every queryable; replies (if any) are ignored
                    for qkey in (ks.command, ks.graph, ks.assign("r1"), ks.state("r2")):
                        for _ in session.get(qkey, payload=rng.randbytes(16), timeout=1.0):
                            pass
                        sent["queries"] += 1
                stop.wait(0.004)

        t = threading.Thread(target=fuzz, daemon=True)
        try:
            token = session.liveliness().declare_token(ks.alive("ghost"))  # a "robot" that never heartbeats
            t.start()
            st = run.wait_end(120)
        finally:
            stop.set()
            t.join(10)
            token.undeclare()
            session.close()
        assert st.phase == "finished", run.logs()
        assert st.coverage == 1.0
        assert sent["n"] > 300
        for reason in ("garbage", "wrong_type", "wrong_key", "unknown_robot"):
            assert st.dropped.get(reason, 0) > 0, st.dropped
        # the agents dropped what was aimed at them (garbage and stale assignments, stale control)
        assert all(r.dropped > 0 for r in st.robots if r.robot in ("r1", "r2", "r3")), st.robots
        # a bare liveliness token is no robot: the ghost never got work
        assert not [a for a in run.obs.assignments if a.robot == "ghost"]
        # nobody crashed: every agent and the supervisor exited on their own with status 0
        for name, p in run.agents.items():
            assert p.wait(30) == 0, (name, run.logs())
        assert run.supervisor.wait(30) == 0
        assert run.coverage_pct() >= 99.9
