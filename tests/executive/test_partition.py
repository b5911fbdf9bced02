"""Issue 12 pt 3 / Done-when 5: partitions, with a TCP proxy of our own on loopback
(``tests/executive/tcp_proxy.py``) cut and healed under real processes.

An agent cut from its router drives on, is declared lost and revised away; healed, it reports what
it inspected meanwhile, which is credited (and revised away from the others), and it rejoins.  A
standby cut from the active supervisor never becomes a second active one."""

from __future__ import annotations

import contextlib
import signal
import time
from pathlib import Path

import pytest

from executive import bus
from executive import messages as m
from executive.log_tools import check_log, driven_paths, read_log, typed_messages
from planner.coverage import coverage
from planner.mission_core import CutReported
from tests.common import wait_until
from tests.executive.procs import CleanSetUp, MissionRun, Observer, cli, kill_all, popen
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
        r1_log = tmp_path / "r1.log"
        seen = _count(r1_log, "out of contact\n")  # (a supervisor stall may have put some there already)
        proxy.cut()
        lost = obs.wait_for(lambda: obs.event("lost", "r1"), 10, "r1 declared lost")
        obs.wait_for(lambda: [e for e in obs.events if e.kind == "replanned" and e.plan_seq > lost.plan_seq and "r1" not in e.robots],
                     10, "a revision without r1")
        def r1_finished_two_while_cut() -> bool:  # "finished edge N out of contact", twice
            assert run.agents["r1"].poll() is None, run.logs()
            return _count(r1_log, "out of contact\n") >= seen + 2

        wait_until(r1_finished_two_while_cut, 30, run.logs, every=0.05)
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
    # the recorded paths cover the boundary: r1's cut-time driving comes from its report, and the edge
    # it was on when the link healed from that edge's finish (log_tools._whole_edge; without it the
    # stretch from the trail's end to the edge's end was in no pose: 99.89 % once, 99.28 % once, when
    # 10 % of west-silo was in that stretch).  Not 100: the trail is sampled positions
    assert _recorded_coverage(log, run.mission) >= 99.9


class MeshRun(CleanSetUp):
    """Two routers whose only mesh link is ``mesh`` (a proxy: router1 -> router0), the active supervisor
    on router0 (``sup_link``: through a proxy of its own), a standby on router1, agents on one router
    each (``sides``), the recorder and the observer on router0."""

    def __init__(self, tmp: Path, sides: dict[str, int], time_scale: float = 25.0) -> None:
        src = MissionRun(tmp, unique_name=True)  # a mission name of its own (a shared machine)
        self.tmp, self.mission_path, self.mission = Path(tmp), src.mission_path, src.mission
        self.eps = [f"tcp/127.0.0.1:{bus.free_port()}" for _ in range(2)]
        self.sides, self.time_scale = sides, time_scale
        self.procs: list = []
        self.stack = contextlib.ExitStack()

    def spawn(self, name: str, *args: str):
        p = popen(cli(*args), self.tmp / f"{name}.log")
        self.procs.append(p)
        return p

    def _start(self) -> None:
        st = self.stack
        st.callback(kill_all, self.procs)
        self.routers = [self.spawn("router0", "router", "--listen", self.eps[0])]
        self.mesh = st.enter_context(TcpProxy.to(self.eps[0]))
        self.routers.append(self.spawn("router1", "router", "--listen", self.eps[1], "--connect", self.mesh.endpoint))
        self.sup_link = st.enter_context(TcpProxy.to(self.eps[0]))
        self.obs = Observer(self.eps[0], self.mission.name)
        st.callback(self.obs.close)
        self.rec_path = self.tmp / "run.mcap"
        st.enter_context(running_recorder(self.rec_path, self.eps[0], mission=str(self.mission_path)))
        args = ("--robots", str(len(self.sides)), "--takeover-timeout", "1.0")
        self.sups = [self.spawn("supervisor0", "supervisor", str(self.mission_path), "--connect", self.sup_link.endpoint, *args, "--plan-on-join")]
        self.sups.append(self.spawn("supervisor1", "supervisor", str(self.mission_path), "--connect", self.eps[1], *args, "--standby"))
        self.wait_log("supervisor1", "standby (pid", 60)  # it follows the stream from Started (planned on the first join)
        self.agents = {name: self.spawn(name, "agent", name, "--connect", self.eps[side], "--mission", self.mission.name,
                                        "--time-scale", str(self.time_scale)) for name, side in self.sides.items()}
        self.obs.wait_for(lambda: self.obs.event("planned"), 60, "the initial plan")

    def __exit__(self, *exc) -> None:
        self.stack.close()

    def wait_log(self, name: str, text: str, timeout: float, count: int = 1) -> None:
        wait_until(lambda: _count(self.tmp / f"{name}.log", text) >= count, timeout,
                   lambda: f"{text!r} (x{count}) in {name}.log:\n{self.logs()}", every=0.05)

    def supervisors(self) -> dict:
        """``status --json``'s supervisor block, asked through router1."""
        import json
        import subprocess

        from tests.executive.procs import ROOT

        for _ in range(3):  # just after a heal the command route across the mesh may still be coming back
            res = subprocess.run(cli("status", "--json", "--connect", self.eps[1], "--mission", self.mission.name),
                                 capture_output=True, text=True, timeout=60, cwd=ROOT)
            if res.returncode == 0:
                break
        assert res.returncode == 0, res.stdout + res.stderr
        return json.loads(res.stdout)["supervisor"]

    def logs(self) -> str:
        return "\n".join(f"--- {p.name}\n{p.read_text()[-2500:]}" for p in sorted(self.tmp.glob("*.log")))


