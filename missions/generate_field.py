"""Generate a large random mission field (TOML on stdout), seeded and always valid.

    python missions/generate_field.py --seed 7 --objects 120 > missions/field-120.toml

Objects (circles, ellipses, convex polygons) are placed in loose clusters by
rejection sampling: a candidate is kept only when it is at least
2*r_min*1.05 from every kept object (measured on planner.shapes.shape_of, the
polygons the planner uses) and r_min*1.05 from the depot.  The emitted text is
parsed back with planner.mission.loads before it is printed, so the output
always passes `bcov-mission validate` (Williams & Burdick, ICRA 2006, Sec. II).
"""

from __future__ import annotations

import argparse
import math
import random
import sys

import numpy as np
import shapely

from planner.mission import Circle, Ellipse, SiteObject, loads
from planner.shapes import shape_of

MARGIN = 1.05


def _shape(rng: random.Random, oid: str, kind: str, cx: float, cy: float) -> SiteObject:
    if kind == "circle":
        return SiteObject(id=oid, circle=Circle(center=(round(cx, 2), round(cy, 2)), radius=round(rng.uniform(3, 12), 2)))
    if kind == "ellipse":
        a = rng.uniform(4, 14)
        b = a * rng.uniform(0.35, 0.9)
        return SiteObject(
            id=oid,
            ellipse=Ellipse(center=(round(cx, 2), round(cy, 2)), axes=(round(a, 2), round(b, 2)), angle=round(rng.uniform(-90, 90), 1)),
        )
    # Convex polygon: vertices at sorted angles on a stretched, rotated circle.
    n = rng.randint(3, 7)
    while True:
        angles = sorted(rng.uniform(0, 2 * math.pi) for _ in range(n))
        gaps = [(angles[(k + 1) % n] - angles[k]) % (2 * math.pi) for k in range(n)]
        if min(gaps) > 0.35 and max(gaps) < math.pi - 0.15:
            break
    r, stretch, rot = rng.uniform(4, 13), rng.uniform(0.55, 1.0), rng.uniform(0, 2 * math.pi)
    c, s = math.cos(rot), math.sin(rot)
    pts = []
    for t in angles:
        x, y = r * math.cos(t), r * stretch * math.sin(t)
        pts.append((round(cx + c * x - s * y, 2), round(cy + s * x + c * y, 2)))
    return SiteObject(id=oid, polygon=pts)


def default_side(n_objects: int) -> float:
    """Side of the square the cluster centres are drawn from, by default (m)."""
    return 55.0 * math.sqrt(n_objects) + 40.0


