"""A Mission as TOML text, the mission file format of Section II (``planner.mission``).

``dumps`` writes floats with ``repr`` (the shortest text that reads back as
the same double), so ``planner.mission.loads(dumps(m)) == m`` for every valid
mission.  Strings are written as JSON strings, which are valid TOML basic
strings (same escapes).
"""

from __future__ import annotations

import json

from planner.mission import Mission

__all__ = ["dumps"]


def _num(x: float) -> str:
    return repr(float(x))


def _pt(p: tuple[float, float]) -> str:
    return f"[{_num(p[0])}, {_num(p[1])}]"


def dumps(mission: Mission, comment: str = "") -> str:
    """The mission as a TOML document, ``comment`` (lines) as a ``#`` header."""
    lines = [f"# {ln}".rstrip() for ln in comment.splitlines()]
    s, t = mission.sensor, mission.team
    lines += [
        f"name = {json.dumps(mission.name)}",
        "",
        "[sensor]",
        f"r_min = {_num(s.r_min)}",
        f"r_max = {_num(s.r_max)}",
        "",
        "[depot]",
        f"position = {_pt(mission.depot.position)}",
        "",
        "[team]",
        f"robots = {t.robots}",
        f"speed = {_num(t.speed)}",
    ]
    for o in mission.objects:
        lines += ["", "[[objects]]", f"id = {json.dumps(o.id)}"]
        if o.circle is not None:
            lines.append(f"circle = {{ center = {_pt(o.circle.center)}, radius = {_num(o.circle.radius)} }}")
        elif o.ellipse is not None:
            e = o.ellipse
            lines.append(f"ellipse = {{ center = {_pt(e.center)}, axes = {_pt(e.axes)}, angle = {_num(e.angle)} }}")
        else:
            lines.append(f"polygon = [{', '.join(_pt(p) for p in o.polygon or [])}]")
    return "\n".join(lines) + "\n"