def _check_recording(run: MeshRun, epochs: set[int]) -> None:
    log = read_log(str(run.rec_path))
    assert {cr.epoch for _, cr in typed_messages(log, m.CoreRecord)} == epochs
    _no_double_booking([a for _, a in typed_messages(log, m.Assignment)])
    chk = check_log(log)
    assert chk.difference == "" and chk.assignments > 0, chk
    assert _recorded_coverage(log, run.mission) >= 99.9


def test_a_standby_cut_from_the_active_never_becomes_a_second_active(tmp_path):
    """The mesh link cut: the standby's side holds one robot of three, so it does not take over; the
    active revises that robot away, which drives on and is credited and rejoins when the link heals."""
    with MeshRun(tmp_path, {"r1": 0, "r2": 0, "r3": 1}) as run:
        obs = run.obs
        obs.wait_for(lambda: _finishes(obs, "r3") >= 1, 60, "r3 driving")
        e0 = obs.wait_for(lambda: obs.status, 10, "a status").epoch  # (the standby was up first: the active took the next epoch)
        seen = _count(run.tmp / "r3.log", "out of contact\n")
        run.mesh.cut()
        obs.wait_for(lambda: obs.event("lost", "r3"), 10, "r3 lost to the active")
        run.wait_log("supervisor1", "not taking over: it reaches 1 of the 3 robots", 10)
        run.wait_log("r3", "out of contact\n", 30, count=seen + 2)
        run.mesh.heal()
        credited = obs.wait_for(lambda: obs.event("credited", "r3"), 20, "r3's edges credited")
        obs.wait_for(lambda: obs.event("rejoined", "r3"), 20, "r3 rejoined")
        assert run.supervisors() == {"pid": run.sups[0].pid, "epoch": e0, "role": "active", "standby_pid": run.sups[1].pid}
        obs.wait_for(lambda: obs.phase("finished", "aborted", "failed"), 90, "the end of the mission")
        assert obs.status.phase == "finished" and obs.status.coverage == 1.0 and obs.status.epoch == e0, run.logs()
        assert not obs.event("takeover"), run.logs()
        assert run.sups[0].wait(30) == 0 and run.sups[1].wait(30) == 0, run.logs()
    assert _credited_edges(credited)
    _check_recording(run, {e0})


