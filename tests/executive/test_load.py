"""Issue 12 pt 4 / Done-when 7: loss detection that tolerates load (real processes).

Two busy-loop CPU hogs compete with the mission; the supervisor is frozen for 3 s mid-mission.
Neither may make the supervisor declare a healthy robot lost."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from tests.executive.procs import MissionRun, kill_all

pytestmark = pytest.mark.skipif(not hasattr(signal, "SIGSTOP"), reason="POSIX signals")


def _lost(obs) -> list:
    return [e for e in obs.events if e.kind == "lost"]


def _hogs(n: int) -> list[subprocess.Popen]:
    """``n`` busy-loop processes (each wants a whole core), reaped by PID."""
    return [subprocess.Popen([sys.executable, "-c", "while True: pass"], start_new_session=True) for _ in range(n)]


def test_a_mission_under_two_cpu_hogs_loses_no_healthy_robot(tmp_path):
    hogs = _hogs(2)
    try:
        with MissionRun(tmp_path, time_scale=25.0, unique_name=True) as run:
            st = run.wait_end(150)
            assert st.phase == "finished", run.logs()
            assert not _lost(run.obs), (_lost(run.obs), run.logs())
            assert st.coverage == 1.0
            assert run.coverage_pct() >= 99.9
    finally:
        kill_all(hogs)


def test_a_supervisor_frozen_for_3_s_loses_no_healthy_robot(tmp_path):
    with MissionRun(tmp_path, robots=4, time_scale=20.0, unique_name=True) as run:
        obs = run.obs
        pid = run.supervisor.pid
        for n in (4, 12):  # twice: whether the backlog or the loop wins the race on waking varies
            obs.wait_for(lambda: sum(1 for p in obs.progress if p.event == "finish") >= n, 60, "the robots driving")
            os.kill(pid, signal.SIGSTOP)
            try:
                time.sleep(3.0)  # the length of the freeze is the scenario, not a wait for an event
            finally:
                os.kill(pid, signal.SIGCONT)
            # two freezes, not one of 6 s: the robots finished enough edges during the first, so
            # without this the second began before the supervisor had run again (CI saw one 6 s freeze)
            woke = time.time()
            obs.wait_for(lambda: obs.status is not None and obs.status.stamp > woke, 30, "a status after the freeze")
        st = run.wait_end(120)
        assert st.phase == "finished", run.logs()
        assert not _lost(obs), (_lost(obs), run.logs())
        assert st.coverage == 1.0
        sup_log = next(tmp_path.glob("supervisor*.log")).read_text()
        assert "stalled" in sup_log  # it noticed its own stall (and said so) rather than blame the robots
        assert run.coverage_pct() >= 99.9
