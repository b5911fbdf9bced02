"""Issue 12 pt 3 / Done-when 5: partitions, with a TCP proxy of our own on loopback
(``tests/executive/tcp_proxy.py``) cut and healed under real processes.

An agent cut from its router drives on, is declared lost and revised away; healed, it reports what
it inspected meanwhile, which is credited (and revised away from the others), and it rejoins.  A
standby cut from the active supervisor never becomes a second active one."""

from __future__ import annotations

import contextlib
import re
import signal
import time
from pathlib import Path

import pytest

from executive import bus
from executive import messages as m
from executive.log_tools import check_log, driven_paths, read_log, typed_messages
from planner.coverage import coverage
from planner.mission_core import CutReported
from tests.executive.procs import MissionRun, Observer, cli, kill_all, popen
from tests.executive.recorder_support import running_recorder
from tests.executive.tcp_proxy import TcpProxy

pytestmark = pytest.mark.skipif(not hasattr(signal, "SIGSTOP"), reason="POSIX signals")


def _finishes(obs, robot: str) -> int:
    return sum(1 for p in obs.progress if p.event == "finish" and p.robot == robot)


def _count(path: Path, text: str) -> int:
    return path.read_text().count(text) if path.exists() else 0


def _credited_edges(ev) -> set[int]:
    return {int(x) for x in ev.detail.split(": ", 1)[1].split()}


def _no_double_booking(assignments) -> None:
    """No two robots hold the same edge under the same (epoch, plan_seq)."""
    held: dict[tuple[int, int, int], str] = {}
    for a in assignments:
        for e in a.edges if a.active else ():
            other = held.setdefault((a.epoch, a.plan_seq, e), a.robot)
            assert other == a.robot, f"edge {e} held by {other} and {a.robot} under epoch {a.epoch}, plan_seq {a.plan_seq}"


def _recorded_coverage(log, mission) -> float:
    pieces = [piece for p in driven_paths(log) for piece in p.pieces()]
    return coverage(mission.objects, mission.sensor, pieces).overall_pct


def test_an_agent_cut_from_its_router_drives_on_and_is_credited_when_healed(tmp_path):
    rec_path = tmp_path / "run.mcap"
    run = MissionRun(tmp_path, time_scale=25.0, unique_name=True, supervisor_args=("--plan-on-join",))
    with contextlib.ExitStack() as stack:
        stack.callback(run.__exit__, None, None, None)
        run.start_supervisor()
        run.obs = obs = Observer(run.endpoint, run.mission.name)
        # the recorder before the plan (as `start` does): the log holds every core event from Started on
        stack.enter_context(running_recorder(rec_path, run.endpoint, mission=str(run.mission_path)))
        proxy = stack.enter_context(TcpProxy.to(run.endpoint))
        run.endpoint, direct = proxy.endpoint, run.endpoint
        run.start_agent("r1")  # r1's only way to the bus is the proxy
        run.endpoint = direct
        run.start_agent("r2")
        run.start_agent("r3")
        obs.wait_for(lambda: obs.event("planned"), 60, "the initial plan")
        obs.wait_for(lambda: _finishes(obs, "r1") >= 1, 60, "r1 driving")
        n_before = _finishes(obs, "r1")
        proxy.cut()
        lost = obs.wait_for(lambda: obs.event("lost", "r1"), 10, "r1 declared lost")
        obs.wait_for(lambda: [e for e in obs.events if e.kind == "replanned" and e.plan_seq > lost.plan_seq and "r1" not in e.robots],
                     10, "a revision without r1")
        r1_log = tmp_path / "r1.log"
        deadline = time.monotonic() + 30
        while _count(r1_log, "out of contact\n") < 2:  # "finished edge N out of contact"
            assert time.monotonic() < deadline, run.logs()
            assert run.agents["r1"].poll() is None, run.logs()
            time.sleep(0.05)
        assert _finishes(obs, "r1") == n_before  # nothing of r1 reached the bus while cut
        proxy.heal()
        credited = obs.wait_for(lambda: obs.event("credited", "r1"), 15, "r1's edges credited")
        obs.wait_for(lambda: obs.event("rejoined", "r1"), 15, "r1 rejoined")
        st = run.wait_end(90)
        assert st.phase == "finished" and st.coverage == 1.0, run.logs()
        assert run.supervisor.wait(30) == 0, run.logs()
    assert "out of contact" in r1_log.read_text()
    log = read_log(str(rec_path))
    edges = _credited_edges(credited)
    assignments = [a for _, a in typed_messages(log, m.Assignment)]
    # what r1 held when it was cut
    first = min((a for a in assignments if a.robot == "r1" and a.active), key=lambda a: a.plan_seq)
    assert edges <= set(first.edges)
    # the loss revision had given them to the others; once credited nobody is given them again
    given = {e for a in assignments if a.robot != "r1" and a.active and lost.plan_seq < a.plan_seq <= credited.plan_seq for e in a.edges}
    assert edges & given, (edges, given)
    after = [a for a in assignments if a.plan_seq > credited.plan_seq and a.active]
    assert after and not edges & {e for a in after for e in a.edges}, after
    _no_double_booking(assignments)
    # the core record holds r1's report (log check replays it to the same orders)
    reports = [cr.event for _, cr in typed_messages(log, m.CoreRecord) if isinstance(cr.event, CutReported) and cr.event.robot == "r1"]
    assert reports and reports[0].plan_seq == first.plan_seq and edges <= {e for e, _, _ in reports[0].steps}
    chk = check_log(log)
    assert chk.difference == "" and chk.assignments > 0, chk
    # the recorded paths (r1's cut-time driving comes from its report) cover every boundary
    assert _recorded_coverage(log, run.mission) >= 99.9
