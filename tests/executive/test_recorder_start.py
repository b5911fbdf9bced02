"""Done-when 1 of the recorder issue: `bcov-mission start --log` with one agent killed
mid-mission leaves a log that passes validate_mcap --strict, holds the site and a plan
updated after the revision, and whose `log paths` inspect 100% of the boundary."""

from __future__ import annotations

import json
import os
import queue
import re
import signal
import subprocess
import sys
import threading
import time

import pytest

from executive import bus
from executive.log_tools import LogFileError, read_log
from planner.coverage import coverage
from planner.mission import load
from tests.common import ROOT, wait_until
from tests.executive.recorder_support import validate_strict

MISSION = ROOT / "missions" / "sparse.toml"


def _progress_finishes(path, robot: str) -> int:
    try:
        log = read_log(str(path), allow_incomplete=True)
    except LogFileError:
        return 0
    key = f"bcov/sparse/robot/{robot}/progress"
    return sum(1 for lm in log.messages if lm.topic == key and b'"finish"' in lm.data)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


@pytest.mark.timeout(240)
def test_start_with_an_agent_killed_leaves_a_complete_valid_log(tmp_path):
    out = tmp_path / "mission.mcap"
    ep = f"tcp/127.0.0.1:{bus.free_port()}"
    proc = subprocess.Popen([sys.executable, "-m", "executive", "start", str(MISSION), "--robots", "3",
                             "--time-scale", "50", "--listen", ep, "--log", str(out), "--plain"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT)
    lines: queue.Queue[str] = queue.Queue()
    seen: list[str] = []

    def read() -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            lines.put(line)

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    pids: list[int] = []
    try:
        deadline = time.monotonic() + 90
        while not pids:
            line = lines.get(timeout=max(0.01, deadline - time.monotonic()))
            seen.append(line)
            mt = re.search(r"\(pids ([\d, ]+);", line)
            if mt:
                pids = [int(p) for p in mt.group(1).split(",")]
        r2 = pids[2]  # supervisor, r1, r2, r3
        # kill r2 once the log shows it has inspected a couple of edges
        def r2_finished_two() -> bool:  # the growing log file
            assert proc.poll() is None, "".join(seen)
            return _progress_finishes(out, "r2") >= 2

        wait_until(r2_finished_two, 90, "r2 to finish two edges", every=0.1)
        os.kill(r2, signal.SIGKILL)
        rc = proc.wait(timeout=180)
        reader.join(timeout=10)
        while not lines.empty():
            seen.append(lines.get())
        assert rc == 0, "".join(seen)
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        for pid in pids:
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)
        if proc.stdout is not None:
            proc.stdout.close()

    log = read_log(str(out))
    assert log.channels["/scene/site"] == "foxglove.SceneUpdate"
    assert log.channels["/scene/plan"] == "foxglove.SceneUpdate"
    assert log.channels["/scene/robots"] == "foxglove.SceneUpdate"
    mission = load(MISSION)
    assert log.metadata["mission"]["name"] == mission.name  # start passes --mission to the recorder
    site = [json.loads(lm.data) for lm in log.messages if lm.topic == "/scene/site"][-1]
    ids = {e["id"] for e in site["entities"]}
    assert {f"object/{o.id}" for o in mission.objects} | {"edges/required", "depot"} <= ids
    lost_at = min(lm.log_time for lm in log.messages
                  if lm.topic == "bcov/sparse/supervisor/events" and json.loads(lm.data)["kind"] == "lost"
                  and json.loads(lm.data)["robot"] == "r2")
    revised = []
    for lm in log.messages:
        if lm.topic == "/scene/plan" and lm.log_time > lost_at:
            for e in json.loads(lm.data)["entities"]:
                meta = {kv["key"]: kv["value"] for kv in e["metadata"]}
                if int(meta["plan_seq"]) >= 2:
                    revised.append(meta["robot"])
    assert revised and "r2" not in revised, "no revised tour drawn after r2 was lost"

    from typer.testing import CliRunner

    from executive.cli import app

    res = CliRunner().invoke(app, ["log", "paths", str(out), "--json"])
    assert res.exit_code == 0, res.output
    tours = json.loads(res.output)["tours"]
    by_robot = {t["robot"]: t for t in tours}
    assert by_robot["r2"]["partial"] is True and by_robot["r1"]["partial"] is False
    rep = coverage(mission.objects, mission.sensor, [[tuple(p) for p in t["waypoints"]] for t in tours])
    assert rep.overall_pct == pytest.approx(100.0), rep.per_object

    # the figure for people without Foxglove shows the site, not only the paths
    from executive.log_plot import log_figure

    fig = log_figure(log)
    ax = fig.axes[0]
    drawn = {p.get_gid() for p in ax.patches} | {ln.get_gid() for ln in ax.lines}
    assert {f"object/{o.id}" for o in mission.objects} <= drawn
    assert {"path/r1", "path/r2", "path/r3", "lost/r2", "revision/2"} <= drawn
    out_png = tmp_path / "mission.png"
    res = CliRunner().invoke(app, ["log", "plot", str(out), "-o", str(out_png)])
    assert res.exit_code == 0 and out_png.read_bytes()[:4] == b"\x89PNG", res.output
    res = validate_strict(out)  # last: skips when ../shared is absent
    assert res.returncode == 0, res.stdout[-3000:]
