"""Mission files: reading and decoding the site, the sensor band and the team (Section II).

A mission is TOML decoded into the strict msgspec Structs of
:mod:`planner.schema` (unknown fields are errors, constraints are types; they
are re-exported here).  ``load`` adds the geometric preconditions of the method
(:mod:`planner.preconditions`; Williams & Burdick, ICRA 2006, Section II, and
Section III which relies on them): convex objects, at least 2*r_min apart, and
a depot in free space.  Every violation raises one ``MissionError`` whose
message names the file, the object id or the field, and what is wrong; the
first violation found is reported.

Module graph: schema <- shapes <- preconditions <- mission (one way).
"""

from __future__ import annotations

import math
import os
import re
import tomllib
from pathlib import Path
from typing import Any

import msgspec

from planner.errors import MissionError
from planner.preconditions import check_mission, check_new_objects, check_objects, check_spacing
from planner.schema import (
    MAX_MAGNITUDE,
    MAX_ROBOTS,
    Circle,
    Depot,
    Ellipse,
    Mission,
    ObjectFile,
    Point,
    Sensor,
    SiteObject,
    Team,
    mission_schema,
)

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
    "WORLD_SUFFIX",
    "mission_files",
]

WORLD_SUFFIX = "-world.toml"
"""A ``missions/`` file ending so is a world file (``[[objects]]`` only: ``start --world``), not a mission."""


def mission_files(folder: str | os.PathLike[str]) -> list[Path]:
    """The mission files of ``folder`` (``*.toml`` but the world files), sorted."""
    return sorted(p for p in Path(folder).glob("*.toml") if not p.name.endswith(WORLD_SUFFIX))


# --------------------------------------------------------------------------
# Loading and validation
# --------------------------------------------------------------------------

_SECTIONS = ("sensor", "depot", "team")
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
    check_mission(mission, source)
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
    check_mission(mission, source)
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
    check_objects(objects, source)
    if mission is not None:
        check_new_objects(mission, objects, source)
    else:
        # Without a sensor band, only overlap can be checked.
        check_spacing(objects, 0.0, source, what="0")
    return objects


def load_objects(path: str | os.PathLike[str], mission: Mission | None = None) -> list[SiteObject]:
    """Read an object file and validate it (see ``loads_objects``)."""
    source = os.fspath(path)
    return loads_objects(_read(source), source, mission)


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
