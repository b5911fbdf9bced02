"""The Foxglove scene builders and the schema flattener, checked against the official
Foxglove JSON Schemas and the Foxglove JSON-Schema reader rules (validate_mcap.py)."""

from __future__ import annotations

import importlib.util
import json
import math
import sys
from typing import Any

import jsonschema
import msgspec
import pytest
import shapely

from executive import messages as m
from executive import scene
from executive.foxglove_schemas import FOXGLOVE_SCHEMAS
from executive.mcap_schema import SchemaFlattenError, flatten_schema, schema_for
from executive.recorder import LIVELINESS_SCHEMA, MALFORMED_SCHEMA, STATS_SCHEMA
from executive.security.redact import redact
from planner.graph import build_graph
from planner.mission import Circle, SiteObject
from planner.shapes import shape_of
from tests.common import CANONICAL, mission_from, shared_path
from tests.executive.recorder_support import SCHEMAS_DIR, VALIDATOR


def _official(name: str) -> jsonschema.Validator:
    with open(shared_path(SCHEMAS_DIR) / f"{name.split('.')[1]}.json", encoding="utf-8") as f:
        return jsonschema.Draft202012Validator(json.load(f))


def _validator_module():
    if "validate_mcap" not in sys.modules:
        spec = importlib.util.spec_from_file_location("validate_mcap", shared_path(VALIDATOR))
        mod = importlib.util.module_from_spec(spec)
        sys.modules["validate_mcap"] = mod  # dataclasses look their module up while it loads
        spec.loader.exec_module(mod)
    return sys.modules["validate_mcap"]


def _assert_valid(name: str, obj: dict) -> None:
    text = json.dumps(obj, allow_nan=False)  # raises on NaN / Infinity
    errors = list(_official(name).iter_errors(json.loads(text)))
    assert not errors, [e.message for e in errors[:3]]


def _numbers(node: Any):
    if isinstance(node, dict):
        for v in node.values():
            yield from _numbers(v)
    elif isinstance(node, list):
        for v in node:
            yield from _numbers(v)
    elif isinstance(node, float):
        yield node


@pytest.fixture(scope="module")
def site():
    mission = mission_from(CANONICAL, robots=2)
    return mission, build_graph(mission)


def test_embedded_schemas_are_the_official_ones():
    schemas_dir = shared_path(SCHEMAS_DIR)
    for name, schema in FOXGLOVE_SCHEMAS.items():
        with open(schemas_dir / f"{name.split('.')[1]}.json", encoding="utf-8") as f:
            assert json.load(f) == schema, name


def test_site_update_is_valid_and_complete(site):
    mission, graph = site
    upd = scene.site_update(1_700_000_000_123_456_789, mission.objects, 5.0, 25.0, graph)
    _assert_valid("foxglove.SceneUpdate", upd)
    ids = [e["id"] for e in upd["entities"]]
    assert len(ids) == len(set(ids)) and all(ids)
    assert all(e["frame_id"] == scene.FRAME for e in upd["entities"])
    for obj in mission.objects:
        assert f"object/{obj.id}" in ids and f"band/{obj.id}" in ids
    by_id = {e["id"]: e for e in upd["entities"]}
    n_required = sum(e.required for e in graph.edges)
    assert len(by_id["edges/required"]["lines"]) == n_required
    n_conn_segments = sum(len(e.waypoints) - 1 for e in graph.edges if not e.required)
    (conn,) = by_id["edges/connectivity"]["lines"]
    assert conn["type"] == 2 and len(conn["points"]) == 2 * n_conn_segments
    assert conn["color"]["a"] < by_id["edges/required"]["lines"][0]["color"]["a"]  # faint
    assert "depot" in by_id
    t = upd["entities"][0]["timestamp"]
    assert (t["sec"], t["nsec"]) == (1_700_000_000, 123_456_789)


def _per_object(site):
    """(object, its polygon, the site entities by id) for each object of the site."""
    mission, graph = site
    upd = scene.site_update(0, mission.objects, 5.0, 25.0, graph)
    by_id = {e["id"]: e for e in upd["entities"]}
    return [(obj, shape_of(obj), by_id) for obj in mission.objects]


def test_filled_objects_cover_exactly_the_object(site):
    for obj, poly, by_id in _per_object(site):
        (tri,) = by_id[f"object/{obj.id}"]["triangles"]
        pts = [(p["x"], p["y"]) for p in tri["points"]]
        assert len(pts) % 3 == 0
        tris = [shapely.Polygon(pts[i:i + 3]) for i in range(0, len(pts), 3)]
        assert sum(t.area for t in tris) == pytest.approx(poly.area, rel=1e-6)
        assert shapely.union_all(tris).symmetric_difference(poly).area < 1e-6 * poly.area


