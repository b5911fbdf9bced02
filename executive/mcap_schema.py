"""Self-contained JSON Schemas for the MCAP flight recorder (issue 6).

``msgspec.json.schema`` output has a root ``$ref`` into ``$defs`` and writes
``Optional[T]`` as ``anyOf [T, null]``, tuples as ``prefixItems`` and tagged
unions as ``anyOf`` with a discriminator.  Foxglove's JSON-Schema reader (the
one ``validate_mcap.py`` ports) understands only a small subset: objects,
scalars, arrays of scalars or objects, enums with an explicit ``type``.

:func:`flatten_schema` rewrites a schema into that subset **without ever
rejecting a message the original schema accepts**: definitions are inlined,
homogeneous tuples become arrays of their item type, enums get an explicit
``type``, tagged unions of objects are merged into one object, and a property
that cannot be expressed (nullable, nested arrays, mixed types, recursion) is
left out of ``properties`` (so it is unconstrained) and named in the schema's
description.  The recorder stores these schemas with ``schema_encoding``
``jsonschema`` (the messages themselves are logged verbatim).
"""

from __future__ import annotations

import copy
import json
from typing import Any

import msgspec

__all__ = ["flatten_schema", "schema_for", "schema_bytes", "SchemaFlattenError"]

_SCALARS = ("boolean", "number", "integer", "string")


class SchemaFlattenError(ValueError):
    """The root of a schema cannot be expressed as a Foxglove-readable object."""


class _Unrepresentable(Exception):
    def __init__(self, why: str):
        super().__init__(why)
        self.why = why


def _resolve(node: Any, defs: dict, seen: frozenset) -> tuple[dict, frozenset]:
    while isinstance(node, dict) and "$ref" in node:
        ref = node["$ref"]
        if not isinstance(ref, str) or not ref.startswith("#/$defs/"):
            raise _Unrepresentable(f"unsupported $ref {ref!r}")
        if ref in seen:
            raise _Unrepresentable(f"recursive type {ref.rsplit('/', 1)[-1]}")
        seen = seen | {ref}
        name = ref[len("#/$defs/"):]
        if name not in defs:
            raise _Unrepresentable(f"$ref {ref!r} does not resolve")
        extra = {k: v for k, v in node.items() if k != "$ref"}
        node = {**defs[name], **extra}
    if not isinstance(node, dict):
        raise _Unrepresentable("schema node is not an object")
    return node, seen


def _enum_type(values: list) -> str:
    if values and all(isinstance(v, str) for v in values):
        return "string"
    if values and all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return "integer"
    if values and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        return "number"
    if values and all(isinstance(v, bool) for v in values):
        return "boolean"
    raise _Unrepresentable("enum of mixed or null values")


_KEEP = ("title", "description", "default", "minimum", "maximum", "exclusiveMinimum",
         "exclusiveMaximum", "multipleOf", "minLength", "maxLength", "pattern", "minItems",
         "maxItems", "format", "contentEncoding")


def _common(node: dict) -> dict:
    return {k: copy.deepcopy(node[k]) for k in _KEEP if k in node}


def _convert(node: Any, defs: dict, seen: frozenset) -> dict:
    node, seen = _resolve(node, defs, seen)
    for key in ("anyOf", "oneOf"):
        if key in node:
            return _convert_union(node, node[key], defs, seen)
    if "allOf" in node:
        raise _Unrepresentable("allOf")
    if "const" in node and "type" not in node:
        out = _common(node)
        out["type"] = _enum_type([node["const"]])
        out["enum"] = [node["const"]]
        return out
    if "enum" in node:
        t = node.get("type") or _enum_type(list(node["enum"]))
        if isinstance(t, list):
            raise _Unrepresentable("type list")
        out = _common(node)
        out["type"] = t
        out["enum"] = list(node["enum"])
        return out
    t = node.get("type")
    if isinstance(t, list):
        if len(t) == 1:
            t = t[0]
        else:
            raise _Unrepresentable(f"type list {t}")
    if t in _SCALARS:
        out = _common(node)
        out["type"] = t
        return out
    if t == "object":
        return _convert_object(node, defs, seen)
    if t == "array":
        return _convert_array(node, defs, seen)
    if t == "null":
        raise _Unrepresentable("null type")
    raise _Unrepresentable(f"type {t!r}")


def _convert_array(node: dict, defs: dict, seen: frozenset) -> dict:
    out = _common(node)
    out["type"] = "array"
    if "prefixItems" in node:
        items = [_convert(p, defs, seen) for p in node["prefixItems"]]
        if node.get("items") not in (False, None):
            items.append(_convert(node["items"], defs, seen))
        if not items or any(i != items[0] for i in items[1:]):
            raise _Unrepresentable("tuple of mixed item types")
        item = items[0]
    elif isinstance(node.get("items"), dict):
        item = _convert(node["items"], defs, seen)
    else:
        raise _Unrepresentable("array without an item schema")
    if item["type"] not in (*_SCALARS, "object"):
        raise _Unrepresentable(f"array of {item['type']} (nested arrays are not understood)")
    out["items"] = item
    return out


