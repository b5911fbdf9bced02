"""Executive benchmarks (issue 5, done-when 7); prints figures, asserts nothing.

1. Replanning latency: from the supervisor detecting a lost robot (SIGKILLed agent,
   liveliness) to every survivor driving its new tour (its TourReport for the new
   plan_seq), p50/p95 over N trials on a real supervisor + agent processes.  After
   each kill a fresh agent joins, so the team size stays constant.
2. Supervisor CPU with 50 agents at 10 Hz heartbeat and 10 Hz pose (lightweight
   simulated agents: Zenoh publishers in this process), over a fixed window.
3. The cost of secure mode (issue 7, done-when 5): the same two figures, plain and
   secure (auth + per-robot access control), in the same run, one client session per
   simulated agent in both modes (benchmarks/executive_secure.py ``secure_vs_plain``).
   On by default; ``--no-secure`` skips it.

    python benchmarks/executive.py [--mission missions/sparse.toml] [--trials 20] [--agents 50] [--seconds 20] [--no-secure]
"""

from __future__ import annotations

import argparse
import os
import signal
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import zenoh  # noqa: E402

from executive import bus  # noqa: E402
from executive.messages import Heartbeat, Pose, decode, encode  # noqa: E402


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "executive", *args]


def _spawn(argv, log):
    with open(log, "wb") as out:
        return subprocess.Popen(argv, stdout=out, stderr=subprocess.STDOUT, cwd=ROOT, start_new_session=True)


def _kill(procs):
    for p in procs:
        if p.poll() is None:
            p.kill()
    for p in procs:
        p.wait(10)


class _Watch:
    def __init__(self, ep: str, mission: str, conf=None) -> None:
        self.ks = bus.KeySpace(mission)
        self.cond = threading.Condition()
        self.events, self.tours = [], []
        for _ in range(100):
            try:
                self.s = zenoh.open(conf() if conf else bus.client_config([ep]))
                break
            except Exception:
                time.sleep(0.1)
        self.s.declare_subscriber(self.ks.events, self._cb("events", self.events))
        self.s.declare_subscriber(self.ks.robots("tour"), self._cb("tour", self.tours))

    def _cb(self, ch, store):
        def cb(sample):
            msg, _ = decode(ch, sample.payload.to_bytes())
            if msg is not None:
                with self.cond:
                    store.append(msg)
                    self.cond.notify_all()

        return cb

    def wait(self, pred, timeout):
        deadline = time.monotonic() + timeout
        with self.cond:
            while not (v := pred()):
                if time.monotonic() > deadline:
                    raise TimeoutError
                self.cond.wait(0.1)
            return v


