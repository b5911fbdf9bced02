"""Canonical shapes, mission builders and seeded random fields shared by every test.

Stable API (other test modules import it; add, do not change):

- Shape factories, each returning a ``SiteObject``:
  ``square(id, center, side)``, ``circle(id, center, radius)``,
  ``ellipse(id, center, axes, angle)``, ``triangle(id, center, size)``,
  ``regular_polygon(id, center, radius, n, rotation)``; ``translated(obj, dx, dy, id=None)``.
- Canonical objects ``UNIT_SQUARE`` (the polygon (0,0)-(1,0)-(1,1)-(0,1), away from the
  default depot only if translated), ``SQUARE``, ``CIRCLE``, ``ELLIPSE``, ``TRIANGLE``; the four
  placed ones, ``CANONICAL = [SQUARE, CIRCLE, ELLIPSE, TRIANGLE]``, form a valid mission together
  or in any subset with the ``mission_from`` defaults (depot (0, 0), r_min 5).
- ``mission_from(objects, r_min=5, r_max=25, depot=(0, 0), robots=3, speed=2.0, name="test",
  check=True) -> Mission``: validated with ``planner.mission.validate`` unless ``check=False``.
- ``random_mission(rng, n_objects, *, r_min=5.0, r_max=25.0, tight=False) -> Mission``: seeded
  random valid field of circles, ellipses and convex polygons; ``tight`` puts most objects
  2*r_min*(1.02..1.15) from a neighbour.  Always passes ``planner.mission.validate``.
- ``SHIPPED_MISSIONS``: sorted paths of ``missions/*.toml``, without the world files
  ``missions/*-world.toml`` (object files: ``start --world``), which are ``SHIPPED_WORLDS``.
- ``SHARED``: ``../shared`` beside the checkout (CARP instances, ``tools/validate_mcap.py``);
  ``shared_path(rel)`` returns ``SHARED / rel`` or skips the calling test when it is absent,
  ``needs_shared(rel)`` is the same as a decorator.  The one place tests locate ../shared.
- ``planned(name="sparse", k=3, method="paper") -> (mission, graph, net, sp, plan)``: a shipped
  mission with its graph, network, shortest paths and kRPP plan, built once per test session.
"""

from __future__ import annotations

import functools
import math
import random
import time
from pathlib import Path
from typing import Sequence

import numpy as np
import pytest
import shapely

from planner.mission import WORLD_SUFFIX, Circle, Depot, Ellipse, Mission, Point, Sensor, SiteObject, Team, mission_files, validate
from planner.shapes import shape_of

__all__ = [
    "ROOT",
    "SHIPPED_MISSIONS",
    "SHIPPED_WORLDS",
    "SHARED",
    "shared_path",
    "needs_shared",
    "SPACING_MARGIN",
    "UNIT_SQUARE",
    "SQUARE",
    "CIRCLE",
    "ELLIPSE",
    "TRIANGLE",
    "CANONICAL",
    "square",
    "circle",
    "ellipse",
    "triangle",
    "regular_polygon",
    "translated",
    "mission_from",
    "random_mission",
    "planned",
]

ROOT = Path(__file__).resolve().parent.parent
SHIPPED_MISSIONS: list[Path] = mission_files(ROOT / "missions")
SHIPPED_WORLDS: list[Path] = sorted((ROOT / "missions").glob(f"*{WORLD_SUFFIX}"))
SHARED = ROOT.parent / "shared"
"""The team's shared data beside the checkout; optional (README: the checks that need it skip)."""


def _shared_missing(rel: str) -> str:
    return f"../shared/{rel} is not beside the checkout ({SHARED / rel})"


def shared_path(rel: str) -> Path:
    """``SHARED / rel``; skips the calling test (with the reason) when it does not exist."""
    path = SHARED / rel
    if not path.exists():
        pytest.skip(_shared_missing(rel))
    return path


def needs_shared(rel: str) -> pytest.MarkDecorator:
    """Skip the decorated test when ``../shared/rel`` does not exist."""
    return pytest.mark.skipif(not (SHARED / rel).exists(), reason=_shared_missing(rel))

SPACING_MARGIN = 1.02
"""random_mission keeps gaps >= 2*r_min*SPACING_MARGIN (depot >= r_min*SPACING_MARGIN)."""


# ---- shape factories -------------------------------------------------------


def square(id: str, center: Point = (0.5, 0.5), side: float = 1.0) -> SiteObject:
    """Axis-aligned square, counter-clockwise."""
    cx, cy = center
    h = side / 2.0
    return SiteObject(id=id, polygon=[(cx - h, cy - h), (cx + h, cy - h), (cx + h, cy + h), (cx - h, cy + h)])


