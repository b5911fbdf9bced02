"""The live view of ``start`` and ``status``: a rich table of the mission state, or plain lines.

Human output gives coverage in percent; the JSON forms (``status --json``) keep
the wire's fraction (``MissionStatus.coverage`` in [0, 1]).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from rich.console import Group
from rich.progress_bar import ProgressBar
from rich.table import Table
from rich.text import Text

from executive.messages import MissionEvent, MissionStatus, RobotStatus

__all__ = ["status_table", "render", "event_line", "summary_lines", "eta_seconds", "LiveState"]

_GONE = ("lost", "removed", "stood_down")
"""Robot states whose row ``start``'s view freezes at the last values seen while it was with the team."""
_EVENTS_SHOWN = 8


def eta_seconds(st: MissionStatus, speed: float) -> float | None:
    """Wall seconds until the last live robot ends its tour: the longest remaining tour
    length over ``speed`` (mission length units per wall second: the team's speed
    times the time scale).  None when no robot is driving or the speed is unknown."""
    if speed <= 0 or st.phase in ("paused", "finished", "aborted", "failed"):
        return None
    driving = [r.remaining for r in st.robots if r.alive and r.state not in (*_GONE, "left", "home")]
    return max(driving) / speed if driving else None


def _pct(st: MissionStatus) -> str:
    return f"{100 * st.coverage:.1f}%"


def status_table(st: MissionStatus, *, speed: float | None = None, frozen: dict[str, RobotStatus] | None = None) -> Table:
    """The mission state as a table; with ``speed`` (length units per wall second) the ETA;
    ``frozen`` rows (a lost robot's last values) replace the status's own."""
    eta = eta_seconds(st, speed) if speed else None
    eta_text = f"  ETA {eta:.1f} s" if eta is not None else ""
    t = Table(title=f"{st.mission}: {st.phase}  coverage {_pct(st)} ({st.inspected}/{st.required} edges)  "
                    f"mission time {st.elapsed:.1f} s{eta_text}  plan_seq {st.plan_seq}")
    for col in ("robot", "state", "alive", "edge", "remaining", "edges left", "edges done", "plan_seq"):
        t.add_column(col, justify="right" if col not in ("robot", "state") else "left")
    frozen = frozen or {}
    for live in st.robots:
        r = frozen.get(live.robot, live)
        gone = live.state in _GONE
        state = f"{live.state.upper()} (frozen)" if gone and live.robot in frozen else live.state
        style = "bold red" if gone else "dim" if live.state == "left" else None
        t.add_row(r.robot, state, "yes" if live.alive else "no", str(r.edge) if r.edge >= 0 else "-", f"{r.remaining:.1f}",
                  str(r.assigned), str(r.done), str(r.plan_seq), style=style)
    return t


def _progress(st: MissionStatus) -> Table:
    bar = Table.grid(padding=(0, 1))
    bar.add_row(Text("inspected"), ProgressBar(total=max(st.required, 1), completed=st.inspected if st.required else 1, width=40),
                Text(f"{_pct(st)}  ({st.inspected}/{st.required} required edges)"))
    return bar


def render(st: MissionStatus | None, events: list[str], *, speed: float | None = None,
           frozen: dict[str, RobotStatus] | None = None):
    parts = []
    if st is not None:
        parts += [status_table(st, speed=speed, frozen=frozen), _progress(st)]
        if st.dropped:
            parts.append(Text("dropped: " + ", ".join(f"{k} {v}" for k, v in sorted(st.dropped.items())), style="yellow"))
    else:
        parts.append(Text("waiting for the supervisor's first status..."))
    for e in events[-_EVENTS_SHOWN:]:
        style = "bold red" if " lost " in f"{e} " else "cyan" if " left " in f"{e} " else None
        parts.append(Text(e, style=style))
    return Group(*parts)


@dataclass
class LiveState:
    """What ``start``'s live view shows: the last status, the event lines, and the
    frozen row of each robot that was lost (its values when it was last with the team)."""

    speed: float | None = None
    """Length units per wall second (team speed x time scale), for the ETA."""
    status: MissionStatus | None = None
    events: list[str] = field(default_factory=list)
    frozen: dict[str, RobotStatus] = field(default_factory=dict)
    _last_live: dict[str, RobotStatus] = field(default_factory=dict)

    def update(self, st: MissionStatus) -> None:
        for r in st.robots:
            if r.state in _GONE:
                self.frozen.setdefault(r.robot, self._last_live.get(r.robot, r))
            else:
                self.frozen.pop(r.robot, None)
                self._last_live[r.robot] = r
        self.status = st

    def renderable(self):
        return render(self.status, self.events, speed=self.speed, frozen=self.frozen)


def event_line(ev: MissionEvent, t0: float) -> str:
    who = f" {ev.robot}" if ev.robot else ""
    extra = f" [{', '.join(ev.robots)}]" if ev.robots and ev.kind in ("spawn", "planned") else ""
    detail = f": {ev.detail}" if ev.detail else ""
    return f"[{max(0.0, ev.stamp - t0):7.2f}s] {ev.kind}{who}{detail}{extra}"


def summary_lines(st: MissionStatus | None) -> list[str]:
    if st is None:
        return ["no status was received from the supervisor"]
    lines = [
        f"mission {st.mission}: {st.phase} after {st.elapsed:.1f} s; coverage {_pct(st)} ({st.inspected}/{st.required} required edges); plan_seq {st.plan_seq}",
    ]
    if st.message:
        lines.append(st.message)
    if st.uninspected_objects:
        lines.append("uninspected objects: " + ", ".join(st.uninspected_objects))
    if st.ignored:
        lines.append("ignored objects: " + ", ".join(st.ignored))
    if st.dropped:
        lines.append("dropped messages: " + ", ".join(f"{k} {v}" for k, v in sorted(st.dropped.items())))
    return lines
