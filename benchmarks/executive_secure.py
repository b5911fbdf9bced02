"""The cost of secure mode (issue 7, done-when 5); prints figures, asserts nothing.

Same run, plain then secure (user/password auth + the per-robot access control of
executive/security.py on the supervisor's router), on real processes over
tcp/127.0.0.1:

1. Loss-to-replan latency: SIGKILL an agent; from the supervisor's "lost" event to
   every survivor driving its new tour (its TourReport for the new plan_seq),
   p50/p95 over N trials.  A fresh agent joins after each kill.
2. Supervisor CPU with N simulated agents (one Zenoh client session each, as real
   robots would have, so each can authenticate as its own robot) at 10 Hz
   heartbeat + 10 Hz pose, over a fixed window.

    python benchmarks/executive_secure.py [--mission missions/sparse.toml] [--trials 20] [--agents 50] [--seconds 15]

``secure_vs_plain(...)`` returns the figures as a dict for benchmarks/executive.py.
Needs the CLI integration (``--credentials``); exits 2 without it.
"""

from __future__ import annotations

import argparse
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import zenoh  # noqa: E402

from executive import bus, security  # noqa: E402
from executive.messages import Heartbeat, Pose, decode, encode  # noqa: E402

__all__ = ["secure_vs_plain", "latency", "supervisor_cpu"]


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "executive", *args]


def _spawn(argv: list[str], log: Path) -> subprocess.Popen:
    with open(log, "wb") as out:
        return subprocess.Popen(argv, stdout=out, stderr=subprocess.STDOUT, cwd=ROOT, start_new_session=True)


def _kill(procs: list[subprocess.Popen]) -> None:
    for p in procs:
        if p.poll() is None:
            p.kill()
    for p in procs:
        p.wait(10)


class _Setup:
    """Endpoint, credentials (secure) and the config of each role."""

    def __init__(self, mission_name: str, robots: int, secure: bool, logdir: Path) -> None:
        self.ep = f"tcp/127.0.0.1:{bus.free_port()}"
        self.secure = secure
        self.creds = None
        if secure:
            self.creds = logdir / f"creds-{time.monotonic_ns()}"
            security.generate(mission_name, robots, self.creds, listen=[self.ep], connect=[self.ep])

    def args(self) -> list[str]:
        return ["--credentials", str(self.creds)] if self.creds else []

    def config(self, role: str) -> zenoh.Config:
        return security.config_for(role, self.creds) if self.creds else bus.client_config([self.ep])

    def open(self, role: str, timeout: float = 30.0) -> zenoh.Session:
        deadline = time.monotonic() + timeout
        while True:
            try:
                return zenoh.open(self.config(role))
            except Exception:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.1)


class _Watch:
    def __init__(self, session: zenoh.Session, mission: str) -> None:
        self.s = session
        self.ks = bus.KeySpace(mission)
        self.cond = threading.Condition()
        self.events: list = []
        self.tours: list = []
        self._subs = [session.declare_subscriber(self.ks.events, self._cb("events", self.events)),
                      session.declare_subscriber(self.ks.robots("tour"), self._cb("tour", self.tours))]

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


def latency(mission: str, trials: int, robots: int, time_scale: float, logdir: Path, *, secure: bool) -> list[float]:
    """Loss event -> every survivor driving its new tour, ms, one value per trial."""
    from planner.mission import load

    m = load(mission)
    setup = _Setup(m.name, robots + trials, secure, logdir)
    tag = "secure" if secure else "plain"
    procs = [_spawn(_cli("supervisor", mission, "--listen", setup.ep, "--robots", str(robots), *setup.args()),
                    logdir / f"{tag}-supervisor.log")]
    agents: dict[str, subprocess.Popen] = {}
    out: list[float] = []
    session = None
    try:
        session = setup.open(security.ROLE_OPERATOR)
        w = _Watch(session, m.name)
        w.wait(lambda: [e for e in w.events if e.kind == "planned"], 60)

        def start(name: str) -> None:
            p = _spawn(_cli("agent", name, "--connect", setup.ep, "--mission", m.name, "--time-scale", str(time_scale),
                            *setup.args()), logdir / f"{tag}-{name}.log")
            procs.append(p)
            agents[name] = p

        for i in range(robots):
            start(f"r{i + 1}")
        w.wait(lambda: len({t.robot for t in w.tours}) >= robots, 60)
        n = robots
        for trial in range(trials):
            victim = sorted(agents)[trial % len(agents)]
            agents.pop(victim).send_signal(signal.SIGKILL)
            lost = w.wait(lambda: [e for e in w.events if e.kind == "lost" and e.robot == victim], 10)[0]
            rev = w.wait(lambda: [e for e in w.events if e.kind == "replanned" and e.stamp >= lost.stamp
                                  and victim not in e.robots], 10)[0]
            survivors = set(rev.robots)
            tours = w.wait(lambda: (lambda got: got if set(got) >= survivors else None)(
                {t.robot: t for t in w.tours if t.plan_seq >= rev.plan_seq and t.robot in survivors}), 10)
            out.append((max(t.stamp for t in tours.values()) - lost.stamp) * 1000.0)
            n += 1
            name = f"r{n}"
            start(name)
            w.wait(lambda: any(t.robot == name for t in w.tours), 30)
    except TimeoutError:
        print(f"  [{tag}] a trial timed out after {len(out)} trials (logs in {logdir})", flush=True)
    finally:
        if session is not None:
            session.close()
        _kill(procs)
    return out