def circle(id: str, center: Point, radius: float) -> SiteObject:
    return SiteObject(id=id, circle=Circle(center=center, radius=radius))


def ellipse(id: str, center: Point, axes: tuple[float, float], angle: float = 0.0) -> SiteObject:
    return SiteObject(id=id, ellipse=Ellipse(center=center, axes=axes, angle=angle))


def triangle(id: str, center: Point, size: float) -> SiteObject:
    """Scalene triangle (not symmetric, so orientation bugs show) with its vertices within ``size`` of center."""
    cx, cy = center
    s = size
    return SiteObject(id=id, polygon=[(cx - s, cy - 0.6 * s), (cx + s, cy - 0.4 * s), (cx - 0.2 * s, cy + s)])


def regular_polygon(id: str, center: Point, radius: float, n: int, rotation: float = 0.0) -> SiteObject:
    """Regular n-gon inscribed in a circle of ``radius``; rotation in radians."""
    cx, cy = center
    pts = [
        (cx + radius * math.cos(rotation + 2 * math.pi * k / n), cy + radius * math.sin(rotation + 2 * math.pi * k / n))
        for k in range(n)
    ]
    return SiteObject(id=id, polygon=pts)


def translated(obj: SiteObject, dx: float, dy: float, id: str | None = None) -> SiteObject:
    """A copy of ``obj`` moved by (dx, dy), optionally renamed."""
    new_id = obj.id if id is None else id
    if obj.circle is not None:
        (x, y) = obj.circle.center
        return SiteObject(id=new_id, circle=Circle(center=(x + dx, y + dy), radius=obj.circle.radius))
    if obj.ellipse is not None:
        (x, y) = obj.ellipse.center
        e = obj.ellipse
        return SiteObject(id=new_id, ellipse=Ellipse(center=(x + dx, y + dy), axes=e.axes, angle=e.angle))
    assert obj.polygon is not None
    return SiteObject(id=new_id, polygon=[(x + dx, y + dy) for x, y in obj.polygon])


UNIT_SQUARE = square("unit-square", (0.5, 0.5), 1.0)
SQUARE = square("square", (30.0, 30.0), 20.0)
CIRCLE = circle("circle", (80.0, 30.0), 10.0)
ELLIPSE = ellipse("ellipse", (30.0, 80.0), (12.0, 6.0), 30.0)
TRIANGLE = triangle("triangle", (82.0, 78.0), 12.0)
CANONICAL: list[SiteObject] = [SQUARE, CIRCLE, ELLIPSE, TRIANGLE]


# ---- missions ----------------------------------------------------------------


def mission_from(
    objects: Sequence[SiteObject],
    r_min: float = 5.0,
    r_max: float = 25.0,
    depot: Point = (0.0, 0.0),
    robots: int = 3,
    *,
    speed: float = 2.0,
    name: str = "test",
    check: bool = True,
) -> Mission:
    """A Mission around ``objects``; validated by ``planner.mission.validate`` unless ``check=False``."""
    mission = Mission(
        name=name,
        sensor=Sensor(r_min=r_min, r_max=r_max),
        depot=Depot(position=depot),
        team=Team(robots=robots, speed=speed),
        objects=list(objects),
    )
    return validate(mission, f"<{name}>") if check else mission


def _random_shape(rng: random.Random, oid: str, kind: str, center: Point) -> SiteObject:
    cx, cy = center
    if kind == "circle":
        return circle(oid, center, rng.uniform(2.0, 12.0))
    if kind == "ellipse":
        a = rng.uniform(3.0, 14.0)
        b = a * rng.uniform(0.3, 1.0)
        return ellipse(oid, center, (a, b), rng.uniform(-180.0, 180.0))
    # Convex polygon: sorted angles on a circle (always convex), with a minimum
    # angular gap so no vertex is nearly collinear, then a stretch and a rotation.
    n = rng.randint(3, 8)
    while True:
        angles = sorted(rng.uniform(0.0, 2 * math.pi) for _ in range(n))
        gaps = [(angles[(k + 1) % n] - angles[k]) % (2 * math.pi) for k in range(n)]
        if min(gaps) > 0.25 and max(gaps) < math.pi - 0.1:
            break
    r = rng.uniform(3.0, 12.0)
    sx = rng.uniform(0.5, 1.0)
    rot = rng.uniform(0.0, 2 * math.pi)
    c, s = math.cos(rot), math.sin(rot)
    pts = []
    for t in angles:
        x, y = r * math.cos(t), r * sx * math.sin(t)
        pts.append((cx + c * x - s * y, cy + s * x + c * y))
    return SiteObject(id=oid, polygon=pts)