def test_band_curves_sit_at_r_min_and_r_max(site):
    for obj, poly, by_id in _per_object(site):
        smin, smax = by_id[f"band/{obj.id}"]["lines"]
        assert smin["type"] == smax["type"] == 1  # closed loops
        for curve, r in ((smin, 5.0), (smax, 25.0)):
            d = [poly.exterior.distance(shapely.Point(p["x"], p["y"])) for p in curve["points"]]
            assert min(d) >= r * (1 - 1e-3) and max(d) <= r * 1.01


def test_site_without_graph_or_band():
    upd = scene.site_update(0, CANONICAL[:1], None, None, None)
    _assert_valid("foxglove.SceneUpdate", upd)
    assert [e["id"] for e in upd["entities"]] == [f"object/{CANONICAL[0].id}"]


def test_plan_update_replaces_and_deletes():
    tours = {"r1": (3, [(0.0, 0.0), (10.0, 0.0), (10.0, 5.0)], 15.0), "r2": (3, [(0.0, 0.0)], 0.0)}
    upd = scene.plan_update(5, tours, removed=["r3"], scale=0.5)
    _assert_valid("foxglove.SceneUpdate", upd)
    ids = [e["id"] for e in upd["entities"]]
    assert ids == ["tour/r1", "tour/r2"]
    assert upd["deletions"] == [{"timestamp": {"sec": 0, "nsec": 5}, "type": 0, "id": "tour/r3"}]
    r1 = upd["entities"][0]
    assert [(p["x"], p["y"]) for p in r1["lines"][0]["points"]] == tours["r1"][1]
    assert {"key": "plan_seq", "value": "3"} in r1["metadata"]
    assert upd["entities"][1]["lines"] == []  # a one-point tour draws no line
    c1, c2 = (upd["entities"][i]["lines"][0]["color"] if upd["entities"][i]["lines"] else None for i in (0, 1))
    assert c1 is not None and (c1["r"], c1["g"], c1["b"]) == pytest.approx(scene.robot_colour("r1"))


def test_robot_colours_distinct_and_stable():
    cols = [scene.robot_colour(f"r{i}") for i in range(1, 11)]
    assert len(set(cols)) == 10
    assert scene.robot_colour("alpha") == scene.robot_colour("alpha")


def test_robots_update_never_writes_nan():
    views = [scene.RobotView("r1", 1.0, 2.0, math.pi / 2, "driving", [(0.0, 0.0), (0.5, 1.0)]),
             scene.RobotView("r2", float("nan"), float("inf"), float("nan"), "home", [], lost=True)]
    upd = scene.robots_update(7, views, scale=1.0)
    _assert_valid("foxglove.SceneUpdate", upd)
    assert all(math.isfinite(v) for v in _numbers(upd))
    r1, r2 = upd["entities"]
    q = r1["arrows"][0]["pose"]["orientation"]
    assert math.hypot(q["x"], q["y"], q["z"], q["w"]) == pytest.approx(1.0)
    assert 2 * math.atan2(q["z"], q["w"]) == pytest.approx(math.pi / 2)
    assert len(r1["lines"][0]["points"]) == 3  # trail + current position
    assert r2["lines"] == [] and {"key": "lost", "value": "true"} in r2["metadata"]


def test_log_and_transform():
    _assert_valid("foxglove.Log", scene.log_message(10**18, scene.LOG_WARNING, "lost r2", "supervisor"))
    tf = scene.frame_transform(0)
    _assert_valid("foxglove.FrameTransform", tf)
    assert (tf["parent_frame_id"], tf["child_frame_id"]) == (scene.ROOT_FRAME, scene.FRAME)


# --- schema flattener --------------------------------------------------------------------

_ALL_TYPES = [m.Heartbeat, m.Pose, m.Progress, m.TourReport, m.AgentState, m.Assignment, m.GraphMessage,
              m.Control, m.Reply, m.MissionStatus, m.MissionEvent, m.CommandRecord, m.Command]


def _walk_keys(node: Any):
    if isinstance(node, dict):
        for k, v in node.items():
            yield k, v
            yield from _walk_keys(v)
    elif isinstance(node, list):
        for v in node:
            yield from _walk_keys(v)


