"""Issue 12 Done-when 1-4, 6: hot-standby failover, epochs, router loss, resume (real processes)."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest

from executive import bus
from tests.common import wait_until
from tests.executive.procs import MISSIONS, CleanSetUp, Observer, cli, kill_all, popen

pytestmark = pytest.mark.skipif(not hasattr(signal, "SIGSTOP"), reason="POSIX signals")


class FailoverRun(CleanSetUp):
    """Two routers in a mesh, an active and a standby supervisor (one per router), agents knowing both."""

    def __init__(self, tmp: Path, mission: str = "sparse", robots: int = 3, time_scale: float = 50.0, takeover: float = 1.0) -> None:
        from planner.mission import load

        self.tmp = Path(tmp)
        self.mission_path = MISSIONS / f"{mission}.toml"
        self.mission = load(self.mission_path)
        self.eps = [f"tcp/127.0.0.1:{bus.free_port()}" for _ in range(2)]
        self.robots, self.time_scale, self.takeover = robots, time_scale, takeover
        self.procs: list = []
        self.routers: list = []
        self.sups: list = []
        self.agents: dict = {}
        self.obs: Observer | None = None

    def _spawn(self, name: str, *args: str):
        p = popen(cli(*args), self.tmp / f"{name}.log")
        self.procs.append(p)
        return p

    def connect(self, first: int) -> list[str]:
        order = [self.eps[first], self.eps[1 - first]]
        return [a for ep in order for a in ("--connect", ep)]

    def start_supervisor(self, i: int, *extra: str):
        p = self._spawn(f"supervisor{len(self.sups)}", "supervisor", str(self.mission_path), *self.connect(i), "--robots", str(self.robots),
                        "--takeover-timeout", str(self.takeover), *extra)
        self.sups.append(p)
        return p

    def start_agent(self, name: str, first: int):
        self.agents[name] = self._spawn(name, "agent", name, *self.connect(first), "--mission", self.mission.name,
                                        "--time-scale", str(self.time_scale))
        return self.agents[name]

    def _start(self) -> None:
        for i in range(2):
            self.routers.append(self._spawn(f"router{i}", "router", "--listen", self.eps[i], "--connect", self.eps[1 - i]))
        self.obs = Observer(self.eps[1], self.mission.name)
        self.start_supervisor(0)
        self.obs.wait_for(lambda: self.obs.event("planned"), 60, "the initial plan")
        self.start_supervisor(1, "--standby")
        self.wait_log("supervisor1", "standby (pid", 30)
        for i in range(self.robots):
            self.start_agent(f"r{i + 1}", i % 2)

    def __exit__(self, *exc) -> None:
        if self.obs is not None:
            self.obs.close()
        kill_all(self.procs)

    def wait_log(self, name: str, text: str, timeout: float) -> None:
        wait_until(lambda: text in (self.tmp / f"{name}.log").read_text(), timeout,
                   lambda: f"{text!r} in {name}.log:\n{self.logs()}", every=0.05)

    def wait_end(self, timeout: float = 90.0):
        self.obs.wait_for(lambda: self.obs.phase("finished", "aborted", "failed"), timeout, "the end of the mission")
        return self.obs.status

    def coverage_pct(self) -> float:
        from planner.coverage import coverage

        paths = self.obs.driven_paths(self.obs.graph(self.mission))
        return coverage(self.mission.objects, self.mission.sensor, paths).overall_pct

    def logs(self) -> str:
        return "\n".join(f"--- {p.name}\n{p.read_text()[-2500:]}" for p in sorted(self.tmp.glob("*.log")))


def _status_supervisor(run) -> dict:
    """``status --json``'s supervisor block, through the second router (operator commands reach the active one)."""
    import json
    import subprocess

    from tests.executive.procs import ROOT

    res = subprocess.run(cli("status", "--json", "--connect", run.eps[1], "--mission", run.mission.name),
                         capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert res.returncode == 0, res.stdout + res.stderr
    return json.loads(res.stdout)["supervisor"]


def _finishes(obs, robot: str | None = None) -> int:
    return sum(1 for p in obs.progress if p.event == "finish" and (robot is None or p.robot == robot))


def _no_double_booking(obs) -> None:
    """No two robots hold the same edge under the same (epoch, plan_seq)."""
    held: dict[tuple[int, int, int], str] = {}
    for a in obs.assignments:
        if a.active:
            for e in a.edges:
                other = held.setdefault((a.epoch, a.plan_seq, e), a.robot)
                assert other == a.robot, f"edge {e} held by {other} and {a.robot} under epoch {a.epoch}, plan_seq {a.plan_seq}"


def test_standby_takes_over_a_killed_supervisor(tmp_path):
    with FailoverRun(tmp_path) as run:
        obs = run.obs
        obs.wait_for(lambda: _finishes(obs) >= 6, 60, "robots driving")
        assert _status_supervisor(run) == {"pid": run.sups[0].pid, "epoch": 0, "role": "active", "standby_pid": run.sups[1].pid}
        # one standby: a second would share its token, and the active's quorum watch could not tell
        # one's drop while the other's stays, so it is refused, naming the one that follows
        second = run.start_supervisor(0, "--standby")
        assert second.wait(timeout=60) == 2, run.logs()
        said = (run.tmp / "supervisor2.log").read_text()
        assert f"error: supervisor --standby: mission sparse already has a standby (pid {run.sups[1].pid})" in said, said
        n_tours = len(obs.tours)
        killed = time.time()
        run.sups[0].send_signal(signal.SIGKILL)
        take = obs.wait_for(lambda: obs.event("takeover"), 10, "the takeover")
        print(f"takeover {take.stamp - killed:.3f} s after the SIGKILL")
        assert take.stamp - killed < 1.0, take  # the standby's own clock: it took over within 1 s
        assert "epoch 1" in take.detail and "liveliness" in take.detail
        assert _status_supervisor(run) == {"pid": run.sups[1].pid, "epoch": 1, "role": "active", "standby_pid": None}
        st = run.wait_end(90)
        assert st.phase == "finished" and st.coverage == 1.0, run.logs()
        assert st.epoch == 1
        _no_double_booking(obs)
        assert run.coverage_pct() >= 99.9
        # the new epoch confirmed the held plan: no agent routed again for it
        assert not [t for t in obs.tours[n_tours:] if t.plan_seq <= take.plan_seq], obs.tours[n_tours:]


def test_agent_killed_in_the_same_second_as_the_supervisor_is_detected_and_replanned(tmp_path):
    with FailoverRun(tmp_path) as run:
        obs = run.obs
        obs.wait_for(lambda: _finishes(obs, "r2") >= 2, 60, "r2 driving")
        run.sups[0].send_signal(signal.SIGKILL)
        run.agents["r2"].send_signal(signal.SIGKILL)
        obs.wait_for(lambda: obs.event("takeover"), 10, "the takeover")
        lost = obs.wait_for(lambda: obs.event("lost", "r2"), 10, "r2 lost")
        assert lost.plan_seq >= 1
        re = obs.wait_for(lambda: [e for e in obs.events if e.kind == "replanned" and e.plan_seq > lost.plan_seq], 15, "a revision without r2")
        assert "r2" not in re[0].robots
        st = run.wait_end(90)
        assert st.phase == "finished" and st.coverage == 1.0, run.logs()
        _no_double_booking(obs)
        assert run.coverage_pct() >= 99.9


def test_split_brain_the_frozen_supervisor_steps_down(tmp_path):
    with FailoverRun(tmp_path) as run:
        obs = run.obs
        obs.wait_for(lambda: _finishes(obs) >= 4, 60, "robots driving")
        old = run.sups[0]
        os.kill(old.pid, signal.SIGSTOP)
        try:
            take = obs.wait_for(lambda: obs.event("takeover"), 10, "the takeover of the frozen supervisor")
            assert "nothing heard" in take.detail
            taken_at = time.time()
        finally:
            os.kill(old.pid, signal.SIGCONT)
        run.wait_log("supervisor0", "stepped down from epoch 0", 10)
        run.wait_log("supervisor0", "standby again", 10)  # deposed: it follows the new active one, publishing nothing
        st = run.wait_end(90)
        assert st.phase == "finished" and st.coverage == 1.0 and st.epoch == 1, run.logs()
        late = [a for a in obs.assignments if a.epoch < 1 and a.stamp > taken_at]
        assert not late, late  # the old epoch never publishes an order after the takeover
        # every tour driven after the takeover answers an order of the new epoch
        new = {(a.robot, a.plan_seq) for a in obs.assignments if a.epoch >= 1}
        assert all((t.robot, t.plan_seq) in new for t in obs.tours if t.stamp > taken_at)
        _no_double_booking(obs)
        assert old.wait(30) == 0  # the standby it became saw the mission end
        assert run.coverage_pct() >= 99.9


def test_router_loss_agents_reconnect_through_the_other_router(tmp_path):
    with FailoverRun(tmp_path) as run:
        obs = run.obs  # on router 1
        obs.wait_for(lambda: _finishes(obs) >= 4, 60, "robots driving")
        run.routers[0].send_signal(signal.SIGKILL)  # r1 and r3 (and the active supervisor) were attached to it
        killed = time.time()
        for name in ("r1", "r3"):
            back = obs.wait_for(lambda: name in obs.poses and obs.poses[name].stamp > killed + 0.05 and obs.poses[name], 5, f"{name} back")
            assert back.stamp - killed < 2.0
        st = run.wait_end(90)
        assert st.phase == "finished" and st.coverage == 1.0, run.logs()
        _no_double_booking(obs)
        assert run.coverage_pct() >= 99.9


@pytest.mark.parametrize("delay", [0.3, 3.0, 15.0])
def test_resume_at_any_delay(tmp_path, delay):
    from tests.executive.procs import MissionRun

    with MissionRun(tmp_path, time_scale=20.0 if delay > 5 else 50.0) as run:
        obs = run.obs
        obs.wait_for(lambda: _finishes(obs) >= 4, 60, "robots driving")
        run.supervisor.send_signal(signal.SIGKILL)
        run.supervisor.wait(10)
        time.sleep(delay)  # the outage itself is the scenario
        run.start_supervisor("--resume")
        resumed = obs.wait_for(lambda: obs.event("resumed"), 40, "the resumed supervisor")
        assert set(resumed.robots) == {"r1", "r2", "r3"}, run.logs()
        st = run.wait_end(120)
        assert st.phase == "finished" and st.coverage == 1.0, run.logs()
        assert st.epoch == 1  # a resumed supervisor is a new term
        if delay < 1.0:  # longer outages: the observer (a client of the killed router) missed the progress of the gap
            assert run.coverage_pct() >= 99.9


def test_start_standby_survives_the_supervisor_and_the_log_has_no_hole(tmp_path):
    import re
    import subprocess

    from executive import messages as m
    from executive.log_tools import _coverage_fraction, check_log, driven_paths, read_log, typed_messages
    from planner.mission import load
    from tests.executive.procs import ROOT

    mission = load(MISSIONS / "sparse.toml")
    eps = [f"tcp/127.0.0.1:{bus.free_port()}" for _ in range(2)]
    log = tmp_path / "run.mcap"
    proc = subprocess.Popen(cli("start", str(MISSIONS / "sparse.toml"), "--standby", "--listen", eps[0], "--standby-listen", eps[1],
                                "--plain", "--time-scale", "40", "--log", str(log), "--takeover-timeout", "1.0"),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT, start_new_session=True)
    obs = None
    try:
        first = proc.stdout.readline()
        pids = [int(x) for x in re.search(r"pids ([\d, ]+);", first).group(1).split(", ")]
        assert "standby supervisor (pid" in first, first
        obs = Observer(eps[1], mission.name)
        obs.wait_for(lambda: _finishes(obs) >= 6, 60, "robots driving")
        killed = time.time()
        os.kill(pids[0], signal.SIGKILL)  # the active supervisor
        take = obs.wait_for(lambda: obs.event("takeover"), 10, "the takeover")
        print(f"takeover {take.stamp - killed:.3f} s after the SIGKILL (start --standby)")
        assert take.stamp - killed < 1.0
        out, _ = proc.communicate(timeout=120)
        assert proc.returncode == 0, first + out
        assert "coverage 100.0%" in out and "takeover" in out
    finally:
        if obs is not None:
            obs.close()
        kill_all([proc], interrupt=30)  # start stops every child it spawned on SIGINT
    rec = read_log(str(log))
    # no hole: every robot's heartbeats are recorded through the failover (10 Hz; no gap over 0.5 s)
    beats: dict[str, list[int]] = {}
    for lm, hb in typed_messages(rec, m.Heartbeat):
        beats.setdefault(hb.robot, []).append(lm.log_time)
    assert set(beats) == {"r1", "r2", "r3"}
    for robot, ts in beats.items():
        ts.sort()
        gap = max(b - a for a, b in zip(ts, ts[1:])) / 1e9
        assert gap < 0.5, (robot, gap)
    epochs = {cr.epoch for _, cr in typed_messages(rec, m.CoreRecord)}
    assert epochs == {0, 1}
    held: dict[tuple[int, int, int], str] = {}
    for _, a in typed_messages(rec, m.Assignment):
        for e in a.edges if a.active else ():
            assert held.setdefault((a.epoch, a.plan_seq, e), a.robot) == a.robot, (a.epoch, a.plan_seq, e)
    assert _coverage_fraction(rec, mission, driven_paths(rec)) >= 0.999
    chk = check_log(rec)  # the event stream continues across the failover: one replay re-derives every order
    assert chk.difference == "" and chk.assignments > 0, chk