def _cpu_seconds(pid: int) -> float:
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def supervisor_cpu(mission: str, n_agents: int, seconds: float, logdir: Path, *, secure: bool) -> tuple[float, int]:
    """Supervisor CPU (% of one core) and false losses with ``n_agents`` simulated agents."""
    from planner.mission import load

    m = load(mission)
    ks = bus.KeySpace(m.name)
    setup = _Setup(m.name, n_agents, secure, logdir)
    tag = "secure" if secure else "plain"
    sup = _spawn(_cli("supervisor", mission, "--listen", setup.ep, "--robots", str(n_agents), "--heartbeat-timeout", "2.0",
                      *setup.args()), logdir / f"{tag}-supervisor-cpu.log")
    stop = threading.Event()
    sessions: list[zenoh.Session] = []
    try:
        watcher = setup.open(security.ROLE_OPERATOR, 120)
        sessions.append(watcher)
        w = _Watch(watcher, m.name)
        w.wait(lambda: [e for e in w.events if e.kind == "planned"], 120)
        names = [f"r{i + 1}" for i in range(n_agents)]
        robots = {n: setup.open(n) if secure else zenoh.open(setup.config(n)) for n in names}
        sessions += robots.values()
        tokens = [robots[n].liveliness().declare_token(ks.alive(n)) for n in names]
        pubs = {n: (robots[n].declare_publisher(ks.heartbeat(n)), robots[n].declare_publisher(ks.pose(n))) for n in names}
        sent = [0]

        def publisher(part: list[str]) -> None:
            seq, nxt = 0, time.monotonic()
            while not stop.is_set():
                seq += 1
                for n in part:
                    hb, pose = pubs[n]
                    hb.put(encode(Heartbeat(robot=n, seq=seq, state="driving", plan_seq=1)))
                    pose.put(encode(Pose(robot=n, x=float(seq % 100), y=1.0, heading=0.0, plan_seq=1,
                                         state="driving", remaining=100.0)))
                    sent[0] += 2
                nxt += 0.1
                stop.wait(max(0.0, nxt - time.monotonic()))

        threads = [threading.Thread(target=publisher, args=(names[i::2],), daemon=True) for i in range(2)]
        for t in threads:
            t.start()
        time.sleep(3.0)  # warm-up: joins settle
        c0, t0 = _cpu_seconds(sup.pid), time.monotonic()
        time.sleep(seconds)
        c1, t1 = _cpu_seconds(sup.pid), time.monotonic()
        stop.set()
        for t in threads:
            t.join(5)
        for tok in tokens:
            tok.undeclare()
        lost = [e for e in w.events if e.kind == "lost"]
        return 100.0 * (c1 - c0) / (t1 - t0), len(lost)
    finally:
        stop.set()
        for s in sessions:
            s.close()
        _kill([sup])


def _p(values: list[float], q: float) -> float:
    return statistics.quantiles(values, n=100)[int(q) - 1] if len(values) >= 2 else (values[0] if values else float("nan"))


def secure_vs_plain(mission: str, *, trials: int = 20, robots: int = 3, time_scale: float = 2.0,
                    agents: int = 50, seconds: float = 15.0, logdir: Path | None = None) -> dict:
    """Both modes in one run: {"plain"|"secure": {"latency_ms": [...], "p50", "p95", "cpu_pct", "false_losses"}}."""
    logdir = Path(logdir or tempfile.mkdtemp(prefix="bcov-bench-secure-"))
    figures: dict = {}
    for secure in (False, True):
        tag = "secure" if secure else "plain"
        lat = latency(mission, trials, robots, time_scale, logdir, secure=secure) if trials > 0 else []
        cpu, false_losses = supervisor_cpu(mission, agents, seconds, logdir, secure=secure) if agents > 0 else (float("nan"), 0)
        figures[tag] = {"latency_ms": lat, "p50": statistics.median(lat) if lat else float("nan"),
                        "p95": _p(lat, 95), "cpu_pct": cpu, "false_losses": false_losses}
        print(f"[{tag:6s}] loss -> survivors driving new tours: p50 {figures[tag]['p50']:.1f} ms, "
              f"p95 {figures[tag]['p95']:.1f} ms over {len(lat)} trials; supervisor CPU with {agents} agents "
              f"{cpu:.1f}% of one core ({false_losses} false losses)", flush=True)
    return figures


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mission", default=str(ROOT / "missions" / "sparse.toml"))
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--robots", type=int, default=3)
    ap.add_argument("--time-scale", type=float, default=2.0)
    ap.add_argument("--agents", type=int, default=50)
    ap.add_argument("--seconds", type=float, default=15.0)
    ap.add_argument("--logdir", default=None)
    args = ap.parse_args()
    probe = subprocess.run(_cli("agent", "--help"), capture_output=True, text=True, cwd=ROOT)
    if "--credentials" not in probe.stdout:
        print("error: the CLI has no --credentials yet (apply /work/security_integration.patch)", file=sys.stderr)
        return 2
    f = secure_vs_plain(args.mission, trials=args.trials, robots=args.robots, time_scale=args.time_scale,
                        agents=args.agents, seconds=args.seconds, logdir=Path(args.logdir) if args.logdir else None)
    plain, sec = f["plain"], f["secure"]
    print(f"secure mode cost: latency p50 {sec['p50'] - plain['p50']:+.1f} ms, p95 {sec['p95'] - plain['p95']:+.1f} ms; "
          f"supervisor CPU {sec['cpu_pct'] - plain['cpu_pct']:+.1f} points of one core")
    return 0


if __name__ == "__main__":
    sys.exit(main())
