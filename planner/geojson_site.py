"""Real site files: a GeoJSON FeatureCollection (RFC 7946) as a mission (Section II).

The objects of Section II are the collection's features: a ``Polygon`` is a
convex polygon, a ``Point`` with a ``radius`` property (metres) is a circle.
The depot is the one ``Point`` whose properties hold ``"role": "depot"``.  The
sensor band and the team are the collection's own ``properties``::

    {"type": "FeatureCollection",
     "properties": {"name": "tank-farm", "sensor": {"r_min": 3, "r_max": 15},
                    "team": {"robots": 4, "speed": 1.5}},
     "features": [...]}

Coordinates are WGS84 (lon, lat) unless the collection declares a projected
CRS in the legacy ``"crs"`` member (``{"type": "name", "properties": {"name":
"EPSG:32631"}}``).  They are projected to the local frame of
``planner.frame`` and decoded into the same ``planner.mission.Mission`` as a
TOML file, then checked by ``planner.mission.validate``: the geometric rules
(convex, 2*r_min apart, depot in free space) live there once, and their
messages are given back here with each object named by its feature
(``features[3] 'T-104'``: index and ``id`` / ``name``).

Feature properties other than ``id``, ``name``, ``role`` and ``radius`` are
ignored (GIS tools add their own); everything else is strict.
"""

from __future__ import annotations

import ast
import json
import math
import re
from typing import Annotated, Any, Literal, Sequence

import msgspec
import numpy as np
from msgspec import Meta

from planner.errors import MissionError
from planner.mission import Circle, Depot, Mission, Point, Sensor, SiteObject, Team, validate

__all__ = ["Site", "is_geojson", "loads_site", "site_of_text", "lines_geojson", "COORD_DIGITS", "MAX_SITE_RADIUS"]

MAX_SITE_RADIUS = 100e3
"""Metres from the site centre: the local transverse Mercator's scale error there is 1.2e-4."""

COORD_DIGITS = 8
"""Decimals of the WGS84 degrees written by ``lines_geojson`` (1.1 mm)."""


class Site(msgspec.Struct, frozen=True):
    """A mission with the map frame its coordinates came from (``frame`` None: a TOML mission)."""

    mission: Mission
    frame: Any = None
    """A ``planner.frame.Frame``, or None for a mission already in local coordinates."""
    labels: dict[str, str] = {}
    """Object id -> the feature that gave it, as error messages name it."""


# ---- the file format as strict Structs -----------------------------------------

_Position = Annotated[list[float], Meta(min_length=2, max_length=3)]


class _Strict(msgspec.Struct, forbid_unknown_fields=True, frozen=True, tag_field="type"):
    """GeoJSON objects: tagged by ``type``; unknown members are errors."""


class _PointGeom(_Strict, tag="Point"):
    coordinates: _Position
    bbox: list[float] | None = None


class _PolygonGeom(_Strict, tag="Polygon"):
    coordinates: list[list[_Position]]
    bbox: list[float] | None = None


class _MultiPolygonGeom(_Strict, tag="MultiPolygon"):
    coordinates: list[list[list[_Position]]]
    bbox: list[float] | None = None


class _OtherGeom(msgspec.Struct, frozen=True):
    """LineString, MultiPoint, ...: recognised only to say what to use instead."""

    type: Literal["LineString", "MultiLineString", "MultiPoint", "GeometryCollection"]


_Geometry = _PointGeom | _PolygonGeom | _MultiPolygonGeom


class _FeatureProps(msgspec.Struct, frozen=True):
    """The feature properties the planner reads (unknown ones ignored)."""

    id: str | int | None = None
    name: str | int | None = None
    role: Literal["depot", "object"] | None = None
    radius: Annotated[float, Meta(gt=0)] | None = None
    """Metres: a Point with a radius is a circle."""


class _Feature(_Strict, tag="Feature"):
    geometry: Any
    properties: _FeatureProps | None = None
    id: str | int | None = None
    bbox: list[float] | None = None


