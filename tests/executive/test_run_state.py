"""The state file of a running ``start`` and the operator defaults that follow it (issue 13, pt 5):
``start --secure`` prints its operator credentials folder and keeps it for the run; ``status``
works against it with ``--credentials DIR`` and with no option at all; the file goes at exit."""

from __future__ import annotations

import os
import re
import signal
import subprocess

import pytest

from executive import run_state
from executive.bus import free_port
from tests.executive.procs import MISSIONS, ROOT, cli, kill_all


@pytest.fixture
def runtime(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path))
    return tmp_path / "bcov-mission"


def test_state_dir_is_private_and_stale_files_are_ignored(runtime):
    dead = subprocess.Popen(["true"])
    dead.wait()
    stale = run_state.write(run_state.RunState("tcp/127.0.0.1:1", dead.pid, "sparse", None, 2.0))
    assert run_state.running() is None and not stale.exists()  # a dead pid: ignored and removed
    mine = run_state.write(run_state.new_state("tcp/0.0.0.0:7999", "Sparse Survey", "/x/creds"))
    assert oct(runtime.stat().st_mode & 0o777) == "0o700" and oct(mine.stat().st_mode & 0o777) == "0o600"
    got = run_state.running()
    assert got == run_state.running("sparse-survey") and got.endpoint == "tcp/127.0.0.1:7999" and got.credentials == "/x/creds"
    assert run_state.running("other") is None
    run_state.remove(mine)
    assert run_state.running() is None


def test_start_secure_prints_its_credentials_and_operators_follow_it(tmp_path, runtime):
    port = free_port()
    ep = f"tcp/127.0.0.1:{port}"
    env = {**os.environ, "XDG_RUNTIME_DIR": str(tmp_path)}
    p = subprocess.Popen(cli("start", str(MISSIONS / "lone.toml"), "--time-scale", "5", "--plain", "--secure", "--listen", ep,
                             "--heartbeat-timeout", "5"),  # a loaded shared machine must not lose the robots
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT, env=env, start_new_session=True)
    lines: list[str] = []
    try:
        while not (m := re.search(r"operator credentials: (\S+)", "".join(lines))) or "started supervisor" not in "".join(lines):
            line = p.stdout.readline()
            assert line, "".join(lines)
            lines.append(line)
        assert "started supervisor" in lines[0]  # plain mode: the pids line stays first
        creds = m.group(1)
        state = run_state.running()
        assert state is not None and state.pid == p.pid and state.endpoint == ep and state.credentials == creds
        explicit = subprocess.run(cli("status", "--credentials", creds, "--connect", ep), capture_output=True, text=True,
                                  cwd=ROOT, env=env, timeout=60)
        assert explicit.returncode == 0 and explicit.stdout.startswith("ok: "), explicit.stdout + explicit.stderr
        # no option at all: the endpoint and the credentials of the running start
        bare = subprocess.run(cli("pause"), capture_output=True, text=True, cwd=ROOT, env=env, timeout=60)
        assert bare.returncode == 0 and bare.stdout.startswith("ok: "), bare.stdout + bare.stderr
        # without credentials the secured router refuses the operator
        refused = subprocess.run(cli("status", "--connect", ep, "--zenoh-config", os.devnull), capture_output=True,
                                 text=True, cwd=ROOT, env=env, timeout=60)
        assert refused.returncode != 0
        p.send_signal(signal.SIGINT)  # Ctrl-C: every child stopped, and the run's files go too
        out, _ = p.communicate(timeout=60)
        assert p.returncode == 130 and "interrupted" in out, "".join(lines) + out
        assert run_state.running() is None and not list(runtime.glob("start-*.json"))  # removed at exit
        assert not os.path.exists(creds)  # the per-run credentials went with the run
    finally:
        kill_all([p], interrupt=30)


def test_a_state_dir_open_to_others_is_neither_read_nor_written(runtime):
    runtime.mkdir(mode=0o700)
    theirs = run_state.write(run_state.new_state("tcp/127.0.0.1:7001", "sparse", "/planted/creds"))
    os.chmod(runtime, 0o777)  # as if someone else had made it for us in a shared /tmp
    assert run_state.running() is None
    assert run_state.write(run_state.new_state("tcp/127.0.0.1:7002", "sparse", None)) is None
    os.chmod(runtime, 0o700)
    assert run_state.running().endpoint == "tcp/127.0.0.1:7001" and theirs.exists()


def test_operator_defaults_follow_the_running_start_only_without_a_config_of_their_own(runtime, tmp_path):
    from pathlib import Path

    from executive.bus import DEFAULT_ENDPOINT
    from executive.cli_run import _follow_start

    assert _follow_start(None, None, None, None) == (DEFAULT_ENDPOINT, None)  # no start running
    ep = "tcp/127.0.0.1:7123"
    run_state.write(run_state.RunState(ep, os.getpid(), "sparse", "/run/creds", 1.0))
    assert _follow_start(None, None, None, None) == (ep, Path("/run/creds"))
    assert _follow_start(ep, "sparse", None, None) == (ep, Path("/run/creds"))
    assert _follow_start(None, "other-mission", None, None) == (DEFAULT_ENDPOINT, None)
    assert _follow_start("tcp/127.0.0.1:9", None, None, None) == ("tcp/127.0.0.1:9", None)  # another router
    mine = tmp_path / "mine"
    # a config of one's own keeps its endpoints (the default endpoint does not override them)
    assert _follow_start(None, None, None, mine) == (DEFAULT_ENDPOINT, mine)
    assert _follow_start(None, None, mine / "op.json5", None) == (DEFAULT_ENDPOINT, None)
