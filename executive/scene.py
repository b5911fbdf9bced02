"""Foxglove scene of a mission, as JSON-ready dicts in the official schemas (issue 6).

Pure functions from planner values to ``foxglove.SceneUpdate``, ``foxglove.Log``
and ``foxglove.FrameTransform`` messages, all in frame :data:`FRAME` (``map``).
The site shows what Section II-III of Williams & Burdick (ICRA 2006) define:
the objects, their S_min and S_max offset curves, the required edges E_R and
the connectivity edges E_C; the plan shows each robot's tour (Section IV) and
is replaced at every revision (Section V).

The official schemas require every field (empty arrays included) and JSON has
no NaN: every number goes through :func:`_num`, which turns a non-finite value
into 0.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import shapely

from planner.geometry import offset_ring
from planner.graph import InspectionGraph
from planner.mission import SiteObject
from planner.schema import robot_order
from planner.shapes import shape_of

__all__ = [
    "FRAME",
    "ROOT_FRAME",
    "PALETTE",
    "LOG_DEBUG",
    "LOG_INFO",
    "LOG_WARNING",
    "LOG_ERROR",
    "RobotView",
    "robot_colour",
    "timestamp",
    "site_update",
    "plan_update",
    "robots_update",
    "log_message",
    "frame_transform",
    "site_scale",
]

FRAME = "map"
"""Frame of every scene entity (choose it in the 3D panel)."""
ROOT_FRAME = "world"
"""Parent of ``map`` in the one identity FrameTransform the recorder writes."""

LOG_DEBUG, LOG_INFO, LOG_WARNING, LOG_ERROR = 1, 2, 3, 4

PALETTE: tuple[tuple[float, float, float], ...] = (
    (0.122, 0.467, 0.706),
    (1.000, 0.498, 0.055),
    (0.173, 0.627, 0.173),
    (0.839, 0.153, 0.157),
    (0.580, 0.404, 0.741),
    (0.549, 0.337, 0.294),
    (0.890, 0.467, 0.761),
    (0.498, 0.498, 0.498),
    (0.737, 0.741, 0.133),
    (0.090, 0.745, 0.812),
)
"""Robot colours (matplotlib tab10), shared with ``log plot``."""

_IDENTITY = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}


class RobotView:
    """What the robots layer draws for one robot."""

    __slots__ = ("robot", "x", "y", "heading", "state", "trail", "lost")

    def __init__(self, robot: str, x: float, y: float, heading: float = 0.0, state: str = "",
                 trail: Sequence[tuple[float, float]] = (), lost: bool = False) -> None:
        self.robot, self.x, self.y, self.heading = robot, x, y, heading
        self.state, self.trail, self.lost = state, tuple(trail), lost


def _num(v: Any) -> float:
    f = float(v)
    return f if math.isfinite(f) else 0.0


def robot_colour(robot: str) -> tuple[float, float, float]:
    """Stable colour of a robot id: ``r<N>`` gets palette entry N-1, others a hash."""
    digits = "".join(ch for ch in robot if ch.isdigit())
    if robot[:1].isalpha() and digits and robot.rstrip("0123456789") + digits == robot:
        idx = int(digits) - 1
    else:
        idx = zlib.crc32(robot.encode())
    return PALETTE[idx % len(PALETTE)]


def timestamp(t_ns: int) -> dict[str, int]:
    """foxglove Timestamp of nanoseconds since the epoch."""
    t_ns = max(0, int(t_ns))
    return {"sec": t_ns // 1_000_000_000, "nsec": t_ns % 1_000_000_000}


def _colour(rgb: Sequence[float], a: float = 1.0) -> dict[str, float]:
    return {"r": _num(rgb[0]), "g": _num(rgb[1]), "b": _num(rgb[2]), "a": _num(a)}


def _point(x: float, y: float, z: float = 0.0) -> dict[str, float]:
    return {"x": _num(x), "y": _num(y), "z": _num(z)}


def _pose(x: float = 0.0, y: float = 0.0, z: float = 0.0, yaw: float = 0.0) -> dict[str, Any]:
    yaw = _num(yaw)
    return {"position": _point(x, y, z),
            "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2.0), "w": math.cos(yaw / 2.0)}}


def _line(points: Iterable[Sequence[float]], rgb: Sequence[float], alpha: float, thickness: float,
          kind: int = 0, z: float = 0.0) -> dict[str, Any]:
    """LinePrimitive: kind 0 line strip, 1 line loop, 2 line list."""
    return {"type": kind, "pose": _pose(), "thickness": _num(thickness), "scale_invariant": False,
            "points": [_point(p[0], p[1], z) for p in points], "color": _colour(rgb, alpha),
            "colors": [], "indices": []}


def _text(x: float, y: float, text: str, size: float, rgb: Sequence[float] = (0.1, 0.1, 0.1)) -> dict[str, Any]:
    return {"pose": _pose(x, y, 0.5), "billboard": True, "font_size": _num(size), "scale_invariant": False,
            "color": _colour(rgb, 1.0), "text": text}


def _entity(t_ns: int, ident: str, *, lines: list | None = None, triangles: list | None = None,
            texts: list | None = None, spheres: list | None = None, arrows: list | None = None,
            cubes: list | None = None, metadata: Mapping[str, str] | None = None) -> dict[str, Any]:
    return {
        "timestamp": timestamp(t_ns), "frame_id": FRAME, "id": ident,
        "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": False,
        "metadata": [{"key": str(k), "value": str(v)} for k, v in (metadata or {}).items()],
        "arrows": arrows or [], "cubes": cubes or [], "spheres": spheres or [], "cylinders": [],
        "lines": lines or [], "triangles": triangles or [], "texts": texts or [], "models": [],
    }


def _triangles(poly: shapely.Polygon, rgb: Sequence[float], alpha: float) -> dict[str, Any]:
    """Filled polygon as a TriangleListPrimitive (constrained Delaunay keeps it inside)."""
    try:
        tris = shapely.constrained_delaunay_triangles(poly)
        parts = [list(g.exterior.coords)[:3] for g in tris.geoms]
    except (AttributeError, shapely.errors.GEOSException):
        ring = list(poly.exterior.coords)[:-1]
        parts = [[ring[0], ring[i], ring[i + 1]] for i in range(1, len(ring) - 1)]
    pts = [_point(x, y) for tri in parts for (x, y) in tri]
    return {"pose": _pose(), "points": pts, "color": _colour(rgb, alpha), "colors": [], "indices": []}


def site_scale(objects: Sequence[SiteObject], graph: InspectionGraph | None = None) -> float:
    """A length for line widths and text: 1/100 of the site's larger extent (>= 0.01)."""
    xs: list[float] = []
    ys: list[float] = []
    for o in objects:
        b = shape_of(o).bounds
        xs += [b[0], b[2]]
        ys += [b[1], b[3]]
    if graph is not None:
        xs += [v.x for v in graph.vertices]
        ys += [v.y for v in graph.vertices]
    if not xs:
        return 1.0
    return max(0.01, max(max(xs) - min(xs), max(ys) - min(ys)) / 100.0)


