"""A stopping process that does not stop says where it waits (executive.signals.stall_report)."""

from __future__ import annotations

import subprocess
import sys
import textwrap

from tests.executive.procs import ROOT

_STALLS = textwrap.dedent("""
    import threading
    from executive.signals import stall_report

    def waiting_for_zenoh(done):
        done.wait({wait})

    with stall_report("demo: shutdown", seconds=0.2):
        waiting_for_zenoh(threading.Event())
    print("left", flush=True)
""")


def _run(wait: float) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", _STALLS.format(wait=wait)], cwd=ROOT, capture_output=True,
                          text=True, timeout=60)


def test_a_shutdown_past_its_limit_dumps_the_waiting_stack_and_its_duration():
    done = _run(wait=1.5)
    assert done.returncode == 0 and done.stdout == "left\n", done.stderr  # a report, not an exit
    assert "waiting_for_zenoh" in done.stderr, done.stderr  # the frame it waits in
    assert "demo: shutdown took" in done.stderr, done.stderr


def test_a_shutdown_within_its_limit_prints_nothing():
    done = _run(wait=0.0)
    assert done.returncode == 0 and done.stdout == "left\n" and done.stderr == "", done.stderr
