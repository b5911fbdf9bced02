"""Fleet figures (issue 12 pt 6, done-when 10), real processes on loopback, the agents in
``bcov-mission fleet`` processes (agents/fleet.py); run by ``benchmarks/executive.py``.

1. Loss -> every survivor on its new tour, 100 robots on field-120: the fleet crashes members on
   a schedule (``--fail``); per loss, from the supervisor's ``lost`` event to the last survivor's
   TourReport of the revision's plan_seq.  Meanwhile ``status`` is asked every 0.25 s (issue 12
   pt 4: it answers within 1 s while the supervisor plans).
2. Supervisor CPU over a window before the first loss: 100 real agents driving, 10 Hz heartbeat and
   pose (utime + stime of its PID from /proc).
3. Recorder at 500 robots x 10 Hz heartbeat and pose: what the fleet says it published against
   what the MCAP holds, per channel.
4. A whole field-120 mission with 50 robots (``start --fleet --log``): its phase, and planner.coverage
   of the recorded paths (``log info``).
"""

from __future__ import annotations

import os
import platform
import re
import signal
import statistics
import subprocess
import threading
import time
from collections import Counter
from pathlib import Path
from typing import NamedTuple

from benchmarks.executive import ROOT, _cli, _cpu_seconds, _kill, _spawn, _Watch, percentile
from executive import bus
from executive.messages import Status, encode

__all__ = ["machine", "loss_and_cpu", "recorder_load", "full_mission", "fleet_section"]

FIELD = str(ROOT / "missions" / "field-120.toml")
SPARSE = str(ROOT / "missions" / "sparse.toml")
_PUBLISHED = re.compile(r"fleet: published (.*)")


