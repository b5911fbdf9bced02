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
The measurement harness is benchmarks/executive.py's ``latency`` / ``supervisor_cpu``;
this module only builds each mode's arguments (endpoint, credentials, per-role configs).
Needs the CLI integration (``--credentials``); exits 2 without it.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import zenoh  # noqa: E402

from benchmarks import executive as harness  # noqa: E402
from executive import bus, security  # noqa: E402

__all__ = ["secure_vs_plain", "latency", "supervisor_cpu"]


class _Mode:
    """One mode's endpoint, credentials (secure) and the config of each role."""

    def __init__(self, mission: str, robots: int, secure: bool, logdir: Path) -> None:
        from planner.mission import load

        self.ep = f"tcp/127.0.0.1:{bus.free_port()}"
        self.tag = "secure" if secure else "plain"
        self.creds: Path | None = None
        if secure:
            self.creds = logdir / f"creds-{time.monotonic_ns()}"
            security.generate(load(mission).name, robots, self.creds, listen=[self.ep], connect=[self.ep])

    def args(self, name: str | None = None) -> list[str]:
        return ["--credentials", str(self.creds)] if self.creds else []

    def config(self, role: str) -> zenoh.Config:
        return security.config_for(role, self.creds) if self.creds else bus.client_config([self.ep])

    def operator_config(self) -> str | None:
        return str(self.creds / f"{security.ROLE_OPERATOR}.json5") if self.creds else None


def latency(mission: str, trials: int, robots: int, time_scale: float, logdir: Path, *, secure: bool) -> list[float]:
    """Loss event -> every survivor driving its new tour, ms, one value per trial (harness.latency)."""
    mode = _Mode(mission, robots + trials, secure, logdir)
    return harness.latency(mission, trials, robots, time_scale, logdir, endpoint=mode.ep, supervisor_args=mode.args(),
                           agent_args=mode.args, watch_conf=lambda: mode.config(security.ROLE_OPERATOR), tag=mode.tag,
                           verbose=False, partial_on_timeout=True)


def supervisor_cpu(mission: str, n_agents: int, seconds: float, logdir: Path, *, secure: bool) -> tuple[float, int]:
    """Supervisor CPU (% of one core) and false losses with ``n_agents`` simulated agents, one
    session each (harness.supervisor_cpu)."""
    mode = _Mode(mission, n_agents, secure, logdir)
    f = harness.supervisor_cpu(mission, n_agents, seconds, logdir, endpoint=mode.ep, supervisor_args=mode.args(),
                               watch_conf=lambda: mode.config(security.ROLE_OPERATOR), agent_conf=mode.config,
                               operator_config=mode.operator_config(), tag=mode.tag, verbose=False)
    return f.pct, f.false_losses


def secure_vs_plain(mission: str, *, trials: int = 20, robots: int = 3, time_scale: float = 2.0,
                    agents: int = 50, seconds: float = 15.0, logdir: Path | None = None) -> dict:
    """Both modes in one run: {"plain"|"secure": {"latency_ms": [...], "p50", "p95", "cpu_pct", "false_losses"}}."""
    logdir = Path(logdir or tempfile.mkdtemp(prefix="bcov-bench-secure-"))
    logdir.mkdir(parents=True, exist_ok=True)
    figures: dict = {}
    for secure in (False, True):
        tag = "secure" if secure else "plain"
        lat = latency(mission, trials, robots, time_scale, logdir, secure=secure) if trials > 0 else []
        cpu, false_losses = supervisor_cpu(mission, agents, seconds, logdir, secure=secure) if agents > 0 else (float("nan"), 0)
        figures[tag] = {"latency_ms": lat, "p50": statistics.median(lat) if lat else float("nan"),
                        "p95": harness.percentile(lat, 95), "cpu_pct": cpu, "false_losses": false_losses}
        print(f"[{tag:6s}] loss -> survivors driving new tours: p50 {figures[tag]['p50']:.1f} ms, "
              f"p95 {figures[tag]['p95']:.1f} ms over {len(lat)} trials; supervisor CPU with {agents} agents "
              f"{cpu:.1f}% of one core ({false_losses} false losses)", flush=True)
    return figures


def main() -> int:
    args = harness.arguments(__doc__.splitlines()[0], seconds=15.0).parse_args()
    probe = subprocess.run(harness._cli("agent", "--help"), capture_output=True, text=True, cwd=ROOT)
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