def generate(seed: int, n_objects: int, r_min: float, r_max: float, side: float | None = None) -> list[SiteObject]:
    rng = random.Random(seed)
    side = default_side(n_objects) if side is None else side
    n_clusters = max(1, n_objects // 6)
    clusters = [(rng.uniform(30, side), rng.uniform(30, side)) for _ in range(n_clusters)]
    depot = shapely.Point(0.0, 0.0)
    objects: list[SiteObject] = []
    geoms: list[shapely.Polygon] = []
    boxes = np.empty((64, 4))  # bounds of geoms: only objects whose box is near a candidate are measured
    counts = {"circle": 0, "ellipse": 0, "polygon": 0}
    tries = 0
    while len(objects) < n_objects:
        tries += 1
        if tries > 200 * n_objects + 200_000:
            raise SystemExit(f"could not place {n_objects} objects (placed {len(objects)})")
        kind = rng.choice(("circle", "ellipse", "polygon"))
        kx, ky = rng.choice(clusters)
        cx, cy = rng.gauss(kx, 16.0), rng.gauss(ky, 16.0)
        if min(cx, cy) < 20.0:  # keep the depot corner at (0, 0) clear
            continue
        obj = _shape(rng, f"{kind}-{counts[kind] + 1}", kind, cx, cy)
        g = shape_of(obj)
        if g.distance(depot) < r_min * MARGIN:
            continue
        gap = 2 * r_min * MARGIN
        x0, y0, x1, y1 = g.bounds
        b = boxes[: len(geoms)]
        near = np.flatnonzero((b[:, 0] < x1 + gap) & (b[:, 2] > x0 - gap) & (b[:, 1] < y1 + gap) & (b[:, 3] > y0 - gap))
        if len(near) and np.min(shapely.distance(np.asarray([geoms[i] for i in near], dtype=object), g)) < gap:
            continue
        counts[kind] += 1
        objects.append(obj)
        if len(geoms) == len(boxes):
            boxes = np.vstack([boxes, np.empty_like(boxes)])
        boxes[len(geoms)] = g.bounds
        geoms.append(g)
    return objects


def _fmt(x: float) -> str:
    return repr(float(x))


def to_toml(name: str, objects: list[SiteObject], r_min: float, r_max: float, robots: int, speed: float, header: str) -> str:
    lines = [f"# {line}" if line else "#" for line in header.splitlines()]
    lines += [
        f'name = "{name}"',
        "",
        "[sensor]",
        f"r_min = {_fmt(r_min)}",
        f"r_max = {_fmt(r_max)}",
        "",
        "[depot]",
        "position = [0.0, 0.0]",
        "",
        "[team]",
        f"robots = {robots}",
        f"speed = {_fmt(speed)}",
    ]
    for o in objects:
        lines += ["", "[[objects]]", f'id = "{o.id}"']
        if o.circle is not None:
            (x, y), r = o.circle.center, o.circle.radius
            lines.append(f"circle = {{ center = [{_fmt(x)}, {_fmt(y)}], radius = {_fmt(r)} }}")
        elif o.ellipse is not None:
            (x, y), (a, b) = o.ellipse.center, o.ellipse.axes
            lines.append(
                f"ellipse = {{ center = [{_fmt(x)}, {_fmt(y)}], axes = [{_fmt(a)}, {_fmt(b)}], angle = {_fmt(o.ellipse.angle)} }}"
            )
        else:
            pts = ", ".join(f"[{_fmt(x)}, {_fmt(y)}]" for x, y in o.polygon or [])
            lines.append(f"polygon = [{pts}]")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--objects", type=int, default=120)
    ap.add_argument("--r-min", type=float, default=5.0)
    ap.add_argument("--r-max", type=float, default=25.0)
    ap.add_argument("--robots", type=int, default=6)
    ap.add_argument("--speed", type=float, default=2.0)
    ap.add_argument("--side", type=float, default=None,
                    help="side of the square the clusters are spread over, m (default 55*sqrt(objects)+40)")
    ap.add_argument("--name", default=None)
    args = ap.parse_args(argv)
    if args.objects < 1:
        ap.error("--objects must be >= 1")
    if args.side is not None and not args.side > 0:
        ap.error("--side must be positive")
    name = args.name or f"field-{args.objects}"
    objects = generate(args.seed, args.objects, args.r_min, args.r_max, args.side)
    kinds = {k: sum(1 for o in objects if getattr(o, k) is not None) for k in ("circle", "polygon", "ellipse")}
    header = (
        f"Generated field of {len(objects)} objects "
        f"({kinds['circle']} circles, {kinds['polygon']} polygons, {kinds['ellipse']} ellipses) in loose clusters.\n"
        f"Made by: python missions/generate_field.py --seed {args.seed} --objects {args.objects}"
        + (f" --r-min {args.r_min:g} --r-max {args.r_max:g}" if (args.r_min, args.r_max) != (5.0, 25.0) else "")
        + (f" --side {args.side:g}" if args.side is not None else "")
        + (f" --robots {args.robots}" if args.robots != 6 else "")
        + (f" --speed {args.speed:g}" if args.speed != 2.0 else "")
        + f" > missions/{name}.toml\n"
        f"Rejection sampling keeps every gap >= 2*r_min*{MARGIN} and the depot >= r_min*{MARGIN} from objects."
    )
    text = to_toml(name, objects, args.r_min, args.r_max, args.robots, args.speed, header)
    loads(text, f"<generated {name}>")  # raises MissionError if the generator were wrong
    sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