def latency(mission: str, trials: int, robots: int, time_scale: float, logdir: Path, *, endpoint: str | None = None,
            supervisor_args: tuple[str, ...] = (), agent_args=lambda name: (), watch_conf=None) -> list[float]:
    """Loss -> survivors on new tours, ms per trial.  The keyword hooks let a caller run the same
    measurement in secure mode (credentials / --zenoh-config per role, a tls/ endpoint)."""
    from planner.mission import load

    m = load(mission)
    ep = endpoint or f"tcp/127.0.0.1:{bus.free_port()}"
    procs = [_spawn(_cli("supervisor", mission, "--listen", ep, "--robots", str(robots), *supervisor_args), logdir / "supervisor.log")]
    agents: dict[str, subprocess.Popen] = {}
    out: list[float] = []
    detect: list[float] = []
    try:
        w = _Watch(ep, m.name, watch_conf)
        w.wait(lambda: [e for e in w.events if e.kind == "planned"], 60)

        def start(name):
            p = _spawn(_cli("agent", name, "--connect", ep, "--mission", m.name, "--time-scale", str(time_scale), *agent_args(name)), logdir / f"{name}.log")
            procs.append(p)
            agents[name] = p

        for i in range(robots):
            start(f"r{i + 1}")
        w.wait(lambda: len({t.robot for t in w.tours}) >= robots, 60)
        n = robots
        for trial in range(trials):
            victim = sorted(agents)[trial % len(agents)]
            t_kill = time.time()
            agents.pop(victim).send_signal(signal.SIGKILL)
            lost = w.wait(lambda: [e for e in w.events if e.kind == "lost" and e.robot == victim], 10)[0]
            rev = w.wait(lambda: [e for e in w.events if e.kind == "replanned" and e.stamp >= lost.stamp and victim not in e.robots], 10)[0]
            survivors = set(rev.robots)
            tours = w.wait(lambda: (lambda got: got if set(got) >= survivors else None)(
                {t.robot: t for t in w.tours if t.plan_seq >= rev.plan_seq and t.robot in survivors}), 10)
            lat = max(t.stamp for t in tours.values()) - lost.stamp
            out.append(lat * 1000.0)
            detect.append((lost.stamp - t_kill) * 1000.0)
            print(f"  trial {trial + 1:2d}: kill {victim} -> lost after {detect[-1]:6.1f} ms; lost -> {len(survivors)} survivors driving new tours {out[-1]:6.1f} ms", flush=True)
            n += 1
            name = f"r{n}"
            start(name)
            w.wait(lambda: any(t.robot == name for t in w.tours), 30)
    finally:
        _kill(procs)
    if not out:
        return out
    print(f"kill -> loss detected (liveliness): p50 {statistics.median(detect):.1f} ms, max {max(detect):.1f} ms")
    return out


def _cpu_seconds(pid: int) -> float:
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def supervisor_cpu(mission: str, n_agents: int, seconds: float, logdir: Path) -> float:
    from planner.mission import load

    m = load(mission)
    ks = bus.KeySpace(m.name)
    ep = f"tcp/127.0.0.1:{bus.free_port()}"
    sup = _spawn(_cli("supervisor", mission, "--listen", ep, "--robots", str(n_agents), "--heartbeat-timeout", "2.0"), logdir / "supervisor-cpu.log")
    stop = threading.Event()
    try:
        w = _Watch(ep, m.name)
        w.wait(lambda: [e for e in w.events if e.kind == "planned"], 120)
        sessions = [zenoh.open(bus.client_config([ep])) for _ in range(2)]
        names = [f"r{i + 1}" for i in range(n_agents)]
        tokens = [sessions[i % 2].liveliness().declare_token(ks.alive(n)) for i, n in enumerate(names)]
        pubs = {n: (sessions[i % 2].declare_publisher(ks.heartbeat(n)), sessions[i % 2].declare_publisher(ks.pose(n))) for i, n in enumerate(names)}
        sent = [0]

        def publisher(part):
            seq = 0
            nxt = time.monotonic()
            while not stop.is_set():
                seq += 1
                for n in part:
                    hb, pose = pubs[n]
                    hb.put(encode(Heartbeat(robot=n, seq=seq, state="driving", plan_seq=1)))
                    pose.put(encode(Pose(robot=n, x=float(seq % 100), y=1.0, heading=0.0, plan_seq=1, state="driving", remaining=100.0)))
                    sent[0] += 2
                nxt += 0.1
                stop.wait(max(0.0, nxt - time.monotonic()))

        threads = [threading.Thread(target=publisher, args=(names[i::2],), daemon=True) for i in range(2)]
        for t in threads:
            t.start()
        time.sleep(3.0)  # warm-up: joins settle
        c0, t0, s0 = _cpu_seconds(sup.pid), time.monotonic(), sent[0]
        time.sleep(seconds)
        c1, t1, s1 = _cpu_seconds(sup.pid), time.monotonic(), sent[0]
        stop.set()
        for t in threads:
            t.join(5)
        lost = [e for e in w.events if e.kind == "lost"]
        from executive.messages import Status
        from executive.operator import send_command

        st = send_command(Status(), connect=[ep], mission=m.name).status
        alive = sum(1 for r in st.robots if r.alive and r.state == "driving")
        pct = 100.0 * (c1 - c0) / (t1 - t0)
        print(f"supervisor CPU with {n_agents} agents: {pct:.1f}% of one core over {t1 - t0:.1f} s "
              f"({(s1 - s0) / (t1 - t0):.0f} msgs/s heartbeat+pose; {len(lost)} false losses; {alive} robots alive and driving in its status)")
        for tok in tokens:
            tok.undeclare()
        for s in sessions:
            s.close()
        return pct
    finally:
        stop.set()
        _kill([sup])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mission", default=str(ROOT / "missions" / "sparse.toml"))
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--robots", type=int, default=3)
    ap.add_argument("--time-scale", type=float, default=2.0)
    ap.add_argument("--agents", type=int, default=50)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--logdir", default=None)
    ap.add_argument("--secure", action=argparse.BooleanOptionalAction, default=True,
                    help="also measure secure mode against plain in this run (default: on)")
    ap.add_argument("--secure-trials", type=int, default=None, help="trials per mode for the comparison (default: --trials)")
    args = ap.parse_args()
    import tempfile

    logdir = Path(args.logdir or tempfile.mkdtemp(prefix="bcov-bench-"))
    print(f"replanning latency on {args.mission}, {args.robots} agents, {args.trials} trials (logs in {logdir})")
    lat = latency(args.mission, args.trials, args.robots, args.time_scale, logdir) if args.trials > 0 else []
    if len(lat) >= 2:
        q = statistics.quantiles(lat, n=20, method="inclusive")
        print(f"loss detected -> every survivor driving its new tour: p50 {statistics.median(lat):.1f} ms, p95 {q[18]:.1f} ms, max {max(lat):.1f} ms (target p95 <= 300 ms)")
    pct = supervisor_cpu(args.mission, args.agents, args.seconds, logdir)
    print(f"supervisor CPU: {pct:.1f}% of one core (target < 30%)")
    if args.secure:
        secure_section(args, logdir)


