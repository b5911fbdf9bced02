"""Object avoidance after a graph change (add-object, beyond the paper): the walk a robot keeps
never enters an object, and it joins the new graph by a clear straight segment (as
``planner.simulate`` and the mission core's add-object)."""

from __future__ import annotations

from agents.legs import Leg, polyline_length
from planner.shapes import enters

__all__ = ["clear_of_objects", "free_start"]


def clear_of_objects(here, cur: Leg | None, wp_i: int, shapes) -> tuple[list[Leg], str]:
    """The committed walk from ``here`` on leg ``cur`` (heading for waypoint ``wp_i``): the rest of
    the leg if it is clear, else back along what was driven, else nothing (stop where it is).
    Returns ``(legs, note)``; the legs are old-graph walks (no edge id, nothing credited)."""
    if cur is None:
        return [], ""
    rest = [tuple(here)] + [tuple(p) for p in cur.points[wp_i:]]
    back = [tuple(here)] + [tuple(p) for p in reversed(cur.points[:wp_i])]
    if not enters(rest, shapes):
        pts, note = rest, ""
    elif len(back) >= 2 and not enters(back, shapes):
        pts, note = back, f"a new object blocks edge {cur.edge}: turning back"
    else:
        return [], f"a new object blocks edge {cur.edge} both ways: stopping here"
    if len(pts) < 2:
        return [], note
    return [Leg(-1, -1, -1, pts, polyline_length(pts), False, -1)], note


def free_start(graph, point, start_vertex: int, shapes) -> tuple[int, str]:
    """``start_vertex`` if the straight bridge to it is clear of every object, else the nearest
    vertex that is (``planner.revision.nearest_free_vertex``).  Returns ``(vertex, note)``."""
    from planner.revision import nearest_free_vertex

    sv = graph.vertices[start_vertex]
    if shapes and enters([tuple(point), (sv.x, sv.y)], shapes):
        v = nearest_free_vertex(graph, tuple(point), shapes)
        if v is not None:
            return v, ""
        return start_vertex, f"no vertex reachable in a straight line from {tuple(point)}"
    return start_vertex, ""
