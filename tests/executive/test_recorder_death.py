"""Issue 12 pt 5 / Done-when 9 (recorder part): `start --log` with its recorder killed mid-run
reports it, restarts it on a new file part, exits non-zero because the log is incomplete, and
`log recover` joins the parts into one file that passes validate_mcap --strict."""

from __future__ import annotations

import os
import queue
import re
import signal
import subprocess
import sys
import threading
import time

from typer.testing import CliRunner

from executive import bus
from executive.cli import app
from executive.log_tools import read_log
from tests.common import ROOT
from tests.executive.recorder_support import validate_strict

MISSION = ROOT / "missions" / "sparse.toml"


def test_a_killed_recorder_is_reported_restarted_and_its_parts_recover_into_one_valid_file(tmp_path):
    out = tmp_path / "mission.mcap"
    ep = f"tcp/127.0.0.1:{bus.free_port()}"
    proc = subprocess.Popen([sys.executable, "-m", "executive", "start", str(MISSION), "--robots", "3",
                             "--time-scale", "20", "--listen", ep, "--log", str(out), "--plain"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT, start_new_session=True)
    lines: queue.Queue[str] = queue.Queue()
    seen: list[str] = []
    threading.Thread(target=lambda: [lines.put(x) for x in proc.stdout], daemon=True).start()

    def until(pattern: str, timeout: float) -> re.Match:
        deadline = time.monotonic() + timeout
        while True:
            line = lines.get(timeout=max(0.01, deadline - time.monotonic()))
            seen.append(line)
            mt = re.search(pattern, line)
            if mt:
                return mt

    try:
        rec_pid = int(until(r"recorder \(pid (\d+)\) ready", 120).group(1))
        os.kill(rec_pid, signal.SIGKILL)
        until(r"recorder \(pid %d\) died" % rec_pid, 30)
        until(r"recorder restarted \(pid \d+\)", 60)
        rc = proc.wait(timeout=180)
        while not lines.empty():
            seen.append(lines.get())
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        proc.stdout.close()
    text = "".join(seen)
    assert rc == 3 and "log incomplete" in text, text
    part2 = tmp_path / "mission.part2.mcap"
    assert part2.exists(), text
    merged = tmp_path / "merged.mcap"
    res = CliRunner().invoke(app, ["log", "recover", str(out), str(part2), "-o", str(merged)])
    assert res.exit_code == 0, res.output
    assert validate_strict(merged).returncode == 0
    first, second, both = read_log(str(out), allow_incomplete=True), read_log(str(part2)), read_log(str(merged))
    assert len(both.messages) == len(first.messages) + len(second.messages)
    assert [lm.log_time for lm in both.messages] == sorted(lm.log_time for lm in both.messages)
    assert any(lm.topic.endswith("/supervisor/events") and b'"finished"' in lm.data for lm in both.messages)
