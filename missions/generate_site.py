"""Write the example GeoJSON site missions/tank-farm.geojson (WGS84), reproducibly.

    python missions/generate_site.py > missions/tank-farm.geojson

A made-up tank farm laid out the way such sites are: three rows of storage
tanks (circles: Point features with a ``radius``), two pump houses, a control
building, a pipe rack, a substation and two silos (convex Polygons), and a
depot by the gate.  The layout is drawn in metres around a harbour location
(lon 4.289, lat 51.286) and mapped to WGS84 with planner.frame; degrees are
rounded to 1e-7 (1.1 cm).  The text is loaded back with
planner.geojson_site.loads_site before it is printed, so it always validates
(Williams & Burdick, ICRA 2006, Sec. II: convex objects, 2*r_min apart).
"""

from __future__ import annotations

import json
import math
import sys

from planner.frame import Frame, to_wgs84
from planner.geojson_site import loads_site

ORIGIN = (4.289, 51.286)
DIGITS = 7


def _rect(cx: float, cy: float, w: float, h: float, deg: float) -> list[tuple[float, float]]:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    corners = [(-w / 2, -h / 2), (w / 2, -h / 2), (w / 2, h / 2), (-w / 2, h / 2)]  # counter-clockwise
    return [(cx + c * x - s * y, cy + s * x + c * y) for x, y in corners]


def _regular(cx: float, cy: float, r: float, n: int, deg: float) -> list[tuple[float, float]]:
    return [(cx + r * math.cos(math.radians(deg) + 2 * math.pi * k / n),
             cy + r * math.sin(math.radians(deg) + 2 * math.pi * k / n)) for k in range(n)]


def layout() -> tuple[list[tuple[str, dict, object]], tuple[float, float]]:
    """(name, properties, circle (x, y, r) or polygon [(x, y)...]) in local metres, and the depot."""
    objects: list[tuple[str, dict, object]] = []
    radii = (9.0, 7.5, 8.5, 6.5, 9.0, 7.0)
    for row in range(3):
        for col in range(6):
            r = radii[(col + row) % 6]
            objects.append((f"T-{row + 1}{col + 1:02d}", {"kind": "storage tank"}, (col * 30.0, row * 32.0, r)))
    objects += [
        ("pump-house-1", {"kind": "pump house"}, _rect(-2.0, 112.0, 10.0, 6.0, 12.0)),
        ("pump-house-2", {"kind": "pump house"}, _rect(150.0, 112.0, 9.0, 6.0, -8.0)),
        ("control-room", {"kind": "building"}, [(52.0, 104.0), (78.0, 104.0), (81.0, 114.0), (65.0, 122.0), (50.0, 114.0)]),
        ("pipe-rack", {"kind": "pipe rack"}, _rect(110.0, 108.0, 34.0, 3.0, 4.0)),
        ("substation", {"kind": "substation"}, _regular(185.0, 112.0, 7.0, 6, 0.0)),
        ("silo-1", {"kind": "silo"}, _regular(-32.0, 40.0, 5.0, 8, 22.5)),
        ("silo-2", {"kind": "silo"}, _regular(-32.0, 64.0, 5.0, 8, 22.5)),
    ]
    return objects, (-35.0, -25.0)


def site() -> dict:
    frame = Frame(origin=ORIGIN)
    objects, depot = layout()

    def ll(points):
        return [[round(float(x), DIGITS), round(float(y), DIGITS)] for x, y in to_wgs84(frame, points)]

    features = [{"type": "Feature", "properties": {"role": "depot", "name": "gate"},
                 "geometry": {"type": "Point", "coordinates": ll([depot])[0]}}]
    for name, props, shape in objects:
        if isinstance(shape, tuple):
            x, y, r = shape
            geom = {"type": "Point", "coordinates": ll([(x, y)])[0]}
            props = {**props, "radius": r}
        else:
            ring = ll(shape)
            geom = {"type": "Polygon", "coordinates": [ring + [ring[0]]]}
        features.append({"type": "Feature", "properties": {"name": name, **props}, "geometry": geom})
    return {
        "type": "FeatureCollection",
        "properties": {"name": "tank-farm", "sensor": {"r_min": 3.0, "r_max": 15.0},
                       "team": {"robots": 4, "speed": 1.5}},
        "features": features,
    }


def main() -> int:
    text = json.dumps(site(), indent=1) + "\n"
    loads_site(text, "<generated tank-farm>")  # raises MissionError if the layout were wrong
    sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
