"""Mission files: the site, the sensor band and the team (Section II).

A mission is TOML decoded into strict msgspec Structs (unknown fields are
errors, constraints are types).  ``load`` adds the geometric preconditions of
the method (Williams & Burdick, ICRA 2006, Section II, and Section III which
relies on them): convex objects, at least 2*r_min apart, and a depot in free
space.  Every violation raises one ``MissionError`` whose message names the
file, the object id or the field, and what is wrong; the first violation found
is reported.
"""

from __future__ import annotations

import math
import os
import re
import tomllib
from typing import Annotated, Any

import msgspec
from msgspec import Meta

from planner.errors import MissionError

__all__ = [
    "Point",
    "Circle",
    "Ellipse",
    "SiteObject",
    "Sensor",
    "Depot",
    "Team",
    "Mission",
    "ObjectFile",
    "MAX_MAGNITUDE",
    "MAX_ROBOTS",
    "loads",
    "load",
    "load_site",
    "load_objects",
    "loads_objects",
    "validate",
    "check_new_objects",
    "mission_schema",
]

PositiveFloat = Annotated[float, Meta(gt=0)]
Point = tuple[float, float]


class _Strict(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """Base: unknown fields are errors, values are immutable."""


class Circle(_Strict):
    center: Point
    radius: PositiveFloat


class Ellipse(_Strict):
    center: Point
    axes: tuple[PositiveFloat, PositiveFloat]
    """Semi-axes (a, b) along the rotated x and y axes."""
    angle: float = 0.0
    """Rotation of the first axis from +x, degrees counter-clockwise."""


class SiteObject(_Strict):
    """One convex object to inspect: exactly one of circle, polygon, ellipse."""

    id: str
    circle: Circle | None = None
    polygon: list[Point] | None = None
    ellipse: Ellipse | None = None


class Sensor(_Strict):
    """The sensor band [r_min, r_max] of Section II."""

    r_min: PositiveFloat
    r_max: PositiveFloat


class Depot(_Strict):
    position: Point


MAX_ROBOTS = 1000
"""Upper bound on ``team.robots`` (a typo such as 1e20 robots is an error, not an overflow)."""

MAX_MAGNITUDE = 1e9
"""Every number in a mission file is at most this in magnitude: beyond it the
geometry (squared distances, offsets at r_min) loses the precision it needs."""


class Team(_Strict):
    robots: Annotated[int, Meta(ge=1, le=MAX_ROBOTS)]
    speed: PositiveFloat
    """Distance units per second."""


class Mission(_Strict):
    name: str
    sensor: Sensor
    depot: Depot
    team: Team
    objects: list[SiteObject]


class ObjectFile(_Strict):
    """A file of objects to add to a running mission (``add-object``)."""

    objects: list[SiteObject]


# --------------------------------------------------------------------------
# Loading and validation
# --------------------------------------------------------------------------

_SECTIONS = ("sensor", "depot", "team")
_SHAPES = ("circle", "polygon", "ellipse")
_TYPE_WORDS = {
    "float": "a number",
    "int": "an integer",
    "str": "a string",
    "bool": "a boolean",
    "array": "an array",
    "object": "a table",
    "null": "nothing",
    "datetime": "a date-time",
    "date": "a date",
    "time": "a time",
}
# Relative slack on the spacing rules, so that a value exactly at the limit
# (written by hand, or by a generator) passes despite rounding.
_REL_TOL = 1e-9


def loads(text: str, source: str = "<mission>") -> Mission:
    """Parse and validate a mission from TOML text (or a GeoJSON site, see ``planner.geojson_site``).

    Parameters
    ----------
    text : str
        The TOML document.
    source : str
        Name used in error messages (usually the file path).

    Returns
    -------
    Mission
        The decoded mission; it satisfies every precondition of Section II.

    Raises
    ------
    MissionError
        On the first violation found, with a message ``"SOURCE: what is wrong"``.
    """
    from planner.geojson_site import is_geojson, loads_site  # it imports this module

    if is_geojson(text):
        return loads_site(text, source).mission
    data = _parse_toml(text, source)
    mission = _decode(data, Mission, source)
    _check_mission(mission, source)
    return mission


def load(path: str | os.PathLike[str]) -> Mission:
    """Read, parse and validate a mission file (see ``loads``).

    A missing or unreadable file raises ``MissionError`` naming it.
    """
    source = os.fspath(path)
    return loads(_read(source), source)


def load_site(path: str | os.PathLike[str]) -> Any:
    """Read a mission file as a ``planner.geojson_site.Site``: the mission and, for a
    GeoJSON site, the map frame its local coordinates map back to (None for TOML)."""
    from planner.geojson_site import site_of_text

    source = os.fspath(path)
    return site_of_text(_read(source), source)


def validate(mission: Mission, source: str = "<mission>") -> Mission:
    """Check a ``Mission`` built in code against every rule ``load`` applies.

    Struct constructors do not check ``Meta`` constraints, so the mission is
    round-tripped through the strict decoder first.  Returns the mission
    unchanged (``mission`` itself) when it is valid.
    """
    data = msgspec.to_builtins(mission)
    _decode(data, Mission, source)
    _check_mission(mission, source)
    return mission


def loads_objects(text: str, source: str = "<objects>", mission: Mission | None = None) -> list[SiteObject]:
    """Parse an object file (``[[objects]]`` only) and validate its objects.

    Each object is checked as in a mission (one shape, convex polygon, unique
    ids).  With ``mission``, the objects are also checked against it with
    ``check_new_objects``.
    """
    data = _parse_toml(text, source)
    objfile = _decode(data, ObjectFile, source)
    objects = list(objfile.objects)
    if not objects:
        raise MissionError(f"{source}: no objects: give at least one [[objects]] entry")
    _check_objects_alone(objects, source)
    if mission is not None:
        check_new_objects(mission, objects, source)
    else:
        # Without a sensor band, only overlap can be checked.
        _check_spacing(objects, 0.0, source, what="0")
    return objects


def load_objects(path: str | os.PathLike[str], mission: Mission | None = None) -> list[SiteObject]:
    """Read an object file and validate it (see ``loads_objects``)."""
    source = os.fspath(path)
    return loads_objects(_read(source), source, mission)


def check_new_objects(mission: Mission, objects: list[SiteObject], source: str = "<objects>") -> None:
    """Check that ``objects`` can be added to ``mission``.

    Raises ``MissionError`` when a new id duplicates an existing one, when a
    new object overlaps or is closer than 2*r_min to an existing or another
    new object, or when it comes closer than r_min to the depot.
    """
    existing = {o.id for o in mission.objects}
    for obj in objects:
        if obj.id in existing:
            raise MissionError(f"{source}: object {obj.id!r}: id already used by an object of the mission")
    _check_objects_alone(objects, source)
    combined = list(mission.objects) + list(objects)
    n_old = len(mission.objects)
    r_min = mission.sensor.r_min
    geoms = _shapes(combined)
    _check_spacing(combined, 2.0 * r_min, source, what=f"2*r_min = {2.0 * r_min:.2f}", skip_below=n_old, geoms=geoms)
    _check_depot(mission.depot.position, objects, r_min, source, geoms=geoms[n_old:])


def mission_schema() -> dict[str, Any]:
    """The JSON Schema of the mission file format (``msgspec.json.schema``)."""
    return msgspec.json.schema(Mission)


# ---- reading and parsing -------------------------------------------------


def _read(source: str) -> str:
    try:
        with open(source, "rb") as fh:
            raw = fh.read()
    except FileNotFoundError:
        raise MissionError(f"{source}: no such file") from None
    except IsADirectoryError:
        raise MissionError(f"{source}: is a directory, not a mission file") from None
    except OSError as exc:
        raise MissionError(f"{source}: cannot read: {exc.strerror or exc}") from None
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise MissionError(f"{source}: not valid TOML: not UTF-8 text (line {line})") from None


_TOML_POS = re.compile(r"\s*\(at line (\d+), column (\d+)\)\s*$")
_TOML_END = re.compile(r"\s*\(at end of document\)\s*$")


def _parse_toml(text: str, source: str) -> dict[str, Any]:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        msg = str(exc)
        m = _TOML_POS.search(msg)
        if m:
            line = int(m.group(1))
            msg = msg[: m.start()]
        else:
            line = max(1, text.count("\n") + (0 if text.endswith("\n") else 1))
            msg = _TOML_END.sub(" at end of document", msg)
        raise MissionError(f"{source}: not valid TOML: {msg} (line {line})") from None


# ---- strict decoding with messages in mission terms ---------------------

_PATH_TOKEN = re.compile(r"\.([A-Za-z_][A-Za-z_0-9]*)|\[(\d+)\]")


def _split_path(path: str) -> list[str | int]:
    tokens: list[str | int] = []
    for m in _PATH_TOKEN.finditer(path):
        tokens.append(m.group(1) if m.group(1) is not None else int(m.group(2)))
    return tokens


def _lookup(data: Any, tokens: list[str | int]) -> Any:
    cur = data
    for t in tokens:
        try:
            cur = cur[t]
        except (KeyError, IndexError, TypeError):
            return None
    return cur


def _object_label(data: Any, index: int) -> str:
    obj = _lookup(data, ["objects", index])
    oid = obj.get("id") if isinstance(obj, dict) else None
    if isinstance(oid, str) and oid:
        return f"object {oid!r}"
    return f"object #{index + 1}"


def _where(data: Any, tokens: list[str | int]) -> tuple[str, str]:
    """(owner, field): owner like "object 'tank-1'" or "[sensor]", field a dotted path."""
    owner = ""
    rest = tokens
    if len(tokens) >= 2 and tokens[0] == "objects" and isinstance(tokens[1], int):
        owner = _object_label(data, tokens[1])
        rest = tokens[2:]
    elif tokens and tokens[0] in _SECTIONS:
        owner = f"[{tokens[0]}]"
        rest = tokens[1:]
    field = ""
    for t in rest:
        field += f"[{t}]" if isinstance(t, int) else (f".{t}" if field else t)
    return owner, field


def _join(source: str, owner: str, field: str, message: str) -> str:
    head = " ".join(x for x in (owner, field) if x)
    return f"{source}: {head}: {message}" if head else f"{source}: {message}"


def _type_words(spec: str) -> str:
    parts = [p.strip() for p in spec.split("|")]
    words = [_TYPE_WORDS.get(p, p) for p in parts if p != "null"]
    return " or ".join(words) if words else "nothing"


def _fmt_value(v: Any) -> str:
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else str(v)
    if isinstance(v, str):
        return repr(v)
    return str(v)


def _translate(exc: msgspec.ValidationError, data: Any, source: str) -> str:
    text = str(exc)
    path = "$"
    m = re.match(r"^(.*) - at `(\$[^`]*)`$", text, re.S)
    if m:
        text, path = m.group(1), m.group(2)
    tokens = _split_path(path)
    owner, field = _where(data, tokens)

    mm = re.match(r"^Object missing required field `([^`]+)`$", text)
    if mm:
        name = mm.group(1)
        if not tokens and name in _SECTIONS:
            return f"{source}: missing required section [{name}]"
        if not tokens and name == "objects":
            return f"{source}: no objects: give at least one [[objects]] entry"
        where = _join(source, owner, field, "").rstrip(": ")
        if not tokens:
            return f"{source}: missing required field {name!r}"
        return f"{where}: missing required field {name!r}"
    mm = re.match(r"^Object contains unknown field `([^`]+)`$", text)
    if mm:
        name = mm.group(1)
        if not tokens:
            return f"{source}: unknown top-level field {name!r}"
        if owner and field:
            return f"{source}: {owner}: unknown field {name!r} in {field}"
        return f"{source}: {owner or field}: unknown field {name!r}"
    value = _lookup(data, tokens)
    mm = re.match(r"^Expected `([^`]+)` of length (\d+), got (\d+)$", text)
    if mm:
        return _join(source, owner, field, f"expected {mm.group(2)} numbers, got {mm.group(3)}")
    mm = re.match(r"^Expected `([^`]+)`, got `([^`]+)`$", text)
    if mm:
        if not tokens:
            return f"{source}: expected a TOML table at the top level"
        got = _TYPE_WORDS.get(mm.group(2), mm.group(2))
        return _join(source, owner, field, f"expected {_type_words(mm.group(1))}, got {got} {_fmt_value(value)}")
    mm = re.match(r"^Expected `([^`]+)` (>=|>|<=|<) (\S+)$", text)
    if mm:
        bound = mm.group(3)
        try:
            bound = _fmt_value(float(bound)) if mm.group(1) == "float" else bound
        except ValueError:
            pass
        return _join(source, owner, field, f"must be {mm.group(2)} {bound}, got {_fmt_value(value)}")
    # Anything else msgspec may say: keep its words, with our location.
    return _join(source, owner, field, text[:1].lower() + text[1:])


def _first_non_finite(data: Any, tokens: list[str | int]) -> tuple[list[str | int], float] | None:
    """The first number that is NaN, infinite or beyond MAX_MAGNITUDE, with its path."""
    if isinstance(data, float):
        return None if math.isfinite(data) and abs(data) <= MAX_MAGNITUDE else (tokens, data)
    if isinstance(data, int) and not isinstance(data, bool):  # TOML integers in float fields
        return None if abs(data) <= MAX_MAGNITUDE else (tokens, float(data))
    if isinstance(data, dict):
        items = data.items()
    elif isinstance(data, (list, tuple)):
        items = enumerate(data)
    else:
        return None
    for k, v in items:
        found = _first_non_finite(v, tokens + [k])
        if found is not None:
            return found
    return None


def _decode(data: Any, typ: type, source: str) -> Any:
    found = _first_non_finite(data, [])
    if found is not None:
        tokens, value = found
        owner, field = _where(data, tokens)
        if math.isfinite(value):
            raise MissionError(_join(source, owner, field, f"must be at most {MAX_MAGNITUDE:g} in magnitude, got {value:g}"))
        raise MissionError(_join(source, owner, field, f"must be a finite number, got {value}"))
    try:
        return msgspec.convert(data, typ)
    except msgspec.ValidationError as exc:
        raise MissionError(_translate(exc, data, source)) from None


# ---- geometric preconditions --------------------------------------------


def _label(obj: SiteObject) -> str:
    return f"object {obj.id!r}"


def _check_mission(mission: Mission, source: str) -> None:
    r_min, r_max = mission.sensor.r_min, mission.sensor.r_max
    if not r_min < r_max:
        raise MissionError(f"{source}: [sensor]: r_min = {r_min:g} must be less than r_max = {r_max:g}")
    if not mission.objects:
        raise MissionError(f"{source}: no objects: give at least one [[objects]] entry")
    _check_objects_alone(mission.objects, source)
    geoms = _shapes(mission.objects)
    _check_spacing(mission.objects, 2.0 * r_min, source, what=f"2*r_min = {2.0 * r_min:.2f}", geoms=geoms)
    _check_depot(mission.depot.position, mission.objects, r_min, source, geoms=geoms)


def _check_objects_alone(objects: list[SiteObject], source: str) -> None:
    seen: dict[str, int] = {}
    for i, obj in enumerate(objects):
        if not obj.id.strip():
            raise MissionError(f"{source}: object #{i + 1}: id must not be empty")
        if obj.id in seen:
            raise MissionError(
                f"{source}: duplicate object id {obj.id!r} (objects #{seen[obj.id] + 1} and #{i + 1})"
            )
        seen[obj.id] = i
        given = [name for name in _SHAPES if getattr(obj, name) is not None]
        if not given:
            raise MissionError(f"{source}: {_label(obj)}: no shape; give exactly one of circle, polygon, ellipse")
        if len(given) > 1:
            raise MissionError(
                f"{source}: {_label(obj)}: has {len(given)} shapes ({', '.join(given)}); give exactly one"
            )
        if obj.polygon is not None:
            _check_polygon(obj, source)


def _fmt_pt(p: tuple[float, float]) -> str:
    return f"({p[0]:g}, {p[1]:g})"


def _cross(o: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def _segments_cross(p1, p2, p3, p4, eps: float) -> bool:
    """Closed segments p1p2 and p3p4 intersect (touching counts)."""
    d1, d2 = _cross(p3, p4, p1), _cross(p3, p4, p2)
    d3, d4 = _cross(p1, p2, p3), _cross(p1, p2, p4)
    if ((d1 > eps and d2 < -eps) or (d1 < -eps and d2 > eps)) and (
        (d3 > eps and d4 < -eps) or (d3 < -eps and d4 > eps)
    ):
        return True

    def on(p, q, r, d):  # r on segment pq, given collinearity measure d
        return abs(d) <= eps and min(p[0], q[0]) - eps <= r[0] <= max(p[0], q[0]) + eps and (
            min(p[1], q[1]) - eps <= r[1] <= max(p[1], q[1]) + eps
        )

    return on(p3, p4, p1, d1) or on(p3, p4, p2, d2) or on(p1, p2, p3, d3) or on(p1, p2, p4, d4)


def _edge_pairs_near(pts: list[tuple[float, float]], eps: float) -> list[tuple[int, int]]:
    """Non-adjacent edge pairs (i < j) of the closed polygon whose bounding boxes,
    grown by eps, meet; sorted by (i, j).  An STRtree keeps this O(n log n), so a
    polygon with many vertices is checked in a moment."""
    import numpy as np
    import shapely

    n = len(pts)
    P = np.asarray(pts, dtype=float)
    Q = np.roll(P, -1, axis=0)
    lo, hi = np.minimum(P, Q) - eps, np.maximum(P, Q) + eps
    boxes = shapely.box(lo[:, 0], lo[:, 1], hi[:, 0], hi[:, 1])
    a, b = shapely.STRtree(boxes).query(boxes)
    keep = (b >= a + 2) & ~((a == 0) & (b == n - 1))
    a, b = a[keep], b[keep]
    order = np.lexsort((b, a))
    return [(int(a[k]), int(b[k])) for k in order]


def _check_polygon(obj: SiteObject, source: str) -> None:
    raw = list(obj.polygon or [])
    # Indices refer to the file's vertex list; repeated consecutive vertices
    # (and a closing vertex equal to the first) are tolerated and skipped.
    idx: list[int] = []
    for i, p in enumerate(raw):
        if idx and tuple(raw[idx[-1]]) == tuple(p):
            continue
        idx.append(i)
    while len(idx) > 1 and tuple(raw[idx[-1]]) == tuple(raw[idx[0]]):
        idx.pop()
    distinct = len({tuple(p) for p in raw})
    label = _label(obj)
    if distinct < 3 or len(idx) < 3:
        raise MissionError(f"{source}: {label}: polygon needs at least 3 distinct vertices, got {distinct}")
    pts = [tuple(raw[i]) for i in idx]
    n = len(pts)
    scale = max(max(abs(c) for p in pts for c in p), 1.0)
    span = max(max(p[0] for p in pts) - min(p[0] for p in pts), max(p[1] for p in pts) - min(p[1] for p in pts))
    eps = 1e-12 * scale * max(span, 1.0)
    # Self-intersection: non-adjacent edges must not meet (first pair in vertex order).
    for i, j in _edge_pairs_near(pts, eps):
        a, c = pts[i], pts[j]
        if _segments_cross(a, pts[(i + 1) % n], c, pts[(j + 1) % n], eps):
            raise MissionError(
                f"{source}: {label}: polygon is self-intersecting: edge from vertex {idx[i]} {_fmt_pt(a)} "
                f"crosses edge from vertex {idx[j]} {_fmt_pt(c)}"
            )
    area2 = sum(pts[i][0] * pts[(i + 1) % n][1] - pts[(i + 1) % n][0] * pts[i][1] for i in range(n))
    if abs(area2) <= eps * span:
        raise MissionError(f"{source}: {label}: polygon has zero area (all vertices on one line)")
    sign = 1.0 if area2 > 0 else -1.0
    tol = 1e-9 * span * span
    for k in range(n):
        turn = _cross(pts[k - 1], pts[k], pts[(k + 1) % n]) * sign
        if turn < -tol:
            raise MissionError(
                f"{source}: {label}: polygon is not convex at vertex {idx[k]} {_fmt_pt(pts[k])}"
            )
        if turn <= tol:
            # Collinear here: reject a spike that doubles back on itself.
            u = (pts[k][0] - pts[k - 1][0], pts[k][1] - pts[k - 1][1])
            v = (pts[(k + 1) % n][0] - pts[k][0], pts[(k + 1) % n][1] - pts[k][1])
            if u[0] * v[0] + u[1] * v[1] < 0:
                raise MissionError(
                    f"{source}: {label}: polygon is not convex at vertex {idx[k]} {_fmt_pt(pts[k])} "
                    f"(the boundary doubles back)"
                )


def _shapes(objects: list[SiteObject]) -> list[Any]:
    from planner.shapes import shape_of  # planner.shapes imports this module

    return [shape_of(o) for o in objects]


def _check_spacing(
    objects: list[SiteObject],
    min_gap: float,
    source: str,
    *,
    what: str,
    skip_below: int = 0,
    geoms: list[Any] | None = None,
) -> None:
    """Pairwise gap >= min_gap (0: no overlap), via an STRtree of shape_of polygons.

    Pairs with both indices below ``skip_below`` are assumed already valid.
    """
    import numpy as np
    import shapely

    if len(objects) < 2:
        return
    if geoms is None:
        geoms = _shapes(objects)
    tree = shapely.STRtree(geoms)
    q_idx = np.arange(skip_below, len(geoms))
    if min_gap > 0:
        pairs = tree.query(np.asarray(geoms, dtype=object)[q_idx], predicate="dwithin", distance=min_gap)
    else:
        pairs = tree.query(np.asarray(geoms, dtype=object)[q_idx], predicate="intersects")
    a = q_idx[pairs[0]]
    b = pairs[1]
    keep = a != b
    a, b = a[keep], b[keep]
    if a.size == 0:
        return
    i = np.minimum(a, b)
    j = np.maximum(a, b)
    # Candidates in file order, so the first violation is deterministic.
    order = np.lexsort((j, i))
    limit = min_gap * (1.0 - _REL_TOL)
    for k in order:
        ii, jj = int(i[k]), int(j[k])
        if jj < skip_below:
            continue
        gi, gj = geoms[ii], geoms[jj]
        oi, oj = objects[ii], objects[jj]
        if gi.intersects(gj):
            raise MissionError(f"{source}: objects {oi.id!r} and {oj.id!r} overlap")
        d = gi.distance(gj)
        if d < limit:
            raise MissionError(
                f"{source}: object {oi.id!r} is {_fmt_gap(d, min_gap)} from {oj.id!r}; "
                f"objects must be at least {what} apart{_curve_note(d, min_gap, oi, oj)}"
            )


def _check_depot(
    position: tuple[float, float],
    objects: list[SiteObject],
    r_min: float,
    source: str,
    *,
    geoms: list[Any] | None = None,
) -> None:
    import shapely
    from shapely.geometry import Point as _P

    depot = _P(position)
    if geoms is None:
        geoms = _shapes(objects)
    tree = shapely.STRtree(geoms)
    hits = sorted(int(k) for k in tree.query(depot, predicate="dwithin", distance=r_min))
    limit = r_min * (1.0 - _REL_TOL)
    for k in hits:
        g, obj = geoms[k], objects[k]
        if g.covers(depot):
            raise MissionError(f"{source}: [depot] position {_fmt_pt(position)} is inside {_label(obj)}")
        d = g.distance(depot)
        if d < limit:
            raise MissionError(
                f"{source}: [depot] position {_fmt_pt(position)} is {_fmt_gap(d, r_min)} from {_label(obj)}; "
                f"the depot must be at least r_min = {r_min:.2f} from every object{_curve_note(d, r_min, obj)}"
            )


def _fmt_gap(d: float, limit: float) -> str:
    """Two decimals, or more when two would round up to the limit itself."""
    for digits in (2, 4, 6):
        text = f"{d:.{digits}f}"
        if float(text) < limit:
            return text
    return f"{d:.9f}"


def _curve_note(d: float, limit: float, *objs: SiteObject) -> str:
    if d > limit * 0.99 and any(o.polygon is None for o in objs):
        return " (circles and ellipses are measured by their circumscribed 128-gons, see planner.shapes)"
    return ""
