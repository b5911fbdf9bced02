"""Fleets (issue 12 pt 6): N agents in one process (agents/fleet.py), real processes on loopback."""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

from agents.fleet import FleetError, PeerIndex, _Peers, member_ids, parse_fail
from executive.cli import app
from executive.messages import Pose
from tests.executive.procs import MissionRun, Observer, cli, popen


def _pose(robot: str, x: float, y: float) -> Pose:
    return Pose(robot=robot, x=x, y=y, heading=0.0, plan_seq=1, state="driving", remaining=10.0)


def test_peer_index_finds_the_peers_within_a_cell_and_follows_moves():
    idx = PeerIndex(5.0)
    idx.put(_pose("a", 0.0, 0.0), 1.0)
    idx.put(_pose("b", 4.9, 0.0), 1.0)
    idx.put(_pose("c", 30.0, 30.0), 1.0)
    assert {rid for rid, _ in idx.near(0.1, 0.1)} == {"a", "b"}
    idx.put(_pose("b", 31.0, 29.0), 2.0)  # b moved next to c: gone from its old cell
    assert {rid for rid, _ in idx.near(0.1, 0.1)} == {"a"}
    assert {rid for rid, _ in idx.near(30.0, 30.0)} == {"b", "c"}
    assert len(idx) == 3


def test_a_member_never_sees_itself_among_its_peers():
    class M:
        robot_id = "a"

        class robot:  # noqa: N801 - the seam's position() is all the view reads
            @staticmethod
            def position():
                return (0.0, 0.0)

    idx = PeerIndex(5.0)
    idx.put(_pose("a", 0.0, 0.0), 1.0)
    idx.put(_pose("b", 1.0, 0.0), 1.0)
    assert [rid for rid, _ in _Peers(idx, M).items()] == ["b"]


def test_fail_specs_are_checked_against_the_members():
    ids = member_ids("r", 1, 3)
    assert ids == ["r1", "r2", "r3"]
    assert parse_fail(["r2@1.5"], ids) == [("r2", 1.5)]
    with pytest.raises(FleetError, match="r9 is not a member of this fleet"):
        parse_fail(["r9@1"], ids)
    with pytest.raises(FleetError, match="expected ROBOT@SECONDS"):
        parse_fail(["r2"], ids)
    with pytest.raises(FleetError, match="expected ROBOT@SECONDS"):
        parse_fail(["r2@-1"], ids)


def test_fleet_cli_refuses_a_bad_fail_spec_in_one_line():
    res = CliRunner().invoke(app, ["fleet", "--robots", "3", "--fail", "r7@2"])
    assert res.exit_code == 2
    assert "r7 is not a member of this fleet (r1..r3)" in res.output
    assert "Traceback" not in res.output


class FleetRun(MissionRun):
    """The supervisor and one fleet process of ``robots`` agents (``fleet_args`` added)."""

    def __init__(self, tmp, fleet_args: tuple[str, ...] = (), **kw) -> None:
        super().__init__(tmp, **kw)
        self.fleet_args = fleet_args
        self.fleet = None

    def _start(self) -> None:
        self.start_supervisor()
        self.obs = Observer(self.endpoint, self.mission.name)
        self.obs.wait_for(lambda: self.obs.event("planned"), 60, "the initial plan")
        self.fleet = popen(cli("fleet", "--robots", str(self.robots), "--connect", self.endpoint, "--mission", self.mission.name,
                               "--time-scale", str(self.time_scale), *self.fleet_args), self.tmp / "fleet.log")
        self.procs.append(self.fleet)


def test_a_fleet_loses_one_member_and_the_others_complete_the_mission(tmp_path):
    with FleetRun(tmp_path, robots=8, time_scale=40.0, unique_name=True, fleet_args=("--fail", "r3@0.3")) as run:
        obs = run.obs
        obs.wait_for(lambda: sum(1 for e in obs.events if e.kind == "joined") >= 8, 40, "8 fleet members joined")
        lost = obs.wait_for(lambda: obs.event("lost", "r3"), 40, "r3's loss")
        assert "liveliness" in lost.detail  # detected as a crashed process would be, per robot
        st = run.wait_end(50)
        assert st.phase == "finished", run.logs()
        assert [e.robot for e in obs.events if e.kind == "lost"] == ["r3"], run.logs()  # no healthy member lost
        assert obs.event("replanned") is not None
        assert st.coverage == 1.0
        assert run.coverage_pct() >= 99.9
        assert run.fleet.wait(20) == 0, run.logs()  # the members left on the final status; the process ended
        log = (tmp_path / "fleet.log").read_text()
        assert "r3: simulated crash" in log
        assert "fleet: published heartbeat" in log


def test_start_runs_a_fleet_above_the_threshold_unless_told_or_secure():
    from executive.start import FLEET_THRESHOLD, StartConfig, uses_fleet

    cfg = StartConfig(mission="m.toml")
    assert not uses_fleet(cfg, FLEET_THRESHOLD)
    assert uses_fleet(cfg, FLEET_THRESHOLD + 1)
    assert not uses_fleet(StartConfig(mission="m.toml", secure=True), 100)  # one session cannot be 100 robots' credentials
    assert uses_fleet(StartConfig(mission="m.toml", fleet=True), 2)
    assert not uses_fleet(StartConfig(mission="m.toml", fleet=False), 100)
