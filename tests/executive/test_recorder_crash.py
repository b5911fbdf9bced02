"""Crash safety of a real recorder process (`bcov-mission record`): SIGKILL loses at most
about the last second (every complete chunk is recovered); SIGINT/SIGTERM finish the file."""

from __future__ import annotations

import contextlib
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh

from executive import bus
from executive import messages as m
from executive.log_tools import LogFileError, read_log
from tests.common import ROOT
from tests.executive.recorder_support import router, validate_strict, wait_until

_CLI = [sys.executable, "-c", "import sys; from executive.cli import main; sys.argv[0] = 'bcov-mission'; main()"]


def cli(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([*_CLI, *args], capture_output=True, text=True, timeout=timeout, cwd=ROOT)


class RecorderProcess:
    """`bcov-mission record` as a child process; waits for its ready line on stderr."""

    def __init__(self, endpoint: str, output: Path, *extra: str) -> None:
        self.proc = subprocess.Popen([*_CLI, "record", "--connect", endpoint, "-o", str(output), *extra],
                                     stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, cwd=ROOT)
        self.lines: queue.Queue[str] = queue.Queue()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            self.lines.put(line)

    def wait_ready(self, timeout: float = 60.0) -> None:
        deadline = time.monotonic() + timeout
        while True:
            try:
                line = self.lines.get(timeout=max(0.01, deadline - time.monotonic()))
            except queue.Empty:
                raise AssertionError("recorder did not report ready") from None
            if "recorder: ready" in line:
                return

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(timeout=30)
        self._reader.join(timeout=10)
        if self.proc.stderr is not None:
            self.proc.stderr.close()


def _pose(i: int) -> m.Pose:
    return m.Pose(robot="r1", x=float(i), y=0.5 * i, heading=0.0, plan_seq=1, state="driving", remaining=1.0)


def _bcov_poses(path: Path, allow_incomplete: bool = True) -> list[bytes]:
    try:
        log = read_log(str(path), allow_incomplete=allow_incomplete)
    except LogFileError:
        return []
    return [lm.data for lm in log.messages if lm.topic == "bcov/crash/robot/r1/pose"]


def _stream(session: zenoh.Session, seconds: float, rate: float) -> list[tuple[float, bytes]]:
    """Publish poses at ``rate`` Hz for ``seconds``; returns (send time, bytes) of each."""
    pub = bus.reliable_publisher(session, "bcov/crash/robot/r1/pose")
    wait_until(lambda: pub.matching_status.matching, what="recorder subscription")
    sent = []
    t0 = time.monotonic()
    i = 0
    while time.monotonic() - t0 < seconds:
        data = m.encode(_pose(i))
        pub.put(data)
        sent.append((time.monotonic(), data))
        i += 1
        time.sleep(1.0 / rate)  # pacing of the traffic generator, not a wait for a result
    pub.undeclare()
    return sent


@contextlib.contextmanager
def recording(output: Path) -> Iterator[tuple[RecorderProcess, zenoh.Session]]:
    """A router, a ready `bcov-mission record` process writing ``output``, and a client session."""
    with router() as ep:
        rec = RecorderProcess(ep, output)
        try:
            rec.wait_ready()
            session = zenoh.open(bus.client_config([ep]))
            try:
                yield rec, session
            finally:
                session.close()
        finally:
            rec.stop()


def test_sigkill_loses_at_most_the_last_second(tmp_path):
    out = tmp_path / "crash.mcap"
    with recording(out) as (rec, session):
        sent = _stream(session, seconds=3.0, rate=200.0)
        killed_at = time.monotonic()
        os.kill(rec.proc.pid, signal.SIGKILL)
        rec.proc.wait(timeout=30)
    assert rec.proc.returncode == -signal.SIGKILL
    # the unfinished file is refused with a pointer to recover, exit 2
    res = cli("log", "info", str(out))
    assert res.returncode == 2 and "log recover" in res.stderr
    fixed = tmp_path / "fixed.mcap"
    res = cli("log", "recover", str(out), "-o", str(fixed))
    assert res.returncode == 0, res.stderr
    got = _bcov_poses(fixed, allow_incomplete=False)
    sent_bytes = [d for _t, d in sent]
    assert got == sent_bytes[: len(got)]  # a prefix, verbatim, in order
    older = sum(1 for t, _d in sent if t < killed_at - 1.0)
    assert len(got) >= older, f"recovered {len(got)} of {len(sent)}; {older} were sent more than 1 s before the kill"
    # reading the crashed file directly gives the same complete chunks
    assert _bcov_poses(out) == got
    res = validate_strict(fixed)
    assert res.returncode == 0, res.stdout[-2000:]


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_signal_finishes_the_file_with_summary_and_index(tmp_path, sig):
    out = tmp_path / "clean.mcap"
    with recording(out) as (rec, session):
        sent = _stream(session, seconds=0.5, rate=200.0)
        # everything sent is on disk once the periodic flush has run
        wait_until(lambda: len(_bcov_poses(out)) == len(sent), what="samples flushed to disk")
        os.kill(rec.proc.pid, sig)
        assert rec.proc.wait(timeout=30) == 0
    log = read_log(str(out))  # complete: raises if there is no footer
    assert log.complete
    assert [lm.data for lm in log.messages if lm.topic == "bcov/crash/robot/r1/pose"] == [d for _t, d in sent]
    assert "recorder_summary" in log.metadata
    res = validate_strict(out)
    assert res.returncode == 0, res.stdout[-2000:]
    assert "index: yes" in res.stdout
