"""Executive figures under load (issue 12): real supervisor and agent processes on loopback.

Prints, for ``field-120`` with ``--robots`` agents (default 20): the time to plan, to have every
agent joined, to finish, the losses declared (a healthy robot declared lost is a false loss; the
target is none) and the coverage the supervisor reports.  Takes about two minutes on 2 cores.

    python benchmarks/executive_load.py [--robots 20] [--time-scale 50]

The fleet figures of issue 12 pt 6 (100-robot revision latency, supervisor CPU, 500-robot
recorder, 50-robot mission) are not measured yet: they need the `fleet` command.
"""

from __future__ import annotations

import argparse
import platform
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tests.executive.procs import MissionRun  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, default=20)
    ap.add_argument("--time-scale", type=float, default=50.0)
    ap.add_argument("--mission", default="field-120")
    a = ap.parse_args()
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory() as tmp, MissionRun(Path(tmp), mission=a.mission, robots=a.robots,
                                                           time_scale=a.time_scale, unique_name=True) as run:
        obs = run.obs
        planned = time.monotonic() - t0
        obs.wait_for(lambda: sum(1 for e in obs.events if e.kind == "joined") >= a.robots, 600, "every agent joined")
        joined = time.monotonic() - t0
        obs.wait_for(lambda: obs.phase("finished", "aborted", "failed"), 900, "the end of the mission")
        ended = time.monotonic() - t0
        lost = [(e.robot, e.detail) for e in obs.events if e.kind == "lost"]
        st = obs.status
    print(f"machine: {platform.node()} {platform.machine()}, {platform.python_implementation()} {platform.python_version()}")
    print(f"{a.mission}, {a.robots} agents, time scale {a.time_scale:g}")
    print(f"  planned after      {planned:7.1f} s")
    print(f"  every agent joined {joined:7.1f} s")
    print(f"  mission {st.phase:<10} {ended:7.1f} s, coverage {st.coverage:.1%}")
    print(f"  robots declared lost: {len(lost)} {lost if lost else '(no false loss)'}")
    return 0 if st.phase == "finished" and not lost else 1


if __name__ == "__main__":
    raise SystemExit(main())
