"""Issue 12 pt 5 / Done-when 8: trust nothing on the bus that the mission did not issue.

One live mission (real supervisor and agents, an in-process recorder) meets, at once:
60 s of hostile traffic at ~400 messages/s, the replay of an old log of a finished run aimed
at the same mission's keys, and a second agent started with an id already in use.  None of
it changes the result, and ``log paths`` of the recording passes planner.coverage at 100%."""

from __future__ import annotations

import contextlib
import json
import random
import signal
import subprocess
import threading
import time

import pytest
import zenoh

from executive import bus
from executive.log_tools import driven_paths, log_info, read_log
from executive.messages import Assignment, Heartbeat, MissionStatus, Pose, Progress, encode
from planner.coverage import coverage
from tests.executive.procs import ROOT, MissionRun, Observer, cli
from tests.executive.recorder_support import record_fixture, running_recorder

pytestmark = pytest.mark.skipif(not hasattr(signal, "SIGSTOP"), reason="POSIX signals")

FUZZ_SECONDS = 60.0
FUZZ_RATE = 400.0


def _retarget(src, dst, old_root: str, new_root: str) -> int:
    """Copy the MCAP log ``src`` to ``dst`` with every key of mission ``old_root`` moved to
    ``new_root``: an old run's traffic aimed at the live mission."""
    from mcap.writer import Writer

    log = read_log(str(src))
    with open(dst, "wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("bcov.Any", "jsonschema", b"{}")
        cid: dict[str, int] = {}
        for lm in log.messages:
            topic, data = lm.topic.replace(old_root, new_root, 1), lm.data
            if topic == "/liveliness":
                ev = json.loads(data)
                ev["key"] = ev["key"].replace(old_root, new_root, 1)
                data = json.dumps(ev).encode()
            if topic not in cid:
                cid[topic] = w.register_channel(topic, "json", sid)
            w.add_message(cid[topic], log_time=lm.log_time, data=data, publish_time=lm.publish_time)
        w.finish()
    return len(log.messages)


def _hostile(ks: bus.KeySpace, rng: random.Random, digest: str):
    """One hostile (key, payload): made-up robots, negative and future plan_seqs, forged final
    statuses, assignments on a graph nobody served, edges claimed done by strangers."""
    real = rng.choice(["r1", "r2", "r3"])
    fake = f"x{rng.randint(1, 500)}"
    seq = rng.choice([-3, -1, 0, 10**6])
    forged_end = MissionStatus(mission=ks.root.split("/")[1], phase="finished", plan_seq=rng.choice([0, 1]), required=1,
                               inspected=1, coverage=1.0, robots=[], dropped={}, uninspected_objects=[], ignored=[], elapsed=1.0, graph_digest=rng.choice([digest, "f" * 16]))
    choices = [
        (ks.heartbeat(fake), encode(Heartbeat(robot=fake, seq=1, state="home", plan_seq=seq))),
        (ks.pose(fake), encode(Pose(robot=fake, x=rng.uniform(-1e3, 1e3), y=0.0, heading=0, plan_seq=seq, state="driving", remaining=0))),
        (ks.pose(real), encode(Pose(robot=real, x=1e308, y=-1e308, heading=0, plan_seq=seq, state="driving", remaining=0))),
        (ks.progress(real), encode(Progress(robot=real, plan_seq=seq, tour_index=0, edge=0, fraction=1, x=0, y=0, event="finish",
                                            edges_done=list(range(200))))),
        (ks.progress(fake), encode(Progress(robot=fake, plan_seq=1, tour_index=0, edge=0, fraction=1, x=0, y=0, event="finish",
                                            edges_done=list(range(200))))),
        (ks.assign(real), encode(Assignment(plan_seq=seq, robot=real, edges=[], start_vertex=0, end_vertex=0, graph_digest="x", active=False))),
        (ks.status, encode(forged_end)),
        (ks.heartbeat(real), rng.randbytes(rng.randint(0, 40))),
    ]
    return rng.choice(choices)


def test_fuzzing_an_old_log_replayed_and_a_duplicate_id_change_nothing(tmp_path):
    old = tmp_path / "old-fixture.mcap"
    record_fixture(old)  # a finished run: r1/r2 progress, a final "finished" status
    rec_path = tmp_path / "live.mcap"
    run = MissionRun(tmp_path, time_scale=7.0, unique_name=True, supervisor_args=("--plan-on-join",))
    with contextlib.ExitStack() as stack:
        stack.callback(run.__exit__, None, None, None)
        run.start_supervisor()
        run.obs = Observer(run.endpoint, run.mission.name)
        ks = bus.KeySpace(run.mission.name)
        aimed = tmp_path / "old-aimed.mcap"
        _retarget(old, aimed, bus.KeySpace("fixture").root + "/", ks.root + "/")
        # the recorder before the plan (as `start` does): the log holds every order the mission issued
        stack.enter_context(running_recorder(rec_path, run.endpoint, mission=str(run.mission_path)))
        for i in range(run.robots):
            run.start_agent(f"r{i + 1}")
        digest = run.obs.wait_for(lambda: run.obs.assignments and run.obs.assignments[0].graph_digest, 60, "an assignment")
        session = zenoh.open(bus.client_config([run.endpoint]))
        stop = threading.Event()
        sent = {"n": 0, "t": 0.0}

        def fuzz() -> None:
            rng = random.Random(12)
            t0 = time.monotonic()
            nxt = t0
            while not stop.is_set() and time.monotonic() - t0 < FUZZ_SECONDS:
                key, payload = _hostile(ks, rng, digest)
                session.put(key, payload)
                sent["n"] += 1
                nxt += 1.0 / FUZZ_RATE
                delay = nxt - time.monotonic()
                if delay > 0:
                    stop.wait(delay)
            sent["t"] = time.monotonic() - t0

        th = threading.Thread(target=fuzz, daemon=True)
        try:
            th.start()
            obs = run.obs
            # (progress is forged by the fuzzer: wait on the supervisor's events, which it is not)
            obs.wait_for(lambda: all(obs.event("joined", r) for r in ("r1", "r2", "r3")), 60, "the robots joined")
            # a second r2: refused (its id is live), it never becomes a member
            dup = subprocess.run(cli("agent", "r2", "--connect", run.endpoint, "--mission", run.mission.name),
                                 capture_output=True, text=True, timeout=60, cwd=ROOT)
            assert dup.returncode == 2 and "already live" in dup.stderr, dup.stderr
            # the old run's traffic replayed at the live mission's keys, by default: under replay/
            rep = subprocess.run(cli("log", "replay", str(aimed), "--connect", run.endpoint, "--speed", "20", "--wait", "0"),
                                 capture_output=True, text=True, timeout=60, cwd=ROOT)
            assert rep.returncode == 0 and "under replay/" in rep.stdout, rep.stdout + rep.stderr
            # (the status key is forged by the fuzzer too: judge by the supervisor's events and exit)
            obs.wait_for(lambda: obs.event("finished") or obs.event("failed"), 240, "the end of the mission")
            th.join(FUZZ_SECONDS + 10)
        finally:
            stop.set()
            th.join(10)
            session.close()
        assert run.supervisor.wait(30) == 0, run.logs()  # 0: phase finished
        assert run.obs.event("finished") and not run.obs.event("failed")
        assert sent["t"] >= FUZZ_SECONDS - 1 and sent["n"] >= 0.8 * FUZZ_RATE * FUZZ_SECONDS, sent  # the mission outlasted the fuzzing
        assert not [e for e in run.obs.events if e.kind == "lost"], run.logs()
        assert {a.robot for a in run.obs.assignments if a.graph_digest == digest and a.plan_seq >= 1} == {"r1", "r2", "r3"}
        assert not [e for e in run.obs.events if e.kind == "duplicate"]  # the second r2 never got as far as heartbeating
        # every agent ended on the supervisor's final status, not on a forged one
        for name, p in run.agents.items():
            assert p.wait(30) == 0, (name, run.logs())
    log = read_log(str(rec_path))
    info = log_info(log)
    assert info.robots == ["r1", "r2", "r3"] and min(info.plan_seqs) >= 1, (info.robots, info.plan_seqs)
    paths = driven_paths(log)
    pieces = [piece for p in paths for piece in p.pieces()]
    rep = coverage(run.mission.objects, run.mission.sensor, pieces)
    assert rep.overall_pct >= 99.9
    assert info.coverage_recomputed is not None and info.coverage_recomputed >= 0.999  # a fraction