@pytest.mark.parametrize("tp", _ALL_TYPES, ids=lambda t: getattr(t, "__name__", "Command"))
def test_flattened_schemas_pass_the_foxglove_reader_rules(tp):
    lint = _validator_module().lint_foxglove_json_schema
    schema = schema_for(tp)
    problems, used_ref = lint(schema)
    assert problems == [] and not used_ref
    for k, v in _walk_keys(schema):
        assert k not in ("$ref", "$defs", "anyOf", "oneOf", "allOf", "prefixItems")
        if k == "type":
            assert isinstance(v, (str, dict)) and v != "null"
    jsonschema.Draft202012Validator.check_schema(schema)


def _samples() -> list[Any]:
    from tests.executive.recorder_support import mission_traffic

    tr = mission_traffic(spacing=20.0)
    out = [v for op, _k, v in tr.ops if op == "put"]
    out.append(m.GraphMessage(mission="x", digest="d", speed=1.0, graph=tr.graph))
    out.append(m.Reply(ok=False, command="Status", message="m", status=out[-2] if isinstance(out[-2], m.MissionStatus)
                       else None))
    out.append(m.CommandRecord(command=m.AddObject(objects=[SiteObject(id="o", circle=Circle(center=(1, 2), radius=3)),
                                                            SiteObject(id="p", polygon=[(0, 0), (1, 0), (0, 1)])]),
                               reply=m.Reply(ok=True, command="AddObject", message="")))
    out.append(m.CommandRecord(command=m.Ignore(ids=["a"]), reply=m.Reply(ok=True, command="Ignore", message="")))
    out.append(m.AgentState(robot="r", plan_seq=1, state="home", assigned=[], edges_done=[1], tour_index=0, edge=-1,
                            to_vertex=0, x=0, y=0, graph_digest=""))
    out.append(m.Control(seq=1, paused=True))
    return out


def test_every_encoded_message_validates_against_its_flattened_schema():
    samples = _samples()
    seen = set()
    for msg in samples:
        schema = schema_for(type(msg))
        obj = json.loads(m.encode(msg))
        errors = list(jsonschema.Draft202012Validator(schema).iter_errors(obj))
        assert not errors, (type(msg).__name__, [e.message for e in errors[:3]])
        seen.add(type(msg))
    assert len(seen) >= 10
    # every command variant validates against the merged Command union schema
    union = jsonschema.Draft202012Validator(schema_for(m.Command))
    for cmd in (m.Status(), m.RobotRemove(robot="r1"), m.RobotAdd(count=2), m.Ignore(ids=["x"]), m.Pause(),
                m.Resume(), m.Abort(), m.Replan()):
        assert not list(union.iter_errors(json.loads(m.encode(cmd))))


def test_flattened_schema_still_rejects_wrong_types():
    v = jsonschema.Draft202012Validator(schema_for(m.Pose))
    good = json.loads(m.encode(m.Pose(robot="r1", x=1, y=2, heading=0, plan_seq=1, state="driving", remaining=0)))
    assert not list(v.iter_errors(good))
    for field, bad in (("x", "one"), ("plan_seq", 1.5), ("state", "flying"), ("robot", None), ("type", "Heartbeat")):
        assert list(v.iter_errors({**good, field: bad})), field
    assert list(v.iter_errors({k: val for k, val in good.items() if k != "x"}))  # required field missing


class Node(msgspec.Struct):
    name: str
    children: list["Node"] = []


class Holder(msgspec.Struct):
    opt: int | None
    pairs: list[tuple[float, float]]
    mixed: tuple[int, str]
    flat: tuple[float, float]
    tags: dict[str, int]
    level: int = 0


def test_flattener_rules():
    s = flatten_schema(msgspec.json.schema(Holder))
    props = s["properties"]
    assert set(props) == {"flat", "tags", "level"}
    assert props["flat"] == {"type": "array", "items": {"type": "number"}, "minItems": 2, "maxItems": 2}
    assert props["tags"]["additionalProperties"] == {"type": "integer"}
    assert s["required"] == ["flat", "tags"]
    for name in ("opt", "pairs", "mixed"):
        assert name in s["description"]
    # the dropped fields are unconstrained: a message using them validates
    v = jsonschema.Draft202012Validator(s)
    assert not list(v.iter_errors({"opt": None, "pairs": [[1, 2]], "mixed": [1, "a"], "flat": [1, 2], "tags": {}}))
    rec = flatten_schema(msgspec.json.schema(Node))
    assert "children" not in rec["properties"] and "recursive" in rec["description"]
    with pytest.raises(SchemaFlattenError, match="root"):
        flatten_schema(msgspec.json.schema(list[int]))
    with pytest.raises(SchemaFlattenError, match="root"):
        flatten_schema(msgspec.json.schema(int | None))