def test_an_active_cut_from_its_router_steps_down_on_heal_and_stands_by_again(tmp_path):
    """Split brain across a partition: the active's own link cut, the standby (with every robot)
    takes over; healed, the old one finds the higher epoch, never publishes again, and follows as the
    standby to the end."""
    with MeshRun(tmp_path, {"r1": 0, "r2": 1, "r3": 0}) as run:
        obs = run.obs
        obs.wait_for(lambda: sum(1 for p in obs.progress if p.event == "finish") >= 4, 60, "robots driving")
        e0 = obs.wait_for(lambda: obs.status, 10, "a status").epoch
        run.sup_link.cut()
        take = obs.wait_for(lambda: obs.event("takeover"), 10, "the takeover")
        taken_at = time.time()
        assert f"epoch {e0 + 1} " in take.detail
        run.sup_link.heal()
        run.wait_log("supervisor0", f"stepped down from epoch {e0}", 15)
        run.wait_log("supervisor0", "standby again", 15)
        run.wait_log("supervisor0", "standby (pid", 15)
        assert run.supervisors() == {"pid": run.sups[1].pid, "epoch": e0 + 1, "role": "active", "standby_pid": run.sups[0].pid}
        obs.wait_for(lambda: obs.phase("finished", "aborted", "failed"), 90, "the end of the mission")
        assert obs.status.phase == "finished" and obs.status.coverage == 1.0 and obs.status.epoch == e0 + 1, run.logs()
        late = [a for a in obs.assignments if a.epoch <= e0 and a.stamp > taken_at]
        assert not late, late  # the old epoch never publishes an order after the takeover
        assert run.sups[0].wait(30) == 0 and run.sups[1].wait(30) == 0, run.logs()
    _check_recording(run, {e0, e0 + 1})


def test_an_active_on_the_minority_side_steps_down_and_the_majority_side_takes_over(tmp_path):
    """The mesh link cut with the active supervisor and one robot of three on one side: the active
    loses its standby's token and reaches fewer than half of the robots in the plan, so it steps down
    before it acts on the cut (no loss declared, no order issued), while the standby, with the other
    two robots, takes over: one active supervisor during the partition, not two.  Healed, the old
    one follows the new epoch as its standby, r1's cut-time work is credited, and the mission ends."""
    with MeshRun(tmp_path, {"r1": 0, "r2": 1, "r3": 1}) as run:
        obs = run.obs  # on router0: the minority side
        obs.wait_for(lambda: sum(1 for p in obs.progress if p.event == "finish") >= 4, 60, "robots driving")
        e0 = obs.wait_for(lambda: obs.status, 10, "a status").epoch
        cut_at = time.time()
        run.mesh.cut()
        run.wait_log("supervisor0", f"stepped down from epoch {e0}: the standby is out of reach and this side reaches 1 of the 3 robots", 10)
        run.wait_log("supervisor1", f"takeover: epoch {e0 + 1} after epoch {e0}", 10)
        run.wait_log("r1", "out of contact\n", 30)  # r1 drives on under no supervisor it can reach
        with obs.cond:
            acted = [e for e in obs.events if e.stamp > cut_at and e.kind in ("lost", "replanned")]
            late = [a for a in obs.assignments if a.stamp > cut_at]
        assert not acted and not late, (acted, late)  # the old active never acted on the cut
        run.mesh.heal()
        obs.wait_for(lambda: obs.event("credited", "r1"), 30, "r1's cut-time edges credited")
        run.wait_log("supervisor0", f"standby: epoch {e0 + 1} is active; following its history", 20)
        assert run.supervisors() == {"pid": run.sups[1].pid, "epoch": e0 + 1, "role": "active", "standby_pid": run.sups[0].pid}
        obs.wait_for(lambda: obs.phase("finished", "aborted", "failed"), 90, "the end of the mission")
        assert obs.status.phase == "finished" and obs.status.coverage == 1.0 and obs.status.epoch == e0 + 1, run.logs()
        assert run.sups[0].wait(30) == 0 and run.sups[1].wait(30) == 0, run.logs()
        _no_double_booking(obs.assignments)


def test_a_run_whose_set_up_fails_leaves_no_process_behind(tmp_path, monkeypatch):
    """A set-up that times out (here: the initial plan never comes) must not leak its routers and
    supervisors: ``with`` calls ``__exit__`` only once ``__enter__`` has returned (CleanSetUp)."""
    started: list = []
    real_spawn = MeshRun.spawn

    def spawn(self, name, *args):
        started.append(p := real_spawn(self, name, *args))
        return p

    def never(self, pred, timeout, what="condition"):
        raise AssertionError(f"timed out waiting for {what}")

    monkeypatch.setattr(MeshRun, "spawn", spawn)
    monkeypatch.setattr(Observer, "wait_for", never)
    with pytest.raises(AssertionError, match="the initial plan"):
        with MeshRun(tmp_path, {"r1": 0}):
            pass  # pragma: no cover - the set-up fails
    assert len(started) == 5  # two routers, two supervisors, one agent
    assert all(p.poll() is not None for p in started)  # each killed and reaped, by its PID
