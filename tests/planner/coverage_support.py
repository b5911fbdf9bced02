"""Coverage queries only the tests use, built on the public API of planner.coverage.

Boundary points and samples checked against the inspected intervals, and "does
one path set inspect what another would" (Section II's sensor model; Section V
compares what was driven with what a rebuilt graph needs).  They were part of
planner.coverage; nothing outside tests/ calls them.
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from planner.coverage import DEFAULT_TOLERANCE, inspected_intervals, inspected_intervals_each, interval_shortfall
from planner.errors import PlannerError
from planner.mission import Sensor, SiteObject
from planner.projection import ConvexBoundary, prepare_objects

__all__ = ["inspected_at", "boundary_samples", "covered_mask", "covered_fraction", "already_inspected"]

Point = tuple[float, float]


def inspected_at(
    objects: Sequence[SiteObject],
    sensor: Sensor,
    paths: Sequence[Sequence[Point]],
    points: Mapping[str, Sequence[Point]],
    *,
    spacing: float | None = None,
    tolerance: float = DEFAULT_TOLERANCE,
) -> dict[str, np.ndarray]:
    """Per id in ``points``, whether each given boundary point (projected onto the
    object's boundary) is inspected.  PlannerError for an id that is not an object."""
    objs = prepare_objects(objects)
    index = {o.id: i for i, o in enumerate(objs)}
    for oid in points:
        if oid not in index:
            raise PlannerError(f"inspected_at: no object with id {oid!r}")
    arcs = inspected_intervals(objects, sensor, paths, spacing=spacing, tolerance=tolerance)
    out: dict[str, np.ndarray] = {}
    for oid, pts in points.items():
        obj = objs[index[oid]]
        X = np.asarray(pts, dtype=float).reshape(-1, 2)
        out[oid] = _in_intervals(obj, X, arcs[oid])
    return out


def _in_intervals(obj: ConvexBoundary, X: np.ndarray, iv: list[tuple[float, float]]) -> np.ndarray:
    if not len(X):
        return np.zeros(0, dtype=bool)
    _, s, _ = obj.project(X)  # the nearest boundary point, inside or out
    eps = 1e-9 * obj.perimeter
    hit = np.zeros(len(X), dtype=bool)
    L = obj.perimeter
    for a, b in iv:
        hit |= (s >= a - eps) & (s <= b + eps)
        if a <= eps:
            hit |= s >= L - eps
        if b >= L - eps:
            hit |= s <= eps
    return hit


def _samples(obj: ConvexBoundary, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Midpoints of boundary pieces of length <= spacing, with their arc positions."""
    n = np.maximum(1, np.ceil(obj.L / spacing).astype(int))
    edge = np.repeat(np.arange(len(obj.L)), n)
    first = np.concatenate([[0], np.cumsum(n)[:-1]])
    k = np.arange(len(edge)) - np.repeat(first, n)
    t = (k + 0.5) / n[edge]
    X = obj.V[edge] + t[:, None] * obj.E[edge]
    s = obj.cum[edge] + t * obj.L[edge]
    return X, s


def _sample_spacing(obj: ConvexBoundary, r_min: float, spacing: float | None) -> float:
    if spacing is None:
        return min(r_min / 4.0, obj.perimeter / 400.0)
    return spacing


def boundary_samples(
    objects: Sequence[SiteObject], sensor: Sensor, *, spacing: float | None = None
) -> list[np.ndarray]:
    """The boundary sample points of :func:`covered_mask`, per object (n x 2 arrays):
    midpoints of pieces of each edge no longer than ``spacing`` (default
    ``min(r_min / 4, perimeter / 400)``), so masks of different paths compare sample by sample."""
    inspected_intervals(objects, sensor, [], spacing=spacing)  # the oracle's checks of sensor, objects, spacing
    r_min = float(sensor.r_min)
    return [_samples(o, _sample_spacing(o, r_min, spacing))[0] for o in prepare_objects(objects)]


def covered_mask(
    objects: Sequence[SiteObject],
    sensor: Sensor,
    paths: Sequence[Sequence[Point]],
    *,
    spacing: float | None = None,
    tolerance: float = DEFAULT_TOLERANCE,
) -> list[np.ndarray]:
    """Per object, whether each of its :func:`boundary_samples` (``spacing`` apart) is inspected by ``paths``."""
    if spacing is not None:
        inspected_intervals(objects, sensor, [], spacing=spacing, tolerance=tolerance)  # checks spacing
    arcs = inspected_intervals(objects, sensor, paths, tolerance=tolerance)
    r_min = float(sensor.r_min)
    out = []
    for obj in prepare_objects(objects):
        _, s = _samples(obj, _sample_spacing(obj, r_min, spacing))
        hit = np.zeros(len(s), dtype=bool)
        for a, b in arcs[obj.id]:
            hit |= (s >= a) & (s <= b)
        out.append(hit)
    return out


def _missing(objs: list[ConvexBoundary], mine: dict, have: dict, gap: float) -> tuple[float, float]:
    """Length inspected by ``mine``, and the part of it not inspected by ``have`` (pieces > gap)."""
    need = missing = 0.0
    for obj in objs:
        n, x = interval_shortfall(mine[obj.id], have[obj.id], obj.perimeter, gap)
        need += n
        missing += x
    return need, missing


def covered_fraction(
    objects: Sequence[SiteObject],
    sensor: Sensor,
    paths: Sequence[Sequence[Point]],
    target: Sequence[Sequence[Point]],
    *,
    spacing: float | None = None,
    tolerance: float = DEFAULT_TOLERANCE,
) -> float:
    """Percentage of the boundary inspected by ``target`` that ``paths`` also inspect
    (pieces up to ``2 * tolerance * r_min`` ignored; 100.0 when ``target`` inspects nothing)."""
    have, mine = inspected_intervals_each(objects, sensor, [paths, target], spacing=spacing, tolerance=tolerance)
    need, missing = _missing(prepare_objects(objects), mine, have, 2.0 * tolerance * float(sensor.r_min))
    if need <= 0.0:
        return 100.0
    return max(0.0, 100.0 * (1.0 - missing / need))


def already_inspected(
    objects: Sequence[SiteObject],
    sensor: Sensor,
    paths: Sequence[Sequence[Point]],
    targets: Sequence[Sequence[Point]],
    *,
    spacing: float | None = None,
    tolerance: float = DEFAULT_TOLERANCE,
) -> list[bool]:
    """For each target polyline, whether ``paths`` already inspect all it would inspect
    (a target that inspects nothing counts as done)."""
    have, *mine = inspected_intervals_each(objects, sensor, [paths, *[[t] for t in targets]],
                                           spacing=spacing, tolerance=tolerance)
    objs = prepare_objects(objects)
    gap = 2.0 * tolerance * float(sensor.r_min)
    return [_missing(objs, m, have, gap)[1] <= 0.0 for m in mine]