@pytest.mark.parametrize("schema", [LIVELINESS_SCHEMA, MALFORMED_SCHEMA, STATS_SCHEMA])
def test_recorder_own_schemas_pass_the_reader_rules(schema):
    problems, used_ref = _validator_module().lint_foxglove_json_schema(schema)
    assert problems == [] and not used_ref
    jsonschema.Draft202012Validator.check_schema(schema)


def test_redact_hides_secrets_and_private_keys():
    conf = {"transport": {"auth": {"usrpwd": {"user": "bob", "password": "hunter2", "dictionary_file": "/etc/d"},
                                   "pubkey": {"private_key_pem": "-----BEGIN RSA PRIVATE KEY-----\nabc",
                                              "public_key_file": "/k.pub", "private_key_file": None}},
                          "link": {"tls": {"listen_private_key": "/etc/k.pem", "root_ca_certificate": "/ca.pem",
                                           "connect_private_key_base64": "QUJD"}}},
            "access_control": {"rules": [{"key_exprs": ["bcov/**"], "id": "r"}]},
            "plugins": {"x": {"api_token": "t0k", "note": "-----BEGIN PRIVATE KEY----- xyz"}}}
    out = redact(conf)
    text = json.dumps(out)
    for secret in ("hunter2", "abc", "QUJD", "t0k", "xyz", "/etc/k.pem"):
        assert secret not in text
    assert out["transport"]["auth"]["usrpwd"]["user"] == "bob"
    assert out["transport"]["link"]["tls"]["root_ca_certificate"] == "/ca.pem"
    assert out["access_control"]["rules"][0]["key_exprs"] == ["bcov/**"]
    assert out["transport"]["auth"]["pubkey"]["private_key_file"] is None  # nothing to hide
    assert conf["transport"]["auth"]["usrpwd"]["password"] == "hunter2"  # input not mutated


def test_scene_period_is_the_pose_rate_for_a_few_robots_and_bounded_for_many():
    from executive.recorder import RecorderConfig, scene_period

    cfg = RecorderConfig(output="unused.mcap")
    assert scene_period(cfg.scene_rate, cfg.scene_budget, 3) == pytest.approx(0.1)  # 10 Hz: smooth replay
    for n in (1, 5, 10, 20, 50, 200):
        per_second = 1.0 / scene_period(cfg.scene_rate, cfg.scene_budget, n)
        assert per_second <= cfg.scene_rate + 1e-9
        assert n * per_second <= max(cfg.scene_budget, n) + 1e-9  # bounded entities per second
        assert per_second >= min(1.0, cfg.scene_rate) - 1e-9
    assert scene_period(0.5, 50.0, 1) == pytest.approx(2.0)  # an explicit slow rate is kept


def test_zenoh_config_metadata_hides_passwords_and_private_keys(tmp_path):
    """A real zenoh.Config read from a file with a password, a TLS private key path and key text."""
    import zenoh

    from executive.recorder import zenoh_config_metadata

    conf_file = tmp_path / "recorder.json5"
    conf_file.write_text("{ mode: 'client', connect: { endpoints: ['tcp/127.0.0.1:7447'] },\n"
                         "  scouting: { multicast: { enabled: false } },\n"
                         "  transport: { auth: { usrpwd: { user: 'operator', password: 's3cret-pw' } },\n"
                         "    link: { tls: { connect_private_key: '/keys/recorder-secret.key',\n"
                         "                   connect_certificate: '/keys/recorder.pem',\n"
                         "                   connect_private_key_base64: 'UFJJVkFURUtFWVRFWFQ=' } } } }\n")
    md = zenoh_config_metadata(zenoh.Config.from_file(str(conf_file)), str(conf_file))
    assert md["source"] == str(conf_file)
    text = json.dumps(md)
    for secret in ("s3cret-pw", "recorder-secret.key", "UFJJVkFURUtFWVRFWFQ="):  # password, key path, key text
        assert secret not in text, secret
    conf = json.loads(md["config"])
    tls = conf["transport"]["link"]["tls"]
    assert tls["connect_private_key"] == "<redacted>" and tls["connect_certificate"] == "/keys/recorder.pem"
    usrpwd = conf["transport"]["auth"]["usrpwd"]
    assert usrpwd["user"] == "operator" and usrpwd["password"] == "<redacted>"
    assert conf["connect"]["endpoints"] == ["tcp/127.0.0.1:7447"]
