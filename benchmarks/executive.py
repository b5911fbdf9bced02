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
4. The fleet figures of issue 12 pt 6 (benchmarks/executive_fleet.py ``fleet_section``): loss ->
   every survivor on its new tour with 100 robots on field-120, supervisor CPU with 100 robots,
   the recorder at 500 robots, a whole field-120 mission with 50 robots; the agents in ``fleet``
   processes.  ``--fleet-only`` prints just these (about 4 minutes on 2 cores); ``--no-fleet`` skips them.

    python benchmarks/executive.py [--mission missions/sparse.toml] [--trials 20] [--agents 50] [--seconds 20] [--no-secure]
                                   [--fleet-only | --no-fleet]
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
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import NamedTuple

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import zenoh  # noqa: E402

from executive import bus  # noqa: E402
from executive.messages import Heartbeat, Pose, decode, encode  # noqa: E402

__all__ = ["CpuFigures", "arguments", "latency", "percentile", "supervisor_cpu"]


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


def _open(conf: Callable[[], zenoh.Config], timeout: float) -> zenoh.Session:
    """A client session, retried until ``timeout`` while the supervisor's router comes up."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            return zenoh.open(conf())
        except Exception:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.1)


def _log(logdir: Path, tag: str, name: str) -> Path:
    return logdir / (f"{tag}-{name}" if tag else name)


class _Watch:
    """Collects the supervisor's events and the robots' tour reports."""

    def __init__(self, ep: str, mission: str, conf: Callable[[], zenoh.Config] | None = None, timeout: float = 30.0) -> None:
        self.ks = bus.KeySpace(mission)
        self.cond = threading.Condition()
        self.events: list = []
        self.tours: list = []
        self.s = _open(conf or (lambda: bus.client_config([ep])), timeout)
        self._subs = [self.s.declare_subscriber(self.ks.events, self._cb("events", self.events)),
                      self.s.declare_subscriber(self.ks.robots("tour"), self._cb("tour", self.tours))]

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

    def close(self) -> None:
        self.s.close()


def percentile(values: list[float], q: int, *, method: str = "exclusive") -> float:
    """The ``q``-th percentile (statistics.quantiles ``method``); the value itself for one value, nan for none."""
    if len(values) >= 2:
        return statistics.quantiles(values, n=100, method=method)[q - 1]
    return values[0] if values else float("nan")


def latency(mission: str, trials: int, robots: int, time_scale: float, logdir: Path, *, endpoint: str | None = None,
            supervisor_args: Sequence[str] = (), agent_args: Callable[[str], Sequence[str]] = lambda name: (),
            watch_conf: Callable[[], zenoh.Config] | None = None, tag: str = "", verbose: bool = True,
            partial_on_timeout: bool = False) -> list[float]:
    """Loss event -> every survivor driving its new tour, ms, one value per trial.

    The keyword hooks let a caller run the same measurement in secure mode
    (benchmarks/executive_secure.py): the supervisor's ``endpoint``, extra
    ``supervisor_args`` / ``agent_args(name)`` (``--credentials DIR``), the
    watcher's ``watch_conf()`` (the operator role's config).  ``tag`` prefixes the
    log files; ``verbose`` prints every trial and the loss-detection figure;
    ``partial_on_timeout`` returns the trials done so far when one times out
    instead of raising TimeoutError.
    """
    from planner.mission import load

    m = load(mission)
    ep = endpoint or f"tcp/127.0.0.1:{bus.free_port()}"
    procs = [_spawn(_cli("supervisor", mission, "--listen", ep, "--robots", str(robots), *supervisor_args),
                    _log(logdir, tag, "supervisor.log"))]
    agents: dict[str, subprocess.Popen] = {}
    out: list[float] = []
    detect: list[float] = []
    w = None
    try:
        w = _Watch(ep, m.name, watch_conf, 30.0)
        w.wait(lambda: [e for e in w.events if e.kind == "planned"], 60)

        def start(name: str) -> None:
            p = _spawn(_cli("agent", name, "--connect", ep, "--mission", m.name, "--time-scale", str(time_scale),
                            *agent_args(name)), _log(logdir, tag, f"{name}.log"))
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
            rev = w.wait(lambda: [e for e in w.events if e.kind == "replanned" and e.stamp >= lost.stamp
                                  and victim not in e.robots], 10)[0]
            survivors = set(rev.robots)
            tours = w.wait(lambda: (lambda got: got if set(got) >= survivors else None)(
                {t.robot: t for t in w.tours if t.plan_seq >= rev.plan_seq and t.robot in survivors}), 10)
            out.append((max(t.stamp for t in tours.values()) - lost.stamp) * 1000.0)
            detect.append((lost.stamp - t_kill) * 1000.0)
            if verbose:
                print(f"  trial {trial + 1:2d}: kill {victim} -> lost after {detect[-1]:6.1f} ms; "
                      f"lost -> {len(survivors)} survivors driving new tours {out[-1]:6.1f} ms", flush=True)
            n += 1
            name = f"r{n}"
            start(name)
            w.wait(lambda: any(t.robot == name for t in w.tours), 30)
    except TimeoutError:
        if not partial_on_timeout:
            raise
        print(f"  [{tag or 'latency'}] a trial timed out after {len(out)} trials (logs in {logdir})", flush=True)
    finally:
        if w is not None:
            w.close()
        _kill(procs)
    if out and verbose:
        print(f"kill -> loss detected (liveliness): p50 {statistics.median(detect):.1f} ms, max {max(detect):.1f} ms")
    return out


def _cpu_seconds(pid: int) -> float:
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class CpuFigures(NamedTuple):
    pct: float  # supervisor CPU, % of one core over the window
    false_losses: int  # "lost" events while every simulated agent kept publishing
    msgs_per_s: float  # heartbeat + pose messages sent per second
    window_s: float


def supervisor_cpu(mission: str, n_agents: int, seconds: float, logdir: Path, *, endpoint: str | None = None,
                   supervisor_args: Sequence[str] = (), watch_conf: Callable[[], zenoh.Config] | None = None,
                   agent_conf: Callable[[str], zenoh.Config] | None = None, operator_config: str | None = None,
                   tag: str = "", verbose: bool = True) -> CpuFigures:
    """Supervisor CPU with ``n_agents`` simulated agents (Zenoh publishers in this process) at
    10 Hz heartbeat + 10 Hz pose over ``seconds``, after a 3 s warm-up.

    By default the agents share two plain client sessions; with ``agent_conf(name)`` each
    agent has its own session with that config (secure mode: each authenticates as its
    own robot).  ``endpoint`` / ``supervisor_args`` / ``watch_conf`` / ``tag`` as for
    ``latency``; ``operator_config`` is the Zenoh config file of the status query that
    ``verbose`` prints (how many robots the supervisor has alive and driving).
    """
    from planner.mission import load

    m = load(mission)
    ks = bus.KeySpace(m.name)
    ep = endpoint or f"tcp/127.0.0.1:{bus.free_port()}"
    sup = _spawn(_cli("supervisor", mission, "--listen", ep, "--robots", str(n_agents), "--heartbeat-timeout", "2.0",
                      *supervisor_args), _log(logdir, tag, "supervisor-cpu.log"))
    stop = threading.Event()
    sessions: list[zenoh.Session] = []
    tokens: list = []
    try:
        w = _Watch(ep, m.name, watch_conf, 120.0)
        sessions.append(w.s)
        w.wait(lambda: [e for e in w.events if e.kind == "planned"], 120)
        names = [f"r{i + 1}" for i in range(n_agents)]
        if agent_conf is None:
            shared = [zenoh.open(bus.client_config([ep])) for _ in range(2)]
            sessions += shared
            of = {n: shared[i % 2] for i, n in enumerate(names)}
        else:
            of = {}
            for n in names:
                of[n] = _open(lambda n=n: agent_conf(n), 30.0)
                sessions.append(of[n])
        tokens = [of[n].liveliness().declare_token(ks.alive(n)) for n in names]
        pubs = {n: (of[n].declare_publisher(ks.heartbeat(n)), of[n].declare_publisher(ks.pose(n))) for n in names}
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
        c0, t0, s0 = _cpu_seconds(sup.pid), time.monotonic(), sent[0]
        time.sleep(seconds)
        c1, t1, s1 = _cpu_seconds(sup.pid), time.monotonic(), sent[0]
        stop.set()
        for t in threads:
            t.join(5)
        lost = [e for e in w.events if e.kind == "lost"]
        f = CpuFigures(pct=100.0 * (c1 - c0) / (t1 - t0), false_losses=len(lost), msgs_per_s=(s1 - s0) / (t1 - t0),
                       window_s=t1 - t0)
        if verbose:
            from executive.messages import Status
            from executive.operator import send_command

            st = send_command(Status(), connect=[ep], mission=m.name, zenoh_config=operator_config).status
            alive = sum(1 for r in st.robots if r.alive and r.state == "driving")
            print(f"supervisor CPU with {n_agents} agents: {f.pct:.1f}% of one core over {f.window_s:.1f} s "
                  f"({f.msgs_per_s:.0f} msgs/s heartbeat+pose; {f.false_losses} false losses; "
                  f"{alive} robots alive and driving in its status)")
        return f
    finally:
        stop.set()
        for tok in tokens:
            tok.undeclare()
        for s in sessions:
            s.close()
        _kill([sup])


def arguments(description: str, *, seconds: float) -> argparse.ArgumentParser:
    """The options both executive benchmarks take (``seconds``: the default CPU window)."""
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--mission", default=str(ROOT / "missions" / "sparse.toml"))
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--robots", type=int, default=3)
    ap.add_argument("--time-scale", type=float, default=2.0)
    ap.add_argument("--agents", type=int, default=50)
    ap.add_argument("--seconds", type=float, default=seconds)
    ap.add_argument("--logdir", default=None)
    return ap


def main() -> None:
    ap = arguments(__doc__.splitlines()[0], seconds=20.0)
    ap.add_argument("--secure", action=argparse.BooleanOptionalAction, default=True,
                    help="also measure secure mode against plain in this run (default: on)")
    ap.add_argument("--secure-trials", type=int, default=None, help="trials per mode for the comparison (default: --trials)")
    ap.add_argument("--fleet", action=argparse.BooleanOptionalAction, default=True, help="the fleet figures of issue 12 (default: on)")
    ap.add_argument("--fleet-only", action="store_true", help="only the fleet figures")
    ap.add_argument("--fleet-parts", default="loss,recorder,mission", help="which fleet figures (re-measure one)")
    args = ap.parse_args()
    import tempfile

    logdir = Path(args.logdir or tempfile.mkdtemp(prefix="bcov-bench-"))
    logdir.mkdir(parents=True, exist_ok=True)
    if args.fleet_only:
        from benchmarks.executive_fleet import fleet_section

        fleet_section(logdir, parts=tuple(args.fleet_parts.split(",")))
        return
    print(f"replanning latency on {args.mission}, {args.robots} agents, {args.trials} trials (logs in {logdir})")
    lat = latency(args.mission, args.trials, args.robots, args.time_scale, logdir) if args.trials > 0 else []
    if len(lat) >= 2:
        print(f"loss detected -> every survivor driving its new tour: p50 {statistics.median(lat):.1f} ms, "
              f"p95 {percentile(lat, 95, method='inclusive'):.1f} ms, max {max(lat):.1f} ms (target p95 <= 300 ms)")
    pct = supervisor_cpu(args.mission, args.agents, args.seconds, logdir).pct
    print(f"supervisor CPU: {pct:.1f}% of one core (target < 30%)")
    if args.secure:
        secure_section(args, logdir)
    if args.fleet:
        from benchmarks.executive_fleet import fleet_section

        fleet_section(logdir, parts=tuple(args.fleet_parts.split(",")))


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