_OBJECT_RGB = (0.45, 0.42, 0.38)
_SMIN_RGB = (0.85, 0.2, 0.15)
_SMAX_RGB = (0.2, 0.55, 0.85)
_REQUIRED_RGB = (0.1, 0.1, 0.1)
_CONNECT_RGB = (0.5, 0.5, 0.5)


def site_update(t_ns: int, objects: Sequence[SiteObject], r_min: float | None, r_max: float | None,
                graph: InspectionGraph | None = None, depot: tuple[float, float] | None = None) -> dict[str, Any]:
    """``/scene/site``: filled objects with labels, S_min and S_max curves (when the
    sensor band is known), required edges, faint connectivity edges, and the depot."""
    scale = site_scale(objects, graph)
    entities = []
    for o in objects:
        poly = shape_of(o)
        c = poly.centroid
        entities.append(_entity(t_ns, f"object/{o.id}", triangles=[_triangles(poly, _OBJECT_RGB, 0.85)],
                                texts=[_text(c.x, c.y, o.id, 1.5 * scale)], metadata={"object": o.id}))
        curves = []
        if r_min is not None:
            curves.append(_line(offset_ring(poly, r_min), _SMIN_RGB, 0.9, 0.25 * scale, kind=1))
        if r_max is not None:
            curves.append(_line(offset_ring(poly, r_max), _SMAX_RGB, 0.6, 0.2 * scale, kind=1))
        if curves:
            entities.append(_entity(t_ns, f"band/{o.id}", lines=curves,
                                    metadata={"object": o.id, "r_min": str(r_min), "r_max": str(r_max)}))
    if graph is not None:
        required = [_line(e.waypoints, _REQUIRED_RGB, 0.9, 0.35 * scale, z=0.02)
                    for e in graph.edges if e.required and len(e.waypoints) >= 2]
        entities.append(_entity(t_ns, "edges/required", lines=required,
                                metadata={"count": str(len(required))}))
        pairs: list[Sequence[float]] = []
        for e in graph.edges:
            if not e.required:
                for a, b in zip(e.waypoints, e.waypoints[1:]):
                    pairs += [a, b]
        n_conn = sum(1 for e in graph.edges if not e.required)
        entities.append(_entity(t_ns, "edges/connectivity",
                                lines=[_line(pairs, _CONNECT_RGB, 0.12, 0.08 * scale, kind=2, z=-0.02)] if pairs else [],
                                metadata={"count": str(n_conn)}))
        if depot is None and 0 <= graph.depot < len(graph.vertices):
            v = graph.vertices[graph.depot]
            depot = (v.x, v.y)
    if depot is not None:
        size = 2.0 * scale
        entities.append(_entity(t_ns, "depot", cubes=[{"pose": _pose(depot[0], depot[1], 0.0),
                                                      "size": _point(size, size, size),
                                                      "color": _colour((0.1, 0.6, 0.2), 1.0)}],
                                texts=[_text(depot[0], depot[1] - 2.0 * scale, "depot", 1.5 * scale)]))
    return {"deletions": [], "entities": entities}


