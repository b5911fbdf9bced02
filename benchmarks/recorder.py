"""Recorder load benchmark (issue 6, done-when 2): no message lost at fleet scale.

Publishes N simulated robots (default 50) at 10 Hz heartbeat and 10 Hz pose for
--seconds (default 60) through a loopback Zenoh router, reliable with
congestion control BLOCK, to a real `bcov-mission record` process.  Then it
checks that the count recorded on every channel equals the count sent, and
prints the recorder's CPU (from /proc/<pid>/stat) and memory (VmRSS / VmHWM).

    python benchmarks/recorder.py [--robots 50] [--seconds 60] [--rate 10]
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# benchmarks/executive.py would shadow the executive package: import from the repository root
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != ROOT / "benchmarks"]
sys.path.insert(0, str(ROOT))

import zenoh  # noqa: E402

from executive import bus  # noqa: E402
from executive import messages as m  # noqa: E402
from executive.log_tools import LogFileError, read_log  # noqa: E402

_CLI = [sys.executable, "-c", "import sys; from executive.cli import main; sys.argv[0] = 'bcov-mission'; main()"]


def _cpu_seconds(pid: int) -> float:
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    ticks = os.sysconf("SC_CLK_TCK")
    return (int(fields[11]) + int(fields[12])) / ticks  # utime + stime


def _mem_kb(pid: int) -> dict[str, int]:
    out = {}
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith(("VmRSS:", "VmHWM:")):
                k, v = line.split(":")
                out[k] = int(v.split()[0])
    return out


def _counts(path: Path) -> Counter:
    try:
        log = read_log(str(path), allow_incomplete=True)
    except LogFileError:
        return Counter()
    return Counter(lm.topic for lm in log.messages if lm.topic.startswith("bcov/"))


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; exit 0 when every channel recorded exactly what was sent."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, default=50)
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--rate", type=float, default=10.0, help="heartbeat and pose rate per robot (Hz)")
    ap.add_argument("--sessions", type=int, default=5, help="publishing Zenoh sessions (robots spread over them)")
    ap.add_argument("--output", default=None, help="MCAP file (default: a temporary file)")
    args = ap.parse_args(argv)

    tmp = tempfile.mkdtemp(prefix="bcov-bench-rec-")
    out = Path(args.output or os.path.join(tmp, "bench.mcap"))
    ep = f"tcp/127.0.0.1:{bus.free_port()}"
    ks = bus.KeySpace("bench")
    robots = [f"r{i + 1}" for i in range(args.robots)]
    router = zenoh.open(bus.router_config([ep]))
    rec = subprocess.Popen([*_CLI, "record", "--connect", ep, "-o", str(out)], cwd=ROOT,
                           stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    sessions = []
    try:
        assert rec.stderr is not None
        for line in rec.stderr:
            if "recorder: ready" in line:
                break
        else:
            print("recorder did not start", file=sys.stderr)
            return 2
        sessions = [zenoh.open(bus.client_config([ep])) for _ in range(max(1, args.sessions))]
        pubs = {}
        for i, r in enumerate(robots):
            s = sessions[i % len(sessions)]
            pubs[r] = (bus.reliable_publisher(s, ks.heartbeat(r)), bus.reliable_publisher(s, ks.pose(r)))
        deadline = time.monotonic() + 30
        while not all(h.matching_status.matching and p.matching_status.matching for h, p in pubs.values()):
            if time.monotonic() > deadline:
                print("recorder subscription not seen", file=sys.stderr)
                return 2
            time.sleep(0.05)
        sent: Counter = Counter()
        period = 1.0 / args.rate
        ticks = int(round(args.seconds * args.rate))
        cpu0, wall0 = _cpu_seconds(rec.pid), time.monotonic()
        late = 0
        for k in range(ticks):
            due = wall0 + k * period
            now = time.monotonic()
            if due > now:
                time.sleep(due - now)
            elif now - due > period:
                late += 1
            for j, r in enumerate(robots):
                h, p = pubs[r]
                h.put(m.encode(m.Heartbeat(robot=r, seq=k, state="driving", plan_seq=1)))
                a = 0.1 * k + j
                p.put(m.encode(m.Pose(robot=r, x=10 * j + 5 * (a % 7), y=3.0 * (a % 11), heading=a % 6.28,
                                      plan_seq=1, state="driving", remaining=1000.0 - k)))
                sent[ks.heartbeat(r)] += 1
                sent[ks.pose(r)] += 1
        wall1 = time.monotonic()
        cpu1 = _cpu_seconds(rec.pid)
        mem = _mem_kb(rec.pid)
        # wait until the recorder has everything on disk (it flushes every 0.5 s)
        deadline = time.monotonic() + 60
        while True:
            got = _counts(out)
            if all(got[k] >= n for k, n in sent.items()) or time.monotonic() > deadline:
                break
            time.sleep(1.0)
        rec.send_signal(signal.SIGINT)
        rc = rec.wait(timeout=60)
        final = read_log(str(out))
        got = Counter(lm.topic for lm in final.messages if lm.topic.startswith("bcov/"))
    finally:
        for s in sessions:
            s.close()
        if rec.poll() is None:
            rec.kill()
            rec.wait()
        router.close()
    total_sent = sum(sent.values())
    mismatched = {k: (n, got.get(k, 0)) for k, n in sent.items() if got.get(k, 0) != n}
    extra = set(got) - set(sent)
    elapsed = wall1 - wall0
    print(f"robots {args.robots}, {args.rate:g} Hz heartbeat + {args.rate:g} Hz pose, {elapsed:.1f} s: "
          f"sent {total_sent} samples ({total_sent / elapsed:.0f}/s) on {len(sent)} channels; "
          f"publisher ticks late: {late}")
    print(f"recorded {sum(got.values())} samples; channels with a count mismatch: {len(mismatched)}; "
          f"unexpected channels: {len(extra)}; recorder exit code {rc}")
    for k, (n, g) in sorted(mismatched.items())[:10]:
        print(f"  {k}: sent {n}, recorded {g}")
    print(f"recorder CPU: {100.0 * (cpu1 - cpu0) / elapsed:.1f}% of one core "
          f"({cpu1 - cpu0:.1f} s CPU in {elapsed:.1f} s); memory: RSS {mem.get('VmRSS', 0) / 1024:.1f} MiB, "
          f"peak {mem.get('VmHWM', 0) / 1024:.1f} MiB; file {out.stat().st_size / 2**20:.1f} MiB")
    ok = not mismatched and not extra and rc == 0
    print("ZERO LOSS: OK" if ok else "LOSS: FAILED")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