def machine() -> str:
    """CPU model, logical cores, Python."""
    model = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            model = next((ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name")), model)
    except OSError:
        pass
    load = ", load average %.1f" % os.getloadavg()[0] if hasattr(os, "getloadavg") else ""
    return f"{model}, {os.cpu_count()} logical cores, {platform.python_implementation()} {platform.python_version()}{load}"


class LossFigures(NamedTuple):
    latency_ms: list[float]
    revision_ms: list[float]
    """lost -> the supervisor's replanned event (its share of latency_ms)"""
    survivors: list[int]
    cpu_pct: float
    cpu_window_s: float
    false_losses: int
    status_ms: list[float]
    status_unanswered: int


def _fleet(ep: str, mission: str, robots: int, time_scale: float, log: Path, *extra: str) -> subprocess.Popen:
    return _spawn(_cli("fleet", "--robots", str(robots), "--connect", ep, "--mission", mission,
                       "--time-scale", str(time_scale), *extra), log)


def loss_and_cpu(robots: int, losses: int, time_scale: float, logdir: Path, *, first_loss: float = 18.0,
                 spacing: float = 5.0, cpu_window: float = 8.0) -> LossFigures:
    """Figures 1 and 2 in one mission (see the module docstring)."""
    from planner.mission import load

    m = load(FIELD)
    ep = f"tcp/127.0.0.1:{bus.free_port()}"
    victims = [f"r{3 * i + 2}" for i in range(losses)]  # r2, r5, ...: robots with work in the plan of field-120
    fails = [a for i, v in enumerate(victims) for a in ("--fail", f"{v}@{first_loss + spacing * i:g}")]
    sup = _spawn(_cli("supervisor", FIELD, "--listen", ep, "--robots", str(robots)), logdir / "loss-supervisor.log")
    procs = [sup]
    w = None
    asking = threading.Event()
    status_ms: list[float] = []
    unanswered = [0]
    try:
        w = _Watch(ep, m.name, None, 60.0)
        w.wait(lambda: [e for e in w.events if e.kind == "planned"], 180)
        procs.append(_fleet(ep, m.name, robots, time_scale, logdir / "loss-fleet.log", *fails))
        w.wait(lambda: len({t.robot for t in w.tours}) >= robots, 120)
        t_joined = time.monotonic()

        def ask() -> None:
            while not asking.wait(0.25):
                t = time.monotonic()
                if bus.query(w.s, w.ks.command, encode(Status()), timeout=5.0):
                    status_ms.append((time.monotonic() - t) * 1000.0)
                else:
                    unanswered[0] += 1

        asker = threading.Thread(target=ask, daemon=True)
        asker.start()
        time.sleep(1.0)
        c0, t0 = _cpu_seconds(sup.pid), time.monotonic()
        time.sleep(max(1.0, min(cpu_window, first_loss - 2.0 - (time.monotonic() - t_joined))))
        c1, t1 = _cpu_seconds(sup.pid), time.monotonic()
        cpu = 100.0 * (c1 - c0) / (t1 - t0)
        print(f"  supervisor CPU with {robots} agents driving: {cpu:.1f}% of one core over {t1 - t0:.1f} s", flush=True)
        out: list[float] = []
        revision: list[float] = []
        survivors: list[int] = []
        for v in victims:
            rev = None
            try:
                lost = w.wait(lambda: [e for e in w.events if e.kind == "lost" and e.robot == v], first_loss + spacing * losses + 30)[0]
                rev = w.wait(lambda: [e for e in w.events if e.kind == "replanned" and e.stamp >= lost.stamp and v not in e.robots], 30)[0]
                alive = set(rev.robots)

                def adopted():
                    # a survivor lost before it adopted (the next victim, on a loaded host) is not waited for
                    gone = {e.robot for e in w.events if e.kind == "lost"}
                    got = {t.robot: t for t in w.tours if t.plan_seq >= rev.plan_seq and t.robot in alive}
                    return got if set(got) >= alive - gone else None

                tours = w.wait(adopted, 30)
            except TimeoutError:
                seen = {t.robot for t in w.tours if rev is not None and t.plan_seq >= rev.plan_seq}
                missing = sorted(set(rev.robots) - seen) if rev is not None else []
                print(f"  loss of {v}: timed out ({'no revision' if rev is None else f'no new tour from {missing[:10]}'}; "
                      f"logs in {logdir})", flush=True)
                continue
            out.append((max(t.stamp for t in tours.values()) - lost.stamp) * 1000.0)
            revision.append((rev.stamp - lost.stamp) * 1000.0)
            survivors.append(len(alive))
            print(f"  loss of {v}: {len(alive)} survivors on their new tours after {out[-1]:.1f} ms "
                  f"(revised and published after {revision[-1]:.1f} ms)", flush=True)
        false = [e.robot for e in w.events if e.kind == "lost" and e.robot not in victims]
        return LossFigures(out, revision, survivors, cpu, t1 - t0, len(false), status_ms, unanswered[0])
    finally:
        asking.set()
        if w is not None:
            w.close()
        _kill(procs)


class RecorderFigures(NamedTuple):
    hz: float
    """median heartbeat rate of a robot in the log"""
    published: dict[str, int]
    recorded: dict[str, int]
    seconds: float
    recorder_cpu_pct: float
    fleet_cpu_pct: float


def _channel_counts(path: Path, mission: str) -> tuple[Counter, float]:
    """Messages per robot channel in the log, and the median heartbeat rate of a robot (Hz)."""
    from executive.log_tools import read_log

    prefix = f"bcov/{mission}/robot/"
    out: Counter = Counter()
    span: dict[str, list[float]] = {}
    for lm in read_log(str(path), allow_incomplete=True).messages:
        if lm.topic.startswith(prefix):
            robot, ch = lm.topic[len(prefix):].split("/", 1)
            out[ch] += 1
            if ch == "heartbeat":
                span.setdefault(robot, []).append(lm.log_time)
    rates = sorted((len(ts) - 1) / ((max(ts) - min(ts)) / 1e9) for ts in span.values() if len(ts) > 1 and max(ts) > min(ts))
    return out, rates[len(rates) // 2] if rates else float("nan")


def recorder_load(robots: int, seconds: float, logdir: Path) -> RecorderFigures:
    """Figure 3: a recorder, a supervisor (sparse, ``robots`` robots) and one fleet of ``robots``."""
    from executive.start import _wait_recorder_ready
    from planner.mission import load

    m = load(SPARSE)
    ep = f"tcp/127.0.0.1:{bus.free_port()}"
    mcap = logdir / "recorder-500.mcap"
    # A standalone router (`start --standby`'s topology): a router inside a Python process that is
    # busy with 5,000 heartbeats a second waits for its interpreter, and drops what it cannot forward.
    # Heartbeat timeout 5 s: the figure is the recorder's; a loaded host must not turn it into revisions.
    procs = [_spawn(_cli("router", "--listen", ep), logdir / "rec-router.log")]
    sup = _spawn(_cli("supervisor", SPARSE, "--connect", ep, "--robots", str(robots), "--heartbeat-timeout", "5"),
                 logdir / "rec-supervisor.log")
    procs.append(sup)
    try:
        w = _Watch(ep, m.name, None, 60.0)
        try:
            w.wait(lambda: [e for e in w.events if e.kind == "planned"], 120)
        finally:
            w.close()
        rec = _spawn(_cli("record", "--connect", ep, "-o", str(mcap), "--mission", SPARSE), logdir / "rec-recorder.log")
        procs.append(rec)
        _wait_recorder_ready(rec, str(logdir / "rec-recorder.log"), time.monotonic() + 60, threading.Event())
        fleet = _fleet(ep, m.name, robots, 1.0, logdir / "rec-fleet.log")
        procs.append(fleet)
        r0, f0, t0 = _cpu_seconds(rec.pid), _cpu_seconds(fleet.pid), time.monotonic()
        time.sleep(seconds)
        r1, f1, t1 = _cpu_seconds(rec.pid), _cpu_seconds(fleet.pid), time.monotonic()
        fleet.send_signal(signal.SIGINT)
        fleet.wait(60)
        time.sleep(2.0)  # what is in flight reaches the recorder
        rec.send_signal(signal.SIGINT)
        rec.wait(120)
        text = (logdir / "rec-fleet.log").read_text()
        match = _PUBLISHED.search(text)
        published = {ch: int(n) for ch, n in (p.rsplit(" ", 1) for p in match.group(1).split(", "))} if match and "nothing" not in match.group(1) else {}
        recorded, hz = _channel_counts(mcap, m.name)
        return RecorderFigures(hz, published, dict(recorded), t1 - t0, 100.0 * (r1 - r0) / (t1 - t0), 100.0 * (f1 - f0) / (t1 - t0))
    finally:
        _kill(procs)


class MissionFigures(NamedTuple):
    code: int
    phase: str
    coverage_status: float | None
    coverage_paths: float | None
    lost: list[str]
    seconds: float


def full_mission(robots: int, time_scale: float, logdir: Path) -> MissionFigures:
    """Figure 4: ``start field-120 --robots N --fleet --log``; then ``log info`` of the log."""
    from executive.log_tools import log_info, read_log

    mcap = logdir / "field-120-fleet.mcap"
    ep = f"tcp/127.0.0.1:{bus.free_port()}"
    t0 = time.monotonic()
    with open(logdir / "mission-start.log", "wb") as out:
        code = subprocess.run(_cli("start", FIELD, "--robots", str(robots), "--fleet", "--plain", "--time-scale", str(time_scale),
                                   "--listen", ep, "--log", str(mcap)), stdout=out, stderr=subprocess.STDOUT, cwd=ROOT,
                              timeout=600).returncode
    took = time.monotonic() - t0
    info = log_info(read_log(str(mcap)))
    return MissionFigures(code, info.phase, info.coverage_status, info.coverage_recomputed, list(info.lost), took)


PARTS = ("loss", "recorder", "mission")


def fleet_section(logdir: Path, *, loss_robots: int = 100, losses: int = 8, recorder_robots: int = 500,
                  recorder_seconds: float = 20.0, mission_robots: int = 50, parts: tuple[str, ...] = PARTS) -> None:
    """Print the four fleet figures of issue 12 and the machine (``parts``: a subset, to re-measure one)."""
    print(f"\nfleet figures (issue 12 pt 6) on {machine()}; logs in {logdir}", flush=True)
    lf = LossFigures([], [], [], float("nan"), float("nan"), 0, [], 0)
    rf = RecorderFigures(float("nan"), {}, {}, 0.0, float("nan"), float("nan"))
    mf = MissionFigures(-1, "not run", None, None, [], 0.0)
    if "loss" in parts:
        print(f"1-2. {loss_robots} agents (one fleet process) on field-120, {losses} simulated crashes:", flush=True)
        lf = loss_and_cpu(loss_robots, losses, 10.0, logdir)
    if "recorder" in parts:
        print(f"3. recorder, {recorder_robots} agents (one fleet process) x 10 Hz heartbeat and pose for {recorder_seconds:g} s:", flush=True)
        rf = recorder_load(recorder_robots, recorder_seconds, logdir)
    if "mission" in parts:
        print(f"4. field-120, {mission_robots} agents: start --fleet --log", flush=True)
        mf = full_mission(mission_robots, 40.0, logdir)
    lat = lf.latency_ms
    p95 = percentile(lat, 95, method="inclusive") if lat else float("nan")
    lost_msgs = {ch: rf.published.get(ch, 0) - rf.recorded.get(ch, 0) for ch in ("heartbeat", "pose")}
    st = lf.status_ms
    print(f"\nmachine: {machine()} (at the end)")
    print("\n| measure | target | measured |\n|---|---|---|")
    print(f"| loss -> every survivor on its new tour, p95, {loss_robots} robots on field-120 | <= 300 ms | "
          f"p95 {p95:.0f} ms, p50 {statistics.median(lat) if lat else float('nan'):.0f} ms, max {max(lat) if lat else float('nan'):.0f} ms "
          f"over {len(lat)} losses ({min(lf.survivors, default=0)}-{max(lf.survivors, default=0)} survivors; the supervisor's revision "
          f"p50 {statistics.median(lf.revision_ms) if lat else float('nan'):.0f} ms of it); {lf.false_losses} false losses |")
    print(f"| supervisor CPU, {loss_robots} robots at 10 Hz | <= 30% of a core | {lf.cpu_pct:.1f}% over {lf.cpu_window_s:.1f} s |")
    print(f"| recorder, {recorder_robots} robots x 10 Hz heartbeat and pose | zero loss | "
          + ", ".join(f"{ch} {rf.recorded.get(ch, 0)}/{rf.published.get(ch, 0)} recorded (lost {lost_msgs[ch]})" for ch in ("heartbeat", "pose"))
          + f"; heartbeats {rf.hz:.1f} Hz per robot (median); recorder CPU {rf.recorder_cpu_pct:.0f}%, fleet CPU {rf.fleet_cpu_pct:.0f}% |")
    cov = f"{mf.coverage_paths:.1%}" if mf.coverage_paths is not None else "n/a"
    print(f"| a full field-120 mission with {mission_robots} robots | completes at 100% coverage | "
          f"{mf.phase} (start exit {mf.code}) in {mf.seconds:.0f} s; planner.coverage of the recorded paths {cov}; lost {mf.lost or 'none'} |")
    if st:
        print(f"status during the losses: {len(st)} answered, p95 {percentile(st, 95, method='inclusive'):.0f} ms, "
              f"max {max(st):.0f} ms, {lf.status_unanswered} unanswered within 5 s (target: within 1 s while the supervisor plans)")
