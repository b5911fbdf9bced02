"""The README's "Running securely across machines" section, run as written (issue 13, pt 5).

Its bash blocks run with only the host names and the port made local (``sup.example`` ->
localhost, ``0.0.0.0`` -> 127.0.0.1, 7447 -> a free port) and the simulated robots sped up.
Each machine is its own folder: the supervisor host and every robot get only the folder
the README's copy step made, and run there; the operator runs where ``creds`` is.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from executive import security as sec
from executive.bus import free_port
from tests.common import wait_until
from tests.executive.procs import ROOT, kill_all

SECTION = "## Running securely across machines"


def _section() -> str:
    text = (ROOT / "README.md").read_text()
    start = text.index(SECTION)
    end = text.find("\n## ", start + len(SECTION))
    return text[start:end if end > 0 else None]


def _bash_blocks(section: str) -> list[str]:
    return [b.replace("\\\n", " ") for b in re.findall(r"```bash\n(.*?)```", section, re.S)]


def _table(section: str) -> dict[str, list[str]]:
    rows = re.findall(r"^\| (supervisor host|robot rN) \| (.*) \|$", section, re.M)
    return {machine: re.findall(r"`([^`]+)`", files) for machine, files in rows}


def test_readme_lists_exactly_the_files_each_machine_needs():
    section = _section()
    table = _table(section)
    assert table["supervisor host"] == sec.machine_files("supervisor", tls=True)
    assert table["robot rN"] == [f.replace("r1", "rN") for f in sec.machine_files("r1", tls=True)]
    copy = _bash_blocks(section)[1]
    # the copy step copies those files and no others (no ca.key, no users.txt to a robot)
    sup_line, robot_line = copy.strip().splitlines()
    assert re.findall(r"creds/\{(.*?)\}", sup_line)[0].split(",") == sec.machine_files("supervisor", tls=True)
    assert re.findall(r"creds/(\S+)", robot_line) == [f.replace("r1", "$r") for f in sec.machine_files("r1", tls=True)]
    assert sec.CA_KEY in section and "stays with the operator" in section
    plain = re.search(r"Without `--tls` the supervisor host needs only (.*?), and robot rN\s+only ((?:`[^`]+`\s*)+)", section, re.S)
    assert re.findall(r"`([^`]+)`", plain.group(1)) == sec.machine_files("supervisor", tls=False)
    assert re.findall(r"`([^`]+)`", plain.group(2)) == [f.replace("r1", "rN") for f in sec.machine_files("r1", tls=False)]


def _local(text: str, port: int) -> str:
    return (text.replace("sup.example", "localhost").replace("0.0.0.0", "127.0.0.1")
            .replace(":7447", f":{port}").replace("--time-scale 1 ", "--time-scale 50 "))


def test_the_secure_section_works_as_written_with_copied_robot_files(tmp_path):
    port = free_port()
    work = tmp_path / "operator"
    work.mkdir()
    (work / "missions").symlink_to(ROOT / "missions")
    shim = tmp_path / "bin" / "bcov-mission"
    shim.parent.mkdir()
    shim.write_text(f'#!/bin/sh\nexec {sys.executable} -m executive "$@"\n')
    shim.chmod(0o755)
    env = {**os.environ, "PATH": f"{shim.parent}:{os.environ['PATH']}", "PYTHONPATH": str(ROOT),
           "XDG_RUNTIME_DIR": str(tmp_path)}  # no running `start` of anyone else is followed

    credentials, copy, run = (_local(b, port) for b in _bash_blocks(_section()))
    assert f"tls/127.0.0.1:{port}" in credentials and "--time-scale 50" in run  # the substitutions took
    outputs = []
    for block in (credentials, copy):
        done = subprocess.run(["bash", "-euc", block], cwd=work, env=env, capture_output=True, text=True, timeout=120)
        assert done.returncode == 0, done.stdout + done.stderr
        outputs.append(done.stdout)
    assert "ca.key stays here with the operator" in outputs[0]
    secrets = sec.secrets_in(work / "creds")

    # each machine holds only its own folder, moved away from `creds`
    robots = sec.robot_ids(3)
    hosts = {"sup": tmp_path / "sup-host", **{r: tmp_path / f"{r}-host" for r in robots}}
    for name, host in hosts.items():
        host.mkdir()
        (work / f"{name}-files").rename(host / f"{name}-files")
        assert sorted(p.name for p in (host / f"{name}-files").iterdir()) == sorted(
            sec.machine_files("supervisor" if name == "sup" else name, tls=True))
    (hosts["sup"] / "missions").symlink_to(ROOT / "missions")

    lines = [ln.split("#", 1)[0].strip() for ln in run.strip().splitlines()]
    by_cmd = {ln.split()[1]: ln for ln in lines}
    assert set(by_cmd) == {"supervisor", "agent", "record", "status"}, lines
    procs: list[subprocess.Popen] = []
    logs: list[Path] = []

    def spawn(line: str, cwd: Path, name: str) -> subprocess.Popen:
        logs.append(tmp_path / f"{name}.log")
        with open(logs[-1], "wb") as out:
            p = subprocess.Popen(["bash", "-c", f"exec {line}"], cwd=cwd, env=env, stdout=out, stderr=subprocess.STDOUT,
                                 stdin=subprocess.DEVNULL, start_new_session=True)
        procs.append(p)
        return p

    def status(*extra: str) -> subprocess.CompletedProcess:
        return subprocess.run(["bash", "-c", " ".join([by_cmd["status"], *extra])], cwd=work, env=env,
                              capture_output=True, text=True, timeout=60)

    try:
        sup = spawn(by_cmd["supervisor"], hosts["sup"], "supervisor")
        tried: list[subprocess.CompletedProcess] = []

        def answers() -> bool:
            assert sup.poll() is None, logs[0].read_text()
            tried.append(status())
            return tried[-1].returncode == 0

        wait_until(answers, 60, lambda: tried[-1].stdout + tried[-1].stderr + logs[0].read_text() if tried else "no status", every=0.3)
        first = tried[-1]
        rec = spawn(by_cmd["record"], work, "recorder")
        def recorder_ready() -> bool:
            assert rec.poll() is None, logs[-1].read_text()
            return "recorder: ready" in logs[-1].read_text()

        wait_until(recorder_ready, 60, lambda: logs[-1].read_text(), every=0.1)
        for r in robots:
            spawn(by_cmd["agent"].replace("r1", r), hosts[r], r)
        seen: list[subprocess.CompletedProcess] = []

        def all_driving() -> bool:  # the README's status line, while the robots (from their copies) drive
            seen.append(now := status())
            assert now.returncode == 0, now.stdout + now.stderr
            return "running" in now.stdout and all(re.search(rf"│ {r} +│ (?!lost)", now.stdout) for r in robots)

        wait_until(all_driving, 60, lambda: seen[-1].stdout if seen else "no status", every=0.3)
        now = seen[-1]
        assert "coverage" in now.stdout and "%" in now.stdout
        assert sup.wait(120) == 0, logs[0].read_text()[-2000:]  # the supervisor ends when the mission is finished
        rec.send_signal(signal.SIGINT)
        try:
            code = rec.wait(60)  # Zenoh may take 10 s to give up closing each of its two sessions
        except subprocess.TimeoutExpired:  # its log has the threads' stacks (executive.signals.stall_report)
            pytest.fail("the recorder did not stop within 60 s of SIGINT:\n" + logs[1].read_text()[-8000:])
        assert code == 0, logs[1].read_text()
    finally:
        kill_all(procs)
    from executive.log_tools import log_info, read_log

    info = log_info(read_log(str(work / "run.mcap")))
    assert info.phase == "finished" and info.coverage_status == pytest.approx(1.0), info
    for r in robots:
        assert info.channels.get(f"bcov/sparse/robot/{r}/progress", 0) > 0  # the recorder heard every robot
    outputs += [first.stdout, now.stdout] + [p.read_text(errors="replace") for p in logs]
    assert not [s[:6] for s in secrets for out in outputs if s in out]