class _SiteProps(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    sensor: Sensor
    team: Team
    """``speed`` in metres per second."""
    name: str | None = None


class _CrsName(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    name: str


class _Crs(_Strict, tag="name"):
    properties: _CrsName


class _Collection(_Strict, tag="FeatureCollection"):
    features: list[_Feature]
    properties: _SiteProps | None = None
    crs: _Crs | None = None
    name: str | None = None
    bbox: list[float] | None = None


# ---- loading ----------------------------------------------------------------------


def is_geojson(text: str) -> bool:
    """The text is JSON (a TOML document can never start with ``{``)."""
    return text.lstrip("\ufeff \t\r\n").startswith("{")


def site_of_text(text: str, source: str = "<mission>") -> Site:
    """A mission file's text as a Site: GeoJSON with its frame, or TOML without one."""
    if is_geojson(text):
        return loads_site(text, source)
    from planner.mission import loads

    return Site(mission=loads(text, source))


def loads_site(text: str, source: str = "<site>") -> Site:
    """Parse a GeoJSON site, project it to its local frame and validate it as a mission.

    Parameters
    ----------
    text : str
        The GeoJSON document (a FeatureCollection).
    source : str
        Name used in error messages (usually the file path).

    Returns
    -------
    Site
        The mission in local metres (Section II's plane), its ``planner.frame.Frame``
        and the feature label of every object.

    Raises
    ------
    MissionError
        On the first violation, as ``"SOURCE: features[i] 'id': what is wrong"``.
    """
    from planner import frame as fr

    data = _parse_json(text, source)
    coll = _convert(data, source)
    if coll.properties is None:
        raise MissionError(
            f'{source}: the FeatureCollection has no "properties" with the sensor band and the team; add '
            '"properties": {"sensor": {"r_min": R_MIN, "r_max": R_MAX}, "team": {"robots": K, "speed": M_PER_S}}'
        )
    crs = fr.WGS84 if coll.crs is None else fr.source_crs(coll.crs.properties.name, source)
    geographic = fr.is_geographic(crs)

    depots: list[int] = []
    parts: list[tuple[int, str, str, Any]] = []  # (feature index, id, kind, coordinates)
    seen: dict[str, int] = {}
    for i, feat in enumerate(coll.features):
        props = feat.properties or _FeatureProps()
        label = _label(i, feat)
        geom = _geometry(feat.geometry, data, i, label, source)
        if props.role == "depot":
            if not isinstance(geom, _PointGeom):
                raise MissionError(f"{source}: {label}: the depot must be a Point, not a {_kind(geom)}")
            depots.append(i)
            if len(depots) > 1:
                raise MissionError(
                    f"{source}: two depots: {_label(depots[0], coll.features[depots[0]])} and {label}; "
                    'give "role": "depot" to exactly one Point'
                )
            parts.append((i, "", "depot", geom.coordinates))
            continue
        oid = _object_id(i, feat)
        if oid in seen:
            raise MissionError(
                f"{source}: {label}: id {oid!r} is already used by {_label(seen[oid], coll.features[seen[oid]])}; "
                "give every object feature its own id or name"
            )
        seen[oid] = i
        if isinstance(geom, _PointGeom):
            if props.radius is None:
                raise MissionError(
                    f'{source}: {label}: a Point needs a "radius" property (metres) to be a circular object, '
                    'or "role": "depot" to be the depot'
                )
            parts.append((i, oid, "circle", geom.coordinates))
        elif isinstance(geom, _MultiPolygonGeom):
            raise MissionError(
                f"{source}: {label}: a MultiPolygon ({len(geom.coordinates)} parts) is not one convex object; "
                "split it into one convex Polygon feature per part"
            )
        else:
            rings = geom.coordinates
            if not rings:
                raise MissionError(f"{source}: {label}: the Polygon has no ring")
            if len(rings) > 1:
                n = len(rings) - 1
                raise MissionError(
                    f"{source}: {label}: the Polygon has {n} hole{'s' if n > 1 else ''}; objects are solid and "
                    "convex: remove the inner rings (or split the object into convex Polygon features)"
                )
            parts.append((i, oid, "polygon", rings[0]))
    if not depots:
        raise MissionError(f'{source}: no depot: add a Point feature with "properties": {{"role": "depot"}}')
    if len(parts) == 1:
        raise MissionError(f'{source}: no objects: add Polygon features, or Point features with a "radius"')

    # One transformation for every position: source CRS -> WGS84 -> local frame.
    flat: list[Sequence[float]] = []
    spans: list[tuple[int, int]] = []
    for _i, _oid, kind, coords in parts:
        pts = [coords] if kind in ("depot", "circle") else coords
        spans.append((len(flat), len(flat) + len(pts)))
        flat.extend(p[:2] for p in pts)
    for (i, _oid, _what, _c), (a, b) in zip(parts, spans):
        for p in flat[a:b]:
            if not all(math.isfinite(c) for c in p):
                raise MissionError(f"{source}: {_label(i, coll.features[i])}: position {list(p)} is not finite")
            if geographic and not (abs(p[0]) <= 180 and abs(p[1]) <= 90):
                raise MissionError(
                    f"{source}: {_label(i, coll.features[i])}: position [{p[0]:g}, {p[1]:g}] is not a lon/lat in "
                    'degrees; for projected coordinates declare the CRS: "crs": {"type": "name", "properties": '
                    '{"name": "EPSG:...."}}'
                )
    def owner(k: int) -> str:
        i = next(p[0] for p, (a, b) in zip(parts, spans) if a <= k < b)
        return f"{source}: {_label(i, coll.features[i])}: position {list(flat[k])}"

    lonlat = fr.source_to_wgs84(crs, flat)
    bad = np.flatnonzero(~np.isfinite(lonlat).all(axis=1))
    if bad.size:
        raise MissionError(f"{owner(int(bad[0]))} is outside the area of crs {crs!r}")
    frame = fr.site_frame(lonlat, crs)
    xy = fr.to_local(frame, lonlat)
    far = np.flatnonzero(~(np.abs(xy) <= MAX_SITE_RADIUS).all(axis=1))
    if far.size:
        raise MissionError(
            f"{owner(int(far[0]))} is more than {MAX_SITE_RADIUS / 1e3:g} km from the site centre "
            f"({frame.origin[0]:g}, {frame.origin[1]:g}); the local frame keeps ground metres only for smaller "
            "sites: split the site"
        )

    objects: list[SiteObject] = []
    labels: dict[str, str] = {}
    depot: Point = (0.0, 0.0)
    depot_label = ""
    for (i, oid, kind, _c), (a, b) in zip(parts, spans):
        pts = [(float(x), float(y)) for x, y in xy[a:b]]
        if kind == "depot":
            depot, depot_label = pts[0], _label(i, coll.features[i])
            continue
        labels[oid] = _label(i, coll.features[i])
        if kind == "circle":
            radius = (coll.features[i].properties or _FeatureProps()).radius
            objects.append(SiteObject(id=oid, circle=Circle(center=pts[0], radius=float(radius))))
        else:
            objects.append(SiteObject(id=oid, polygon=pts))
    name = coll.properties.name or coll.name or _stem(source)
    mission = Mission(name=name, sensor=coll.properties.sensor, depot=Depot(position=depot),
                      team=coll.properties.team, objects=objects)
    rings = {oid: c for _i, oid, kind, c in parts if kind == "polygon"}
    try:
        validate(mission, source)
    except MissionError as exc:
        raise MissionError(_relabel(str(exc), labels, depot_label, rings)) from None
    return Site(mission=mission, frame=frame, labels=labels)


def lines_geojson(frame: Any, lines: Sequence[tuple[Sequence[Point], dict[str, Any]]],
                  properties: dict[str, Any] | None = None) -> dict[str, Any]:
    """A FeatureCollection of WGS84 LineStrings, one Feature per (local polyline, properties).

    A polyline of fewer than two points has a null geometry (RFC 7946 allows it;
    a LineString needs two positions).  Degrees are rounded to ``COORD_DIGITS``.
    """
    from planner.frame import to_wgs84

    feats = []
    for pts, props in lines:
        geom = None
        if len(pts) >= 2:
            ll = to_wgs84(frame, pts)
            geom = {"type": "LineString",
                    "coordinates": [[round(float(x), COORD_DIGITS), round(float(y), COORD_DIGITS)] for x, y in ll]}
        feats.append({"type": "Feature", "properties": dict(props), "geometry": geom})
    doc: dict[str, Any] = {"type": "FeatureCollection", "features": feats}
    doc["properties"] = {**(properties or {}), "frame_origin_lonlat": list(frame.origin), "frame": frame.proj}
    return doc


# ---- helpers -----------------------------------------------------------------------


def _stem(source: str) -> str:
    base = re.split(r"[\\/]", source)[-1]
    return re.sub(r"\.(geo)?json$", "", base, flags=re.I) or "site"


def _object_id(i: int, feat: _Feature) -> str:
    props = feat.properties or _FeatureProps()
    for v in (feat.id, props.id, props.name):
        if v is not None and str(v).strip():
            return str(v)
    return f"feature-{i}"


def _label(i: int, feat: Any) -> str:
    """``features[i]`` and the feature's id or name, as messages name a feature."""
    if isinstance(feat, _Feature):
        props = feat.properties or _FeatureProps()
        ident = next((v for v in (feat.id, props.id, props.name) if v is not None and str(v).strip()), None)
    else:  # raw JSON (before decoding succeeded)
        ident = None
        if isinstance(feat, dict):
            props = feat.get("properties") if isinstance(feat.get("properties"), dict) else {}
            ident = next((v for v in (feat.get("id"), props.get("id"), props.get("name"))
                          if isinstance(v, (str, int)) and str(v).strip()), None)
    return f"features[{i}]" + (f" {str(ident)!r}" if ident is not None else "")


def _kind(geom: Any) -> str:
    return type(geom).__name__.strip("_").removesuffix("Geom")


def _geometry(raw: Any, data: Any, i: int, label: str, source: str) -> Any:
    if raw is None:
        raise MissionError(f"{source}: {label}: has no geometry (null)")
    try:
        return msgspec.convert(raw, _Geometry)
    except msgspec.ValidationError as exc:
        try:
            other = msgspec.convert(raw, _OtherGeom, strict=False)
        except msgspec.ValidationError:
            raise MissionError(_message(exc, data, source, prefix=["features", i, "geometry"])) from None
        raise MissionError(
            f"{source}: {label}: a {other.type} is not an object; objects are Polygon features "
            'or Point features with a "radius" property'
        ) from None


def _parse_json(text: str, source: str) -> Any:
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise MissionError(f"{source}: not valid JSON: {exc.msg} (line {exc.lineno}, column {exc.colno})") from None


def _convert(data: Any, source: str) -> _Collection:
    if not isinstance(data, dict) or data.get("type") != "FeatureCollection":
        got = data.get("type") if isinstance(data, dict) else type(data).__name__
        raise MissionError(f"{source}: expected a GeoJSON FeatureCollection, got {got!r}")
    try:
        return msgspec.convert(data, _Collection)
    except msgspec.ValidationError as exc:
        raise MissionError(_message(exc, data, source)) from None


_PATH = re.compile(r"\.([A-Za-z_][A-Za-z_0-9]*)|\[(\d+)\]")


def _message(exc: msgspec.ValidationError, data: Any, source: str, prefix: list | None = None) -> str:
    """msgspec's message with the ``$.features[i]...`` path told as the feature label and a field."""
    text = str(exc)
    path = "$"
    m = re.match(r"^(.*) - at `(\$[^`]*)`$", text, re.S)
    if m:
        text, path = m.group(1), m.group(2)
    tokens: list[Any] = list(prefix or []) + [t[0] or int(t[1]) for t in _PATH.findall(path)]
    text = text[:1].lower() + text[1:]
    if len(tokens) >= 2 and tokens[0] == "features" and isinstance(tokens[1], int):
        feats = data.get("features") if isinstance(data, dict) else None
        feat = feats[tokens[1]] if isinstance(feats, list) and tokens[1] < len(feats) else None
        head, rest = _label(tokens[1], feat), tokens[2:]
    else:
        head, rest = "", tokens
    field = "".join(f"[{t}]" if isinstance(t, int) else f".{t}" for t in rest).lstrip(".")
    where = ": ".join(x for x in (head, field) if x)
    return f"{source}: {where}: {text}" if where else f"{source}: {text}"


_QUOTED = re.compile(r"(?:objects? )?('(?:[^'\\]|\\.)*'|\"(?:[^\"\\]|\\.)*\")")
_VERTEX = re.compile(r"vertex (\d+) \([^)]*\)")
_DEPOT = re.compile(r"\[depot\] position \([^)]*\)")


def _relabel(msg: str, labels: dict[str, str], depot_label: str, rings: dict[str, Any]) -> str:
    """A ``planner.mission`` message in feature terms: object ids become feature labels,
    local vertex coordinates the file's own, the depot its feature."""
    named: list[str] = []

    def quoted(m: re.Match) -> str:
        try:
            oid = ast.literal_eval(m.group(1))
        except (ValueError, SyntaxError):
            return m.group(0)
        if oid not in labels:
            return m.group(0)
        named.append(oid)
        return labels[oid]

    out = _QUOTED.sub(quoted, msg)
    if len(named) == 1 and named[0] in rings:
        ring = rings[named[0]]

        def vertex(m: re.Match) -> str:
            k = int(m.group(1))
            if k >= len(ring):
                return m.group(0)
            return f"vertex {k} [{ring[k][0]!r}, {ring[k][1]!r}]"

        out = _VERTEX.sub(vertex, out)
    out = out.replace("[sensor]", "properties.sensor").replace("[team]", "properties.team")
    return _DEPOT.sub(f"the depot {depot_label}", out) if depot_label else out
