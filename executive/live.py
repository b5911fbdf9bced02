"""The live view of ``start`` and ``status``: a rich table of the mission state, or plain lines."""

from __future__ import annotations

from rich.console import Group
from rich.table import Table
from rich.text import Text

from executive.messages import MissionEvent, MissionStatus

__all__ = ["status_table", "render", "event_line", "summary_lines"]


def status_table(st: MissionStatus) -> Table:
    t = Table(title=f"{st.mission}: {st.phase}  coverage {100 * st.coverage:.1f}%  ({st.inspected}/{st.required} edges)  plan_seq {st.plan_seq}  {st.elapsed:.1f} s")
    for col in ("robot", "state", "alive", "edge", "remaining", "left", "done", "plan_seq"):
        t.add_column(col, justify="right" if col not in ("robot", "state") else "left")
    for r in st.robots:
        t.add_row(r.robot, r.state, "yes" if r.alive else "no", str(r.edge) if r.edge >= 0 else "-", f"{r.remaining:.1f}", str(r.assigned), str(r.done), str(r.plan_seq))
    return t


def render(st: MissionStatus | None, events: list[str]):
    parts = []
    if st is not None:
        parts.append(status_table(st))
        if st.dropped:
            parts.append(Text("dropped: " + ", ".join(f"{k} {v}" for k, v in sorted(st.dropped.items())), style="yellow"))
    else:
        parts.append(Text("waiting for the supervisor..."))
    parts.extend(Text(e) for e in events[-8:])
    return Group(*parts)


def event_line(ev: MissionEvent, t0: float) -> str:
    who = f" {ev.robot}" if ev.robot else ""
    extra = f" [{', '.join(ev.robots)}]" if ev.robots and ev.kind in ("spawn", "planned") else ""
    detail = f": {ev.detail}" if ev.detail else ""
    return f"[{max(0.0, ev.stamp - t0):7.2f}s] {ev.kind}{who}{detail}{extra}"


def summary_lines(st: MissionStatus | None) -> list[str]:
    if st is None:
        return ["no status was received from the supervisor"]
    lines = [
        f"mission {st.mission}: {st.phase} after {st.elapsed:.1f} s; coverage {100 * st.coverage:.1f}% ({st.inspected}/{st.required} required edges); plan_seq {st.plan_seq}",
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
