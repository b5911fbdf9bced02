"""Live equals plan (issue 11, done-when 1) on every shipped mission, for both methods:
``bcov-mission start MISSION --method M --log run.mcap``, with no events, records TourReports
whose lengths are the tours of ``bcov-mission plan MISSION --method M --json`` to 1e-9 relative.

The tour lengths are known once every agent has reported its first tour, so each run is
stopped there (Ctrl-C: ``start`` stops its children, the recorder last, and the log is
complete) rather than driven to the end; ``tests/executive/test_start.py`` drives a whole
mission.  Both methods of a mission run at once on their own routers, and ``plan --json`` runs
in this process while their supervisors plan."""

from __future__ import annotations

import json
import signal
import subprocess

import pytest
from typer.testing import CliRunner

from executive import bus
from executive.cli import app
from tests.common import ROOT, SHIPPED_MISSIONS
from tests.executive.procs import Observer, cli, kill_all, popen

LIVE_MISSIONS = [*SHIPPED_MISSIONS, *sorted((ROOT / "missions").glob("*.geojson"))]
"""Every shipped mission: the TOML missions (not the ``-world`` ground-truth files) and the GeoJSON site."""
METHODS = ("paper", "improved")


def plan_json_tours(path, method: str) -> dict[str, dict]:
    """The tours of ``bcov-mission plan PATH --method METHOD --json``, by robot."""
    res = CliRunner().invoke(app, ["plan", str(path), "--method", method, "--json"], catch_exceptions=False)
    assert res.exit_code == 0, res.output
    return {t["robot"]: t for t in json.loads(res.stdout)["tours"]}


def check_live_equals_plan(log_path, want: dict[str, dict], method: str) -> None:
    """The log of a ``start --log`` run holds, for plan_seq 1, one TourReport per robot of ``want``
    (``plan_json_tours``) with its length and edges, and the core applied each (``Routed``)
    without a ``tour_mismatch`` (sparse k = 3 under --method paper drove 496.9 against a planned
    500.2 when agents always polished)."""
    from executive.log_tools import read_log, typed_messages
    from executive.messages import CoreRecord, MissionEvent, TourReport

    log = read_log(str(log_path))
    reports = {t.robot: t for _, t in typed_messages(log, TourReport) if t.plan_seq == 1}
    assert sorted(reports) == sorted(want), (method, sorted(reports))
    got_len = {r: reports[r].length for r in reports}
    assert got_len == pytest.approx({r: t["length"] for r, t in want.items()}, rel=1e-9), method
    assert {r: reports[r].edges for r in reports} == {r: t["edges"] for r, t in want.items()}, method
    kinds = [type(rec.event).__name__ for _, rec in typed_messages(log, CoreRecord)]
    assert kinds[0] == "Started" and kinds.count("Routed") == len(want), (method, kinds)
    assert not [e for _, e in typed_messages(log, MissionEvent) if e.kind == "tour_mismatch"], method


def _stop(p: subprocess.Popen) -> int:
    """Ctrl-C ``start`` (it stops its children and finishes the log) and wait for it."""
    if p.poll() is None:
        p.send_signal(signal.SIGINT)
    return p.wait(60)


@pytest.mark.parametrize("path", LIVE_MISSIONS, ids=[p.name for p in LIVE_MISSIONS])
def test_start_tours_equal_plan_json_for_both_methods(path, tmp_path):
    from planner.mission import load
    from planner.mission_core import Routed

    mission = load(path)
    k, name = mission.team.robots, mission.name
    procs: dict[str, subprocess.Popen] = {}
    observers: dict[str, Observer] = {}
    try:
        for method in METHODS:
            ep = f"tcp/127.0.0.1:{bus.free_port()}"
            procs[method] = popen(cli("start", str(path), "--method", method, "--log", str(tmp_path / f"{method}.mcap"),
                                      "--listen", ep, "--plain"), tmp_path / f"{method}.out")
            # subscribed once its router is up, before its supervisor plans (start --log plans on join)
            observers[method] = Observer(ep, name, connect_timeout=120)
        plans = {m: plan_json_tours(path, m) for m in METHODS}
        for method, obs in observers.items():
            obs.wait_for(lambda: len({t.robot for t in obs.tours if t.plan_seq == 1}) == k, 180,
                         f"{k} first TourReports under --method {method}")
            # and the supervisor applied them: a loaded one that planned in its loop may still
            # have the reports queued, and a Ctrl-C then would leave them out of the core's log
            obs.wait_for(lambda: len({r.event.robot for r in obs.core if isinstance(r.event, Routed)}) == k, 60,
                         f"the core's {k} Routed events under --method {method}")
        for method, p in procs.items():
            rc = _stop(p)
            assert rc == 130, (tmp_path / f"{method}.out").read_text()  # interrupted right after the reports were applied
            check_live_equals_plan(tmp_path / f"{method}.mcap", plans[method], method)
    finally:
        for obs in observers.values():
            obs.close()
        for p in procs.values():
            try:
                _stop(p)
            except subprocess.TimeoutExpired:
                pass
        kill_all(list(procs.values()))