def secure_section(args, logdir: Path) -> dict:
    """Issue 7, done-when 5: loss-to-replan latency and supervisor CPU, secure against plain."""
    from benchmarks.executive_secure import secure_vs_plain

    trials = args.trials if args.secure_trials is None else args.secure_trials
    print(f"\nsecure mode against plain ({trials} trials and {args.agents} agents per mode, one session per agent):", flush=True)
    (logdir / "secure-vs-plain").mkdir(parents=True, exist_ok=True)
    f = secure_vs_plain(args.mission, trials=trials, robots=args.robots, time_scale=args.time_scale, agents=args.agents,
                        seconds=args.seconds, logdir=logdir / "secure-vs-plain")
    plain, sec = f["plain"], f["secure"]
    print(f"{'':8s} {'latency p50':>12s} {'p95':>9s} {'trials':>7s} {'sup. CPU':>9s} {'false losses':>13s}")
    for tag, row in (("plain", plain), ("secure", sec)):
        print(f"{tag:8s} {row['p50']:9.1f} ms {row['p95']:6.1f} ms {len(row['latency_ms']):7d} {row['cpu_pct']:8.1f}% {row['false_losses']:13d}")
    print(f"secure mode cost: latency p50 {sec['p50'] - plain['p50']:+.1f} ms, p95 {sec['p95'] - plain['p95']:+.1f} ms; "
          f"supervisor CPU {sec['cpu_pct'] - plain['cpu_pct']:+.1f} points of one core "
          f"(targets hold in secure mode too: p95 <= 300 ms {'PASS' if sec['p95'] <= 300 else 'FAIL'}, "
          f"CPU < 30% {'PASS' if sec['cpu_pct'] < 30 else 'FAIL'})", flush=True)
    return f


if __name__ == "__main__":
    main()