def random_mission(
    rng: random.Random,
    n_objects: int,
    *,
    r_min: float = 5.0,
    r_max: float = 25.0,
    tight: bool = False,
) -> Mission:
    """A seeded random valid mission: circles, ellipses and convex polygons.

    Rejection sampling keeps every gap >= 2*r_min*SPACING_MARGIN (measured on
    ``planner.shapes.shape_of``) and the depot (at (0, 0)) >= r_min*SPACING_MARGIN
    from every object.  With ``tight``, each object after the first is placed
    2*r_min*(1.02..1.15) from a random earlier one when possible, so spacing
    near the 2*r_min limit is exercised.  Uses only ``rng``.
    """
    if n_objects < 1:
        raise ValueError("n_objects must be >= 1")
    min_gap = 2.0 * r_min * SPACING_MARGIN
    depot_gap = r_min * SPACING_MARGIN
    side = max(60.0, 45.0 * math.sqrt(n_objects))
    depot = shapely.Point(0.0, 0.0)
    objects: list[SiteObject] = []
    geoms: list[shapely.Polygon] = []
    kinds = ("circle", "ellipse", "polygon")

    def fits(g: shapely.Polygon) -> bool:
        if g.distance(depot) < depot_gap:
            return False
        if not geoms:
            return True
        return bool(np.all(shapely.distance(np.asarray(geoms, dtype=object), g) >= min_gap))

    attempts = 0
    while len(objects) < n_objects:
        attempts += 1
        if attempts % 400 == 0:
            side *= 1.25  # crowded: give the sampler more room
        i = len(objects)
        kind = kinds[rng.randrange(3)]
        oid = f"{kind}-{i}"
        if tight and objects and rng.random() < 0.85:
            k = rng.randrange(len(objects))
            anchor = geoms[k]
            ax, ay = anchor.centroid.x, anchor.centroid.y
            th = rng.uniform(0.0, 2 * math.pi)
            ux, uy = math.cos(th), math.sin(th)
            proto = _random_shape(rng, oid, kind, (0.0, 0.0))
            proto_geom = shape_of(proto)
            target = 2.0 * r_min * rng.uniform(1.03, 1.15)

            def gap(t: float) -> float:
                # Translating the polygon is much cheaper than rebuilding it; the
                # final check below uses shape_of itself.
                offset = np.array([ax + t * ux, ay + t * uy])
                return anchor.distance(shapely.transform(proto_geom, lambda c: c + offset))

            lo, hi = 0.0, 10.0
            while gap(hi) < target and hi < 1e4:
                hi *= 2.0
            for _ in range(30):
                mid = 0.5 * (lo + hi)
                if gap(mid) < target:
                    lo = mid
                else:
                    hi = mid
            obj = translated(proto, ax + hi * ux, ay + hi * uy)
        else:
            center = (rng.uniform(0.0, side), rng.uniform(0.0, side))
            obj = _random_shape(rng, oid, kind, center)
        g = shape_of(obj)
        if fits(g):
            objects.append(obj)
            geoms.append(g)
    return mission_from(objects, r_min=r_min, r_max=r_max, depot=(0.0, 0.0), name=f"random-{n_objects}")


@functools.lru_cache(maxsize=8)
def planned(name: str = "sparse", k: int = 3, method: str = "paper"):
    """(mission, graph, net, sp, plan) of ``missions/NAME.toml`` with k robots, built once.

    The values are immutable (frozen Structs); tests must not depend on identity.
    """
    from planner.graph import build_graph
    from planner.krpp import solve
    from planner.mission import load
    from planner.network import network_from_graph, shortest_paths

    mission = load(ROOT / "missions" / f"{name}.toml")
    graph = build_graph(mission, graph="paper" if method == "paper" else "cover")  # as `plan --method`
    net = network_from_graph(graph)
    sp = shortest_paths(net)
    return mission, graph, net, sp, solve(net, sp, k, method=method)


def wait_until(pred, timeout: float = 20.0, what="condition", every: float = 0.01) -> None:
    """Poll ``pred`` until it is true; AssertionError naming ``what`` after ``timeout`` seconds.

    The one poll loop of the tests, for state that has no event to wait on (a child's log file or
    output, the CLI's reply, a server's subscriptions).  ``pred`` may itself assert (a child that
    died); ``what`` may be a callable, built only on failure (a child's logs)."""
    deadline = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout:g} s waiting for {what() if callable(what) else what}")
        time.sleep(every)


def open_session(conf, timeout: float = 20.0):
    """``zenoh.open(conf)``, retried until the router it connects to (or the port it listens on) is
    up: a supervisor loading a large mission starts its router late.  The last error after
    ``timeout`` seconds."""
    import zenoh

    deadline = time.monotonic() + timeout
    while True:
        try:
            return zenoh.open(conf)
        except zenoh.ZError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.1)  # the retry period, not a wait for a result