def plan_update(t_ns: int, tours: Mapping[str, tuple[int, Sequence[Sequence[float]], float]],
                removed: Iterable[str] = (), scale: float = 1.0) -> dict[str, Any]:
    """``/scene/plan``: entity ``tour/<robot>`` per robot, a line strip in the robot's
    colour; ``tours`` maps robot -> (plan_seq, waypoints, length).  Entities with the
    same id replace the previous tour; ``removed`` robots' tours are deleted."""
    entities = []
    for robot, (plan_seq, waypoints, length) in sorted(tours.items(), key=lambda kv: robot_order(kv[0])):
        rgb = robot_colour(robot)
        lines = [_line(waypoints, rgb, 0.9, 0.4 * scale, z=0.05)] if len(waypoints) >= 2 else []
        texts = [_text(waypoints[0][0], waypoints[0][1] + 2.0 * scale, f"{robot} plan {plan_seq}", 1.2 * scale, rgb)] \
            if waypoints else []
        entities.append(_entity(t_ns, f"tour/{robot}", lines=lines, texts=texts,
                                metadata={"robot": robot, "plan_seq": str(plan_seq), "length": f"{_num(length):.3f}"}))
    deletions = [{"timestamp": timestamp(t_ns), "type": 0, "id": f"tour/{r}"} for r in sorted(set(removed))]
    return {"deletions": deletions, "entities": entities}


def robots_update(t_ns: int, robots: Iterable[RobotView], scale: float = 1.0) -> dict[str, Any]:
    """``/scene/robots``: a sphere, a heading arrow, a label and a short trail per robot
    (grey once the robot is lost)."""
    entities = []
    for rv in robots:
        rgb = (0.55, 0.55, 0.55) if rv.lost else robot_colour(rv.robot)
        size = 2.5 * scale
        label = f"{rv.robot} {'lost' if rv.lost else rv.state}".strip()
        trail = [_line(list(rv.trail) + [(rv.x, rv.y)], rgb, 0.5, 0.3 * scale, z=0.1)] if rv.trail else []
        entities.append(_entity(
            t_ns, f"robot/{rv.robot}",
            spheres=[{"pose": _pose(rv.x, rv.y, size / 2.0), "size": _point(size, size, size), "color": _colour(rgb, 1.0)}],
            arrows=[{"pose": _pose(rv.x, rv.y, size / 2.0, rv.heading), "shaft_length": 2.0 * scale,
                     "shaft_diameter": 0.5 * scale, "head_length": 1.2 * scale, "head_diameter": 1.2 * scale,
                     "color": _colour(rgb, 1.0)}],
            lines=trail,
            texts=[_text(rv.x, rv.y + 2.5 * scale, label, 1.2 * scale, rgb)],
            metadata={"robot": rv.robot, "state": rv.state, "lost": str(rv.lost).lower()}))
    return {"deletions": [], "entities": entities}


def log_message(t_ns: int, level: int, message: str, name: str) -> dict[str, Any]:
    """foxglove.Log (``/events``)."""
    return {"timestamp": timestamp(t_ns), "level": int(level), "message": message, "name": name,
            "file": "", "line": 0}


def frame_transform(t_ns: int, parent: str = ROOT_FRAME, child: str = FRAME) -> dict[str, Any]:
    """Identity foxglove.FrameTransform ``parent`` -> ``child``."""
    return {"timestamp": timestamp(t_ns), "parent_frame_id": parent, "child_frame_id": child,
            "translation": _point(0.0, 0.0, 0.0), "rotation": dict(_IDENTITY)}