def _convert_object(node: dict, defs: dict, seen: frozenset) -> dict:
    out = _common(node)
    out["type"] = "object"
    props: dict[str, dict] = {}
    dropped: list[str] = []
    for name, sub in (node.get("properties") or {}).items():
        try:
            props[name] = _convert(sub, defs, seen)
        except _Unrepresentable as exc:
            dropped.append(f"{name} ({exc.why})")
    if props or "properties" in node:
        out["properties"] = props
    required = [r for r in node.get("required", ()) if r in props]
    if required:
        out["required"] = required
    extra = node.get("additionalProperties")
    if isinstance(extra, dict):
        try:
            out["additionalProperties"] = _convert(extra, defs, seen)
        except _Unrepresentable:
            pass  # unconstrained values: looser, never rejects a valid message
    elif extra is False and not dropped:
        out["additionalProperties"] = False
    if dropped:
        note = "Fields not described in this schema (present in messages): " + ", ".join(dropped) + "."
        out["description"] = (out["description"] + "\n" + note) if out.get("description") else note
    return out


def _convert_union(node: dict, alts: list, defs: dict, seen: frozenset) -> dict:
    resolved = []
    for alt in alts:
        a, s = _resolve(alt, defs, seen)
        if a.get("type") == "null":
            raise _Unrepresentable("nullable (Optional) value")
        resolved.append(_convert(a, defs, s))
    if not resolved:
        raise _Unrepresentable("empty union")
    if len(resolved) == 1:
        return resolved[0]
    if all(r["type"] == "object" for r in resolved):
        return _merge_objects(node, resolved)
    raise _Unrepresentable("union of different types")


def _merge_objects(node: dict, objs: list[dict]) -> dict:
    """Tagged union -> one object: a property is kept when every variant that has it
    agrees on its schema (enums are unioned); required = fields every variant requires."""
    out = _common(node)
    out["type"] = "object"
    names: list[str] = []
    for o in objs:
        for n in o.get("properties", {}):
            if n not in names:
                names.append(n)
    props: dict[str, dict] = {}
    dropped: list[str] = []
    for n in names:
        subs = [o["properties"][n] for o in objs if n in o.get("properties", {})]
        if all("enum" in s for s in subs) and len({s["type"] for s in subs}) == 1:
            merged = dict(subs[0])
            merged.pop("default", None)
            merged.pop("title", None)
            merged["enum"] = sorted({v for s in subs for v in s["enum"]}, key=str)
            props[n] = merged
            continue
        stripped = [{k: v for k, v in s.items() if k not in ("title", "description", "default")} for s in subs]
        if all(s == stripped[0] for s in stripped[1:]):
            props[n] = subs[0]
        else:
            dropped.append(f"{n} (differs between variants)")
    out["properties"] = props
    required = set.intersection(*(set(o.get("required", ())) for o in objs))
    req = [n for n in names if n in required and n in props]
    if req:
        out["required"] = req
    variants = [o.get("title") for o in objs if o.get("title")]
    note = "One of: " + ", ".join(variants) + "." if variants else ""
    if dropped:
        note += " Fields not described in this schema (present in messages): " + ", ".join(dropped) + "."
    if note.strip():
        out["description"] = (out["description"] + "\n" + note.strip()) if out.get("description") else note.strip()
    return out


def _drop_required(node: Any, names: set[str]) -> None:
    if isinstance(node, dict):
        if isinstance(node.get("required"), list):
            node["required"] = [r for r in node["required"] if r not in names]
            if not node["required"]:
                del node["required"]
        for v in node.values():
            _drop_required(v, names)
    elif isinstance(node, list):
        for v in node:
            _drop_required(v, names)


def flatten_schema(schema: dict, *, optional: tuple[str, ...] = ()) -> dict:
    """Return a self-contained copy of ``schema`` (as produced by ``msgspec.json.schema``)
    in the subset Foxglove reads: no ``$ref``/``$defs``, no ``anyOf``, no ``null``, no
    type lists, enums typed.  Names in ``optional`` are removed from the root's
    ``required`` lists at every level (msgspec accepts a missing tag field).  Raises
    :class:`SchemaFlattenError` if the root is not an object or a union of objects."""
    defs = schema.get("$defs", {})
    root = {k: v for k, v in schema.items() if k != "$defs"}
    try:
        out = _convert(root, defs, frozenset())
    except _Unrepresentable as exc:
        raise SchemaFlattenError(f"schema root cannot be flattened: {exc.why}") from None
    if out.get("type") != "object":
        raise SchemaFlattenError(f"schema root is {out.get('type')!r}, expected an object")
    if optional:
        _drop_required(out, set(optional))
    out["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    return out


def schema_for(tp: Any) -> dict:
    """Flattened JSON Schema of a msgspec type (a Struct or a tagged union of Structs).
    The tag field is optional in the result, as msgspec's decoder does not require it."""
    tag_fields: set[str] = set()
    members = getattr(tp, "__args__", None) or (tp,)
    for m in members:
        cfg = getattr(m, "__struct_config__", None)
        if cfg is not None and cfg.tag_field:
            tag_fields.add(cfg.tag_field)
    return flatten_schema(msgspec.json.schema(tp), optional=tuple(sorted(tag_fields)))


def schema_bytes(schema: dict) -> bytes:
    """Compact, deterministic JSON bytes of a schema (for ``register_schema``)."""
    return json.dumps(schema, separators=(",", ":"), sort_keys=True, allow_nan=False).encode()
