"""Mission loading and validation (planner.mission): every documented bad input,
the shipped missions, the seeded random-mission generator, object files."""

from __future__ import annotations

import contextlib
import importlib.util
import io
import math
import random
import re
import tomllib

import msgspec
import pytest
import shapely
from shapely.ops import unary_union

from planner.errors import MissionError
from planner.mission import (
    Circle,
    Mission,
    SiteObject,
    check_new_objects,
    load,
    load_objects,
    loads,
    loads_objects,
    mission_schema,
    validate,
)
from planner.shapes import shape_of
from tests.common import (
    CANONICAL,
    CIRCLE,
    ELLIPSE,
    ROOT,
    SHIPPED_MISSIONS,
    SPACING_MARGIN,
    SQUARE,
    TRIANGLE,
    UNIT_SQUARE,
    circle,
    mission_from,
    random_mission,
    regular_polygon,
    square,
    translated,
)
from tests.mission_cases import BAD_CASES, BASE

CASE_IDS = [c[0] for c in BAD_CASES]


def _regions(mission: Mission) -> list[set[str]]:
    """Inspection regions (Section III): components of the union of r_max regions, as id sets."""
    geoms = [shape_of(o) for o in mission.objects]
    union = unary_union([g.buffer(mission.sensor.r_max) for g in geoms])
    parts = list(getattr(union, "geoms", [union]))
    return [{o.id for o, g in zip(mission.objects, geoms) if part.intersects(g)} for part in parts]


def _min_gap(mission: Mission) -> float:
    geoms = [shape_of(o) for o in mission.objects]
    return min(
        (geoms[i].distance(geoms[j]) for i in range(len(geoms)) for j in range(i + 1, len(geoms))),
        default=math.inf,
    )


# ---- bad inputs ------------------------------------------------------------------


def test_base_case_is_valid():
    m = loads(BASE, "base.toml")
    assert [o.id for o in m.objects] == ["tank-1", "shed", "silo"]


@pytest.mark.parametrize(("case_id", "text", "pattern"), BAD_CASES, ids=CASE_IDS)
def test_bad_mission_raises_named_error(case_id, text, pattern):
    with pytest.raises(MissionError, match=pattern) as info:
        loads(text, f"missions/{case_id}.toml")
    message = str(info.value)
    assert message.startswith(f"missions/{case_id}.toml: ")
    assert "\n" not in message


@pytest.mark.parametrize(("case_id", "text", "pattern"), BAD_CASES, ids=CASE_IDS)
def test_bad_mission_file_raises_named_error(tmp_path, case_id, text, pattern):
    path = tmp_path / f"{case_id}.toml"
    path.write_text(text)
    with pytest.raises(MissionError, match=pattern) as info:
        load(path)
    assert str(info.value).startswith(f"{path}: ")


def test_missing_file_is_named(tmp_path):
    path = tmp_path / "nope.toml"
    with pytest.raises(MissionError, match=re.escape(f"{path}: no such file")):
        load(path)


def test_directory_is_not_a_mission(tmp_path):
    with pytest.raises(MissionError, match="is a directory"):
        load(tmp_path)


def test_not_utf8_gives_line(tmp_path):
    path = tmp_path / "bin.toml"
    path.write_bytes(b'name = "x"\n\n\xff\xfe = 1\n')
    with pytest.raises(MissionError, match=r"not valid TOML: not UTF-8 text \(line 3\)"):
        load(path)


def test_first_error_only_is_reported():
    # Two spacing problems and a bad depot: the first object pair (in file order) is named.
    text = BASE.replace("position = [0.0, 0.0]", "position = [50.0, 40.0]").replace(
        "[100.0, 10.0], [100.0, 25.0], [80.0, 25.0]", "[100.0, 10.0], [100.0, 25.0], [55.0, 25.0]"
    )
    with pytest.raises(MissionError, match=r"^m: object 'tank-1' is \d+\.\d\d from 'shed'") as info:
        loads(text, "m")
    assert "depot" not in str(info.value)


@pytest.mark.parametrize("gap", [10.0, 10.5, 30.0])
def test_polygons_at_or_beyond_two_r_min_are_valid(gap):
    a = square("a", (20.0, 20.0), 10.0)
    b = translated(a, 10.0 + gap, 0.0, id="b")
    m = mission_from([a, b])
    assert _min_gap(m) == pytest.approx(gap)


@pytest.mark.parametrize("gap", [0.0, 5.0, 9.99])
def test_polygons_closer_than_two_r_min_name_both_and_distance(gap):
    a = square("a", (20.0, 20.0), 10.0)
    b = translated(a, 10.0 + gap, 0.0, id="b")
    pattern = "objects 'a' and 'b' overlap" if gap == 0.0 else rf"object 'a' is {gap:.2f} from 'b'; .* 2\*r_min = 10.00"
    with pytest.raises(MissionError, match=pattern):
        mission_from([a, b])


def test_spacing_rule_follows_r_min():
    a = square("a", (20.0, 20.0), 10.0)
    b = translated(a, 22.0, 0.0, id="b")  # gap 12
    mission_from([a, b], r_min=6.0)
    with pytest.raises(MissionError, match=r"object 'a' is 12.00 from 'b'; objects must be at least 2\*r_min = 14.00"):
        mission_from([a, b], r_min=7.0)


def test_near_limit_curved_gap_is_reported_with_enough_digits():
    # True circle gap is exactly 10, but the circumscribed 128-gon is a hair closer.
    a = circle("a", (30.0, 30.0), 8.0)
    b = square("b", (30.0 + 8.0 + 10.0 + 5.0, 30.0), 10.0)
    with pytest.raises(MissionError) as info:
        mission_from([a, b])
    distance = float(re.search(r"is (\d+\.\d+) from", str(info.value)).group(1))
    assert distance < 10.0
    assert "circumscribed" in str(info.value)


def test_depot_rules_name_the_object():
    objs = [square("shed", (30.0, 30.0), 10.0)]
    mission_from(objs, depot=(30.0, 20.0))  # exactly r_min from the bottom edge
    with pytest.raises(MissionError, match=r"\[depot\] position \(30, 21\) is 4.00 from object 'shed'"):
        mission_from(objs, depot=(30.0, 21.0))
    with pytest.raises(MissionError, match=r"\[depot\] position \(30, 30\) is inside object 'shed'"):
        mission_from(objs, depot=(30.0, 30.0))


def test_validate_checks_structs_built_in_code():
    good = mission_from(CANONICAL)
    assert validate(good) is good
    bad_radius = msgspec.structs.replace(good, objects=[SiteObject(id="c", circle=Circle(center=(50.0, 50.0), radius=-1.0))])
    with pytest.raises(MissionError, match=r"object 'c' circle.radius: must be > 0.0, got -1.0"):
        validate(bad_radius, "code")
    bad_nan = msgspec.structs.replace(good, objects=[circle("c", (math.nan, 50.0), 3.0)])
    with pytest.raises(MissionError, match=r"object 'c' circle.center\[0\]: must be a finite number, got nan"):
        validate(bad_nan, "code")


def test_inputs_are_not_mutated():
    objs = list(CANONICAL)
    before = msgspec.json.encode(objs)
    mission_from(objs)
    assert msgspec.json.encode(objs) == before


# ---- property: the STRtree check agrees with brute force ------------------------


@pytest.mark.parametrize("seed", range(40))
def test_spacing_check_agrees_with_brute_force(seed):
    rng = random.Random(1000 + seed)
    mission = random_mission(rng, rng.randint(2, 25), tight=True)
    objs = list(mission.objects)
    j = rng.randrange(len(objs))
    geoms = [shape_of(o) for o in objs]
    # Pull object j toward its nearest neighbour by a random amount (sometimes none).
    others = [i for i in range(len(objs)) if i != j]
    i = min(others, key=lambda k: geoms[k].distance(geoms[j]))
    ci, cj = geoms[i].centroid, geoms[j].centroid
    step = rng.uniform(0.0, 8.0) if rng.random() < 0.8 else 0.0
    d = math.hypot(ci.x - cj.x, ci.y - cj.y)
    objs[j] = translated(objs[j], (ci.x - cj.x) / d * step, (ci.y - cj.y) / d * step)
    moved = [shape_of(o) for o in objs]
    r_min = mission.sensor.r_min
    bad_pairs = [
        (a, b)
        for a in range(len(objs))
        for b in range(a + 1, len(objs))
        if moved[a].distance(moved[b]) < 2 * r_min * (1 - 1e-9)
    ]
    bad_depot = any(g.distance(shapely.Point(0, 0)) < r_min for g in moved)
    candidate = msgspec.structs.replace(mission, objects=objs)
    if not bad_pairs and not bad_depot:
        validate(candidate)
        return
    with pytest.raises(MissionError) as info:
        validate(candidate, "moved")
    message = str(info.value)
    if bad_pairs:
        a, b = bad_pairs[0]  # the first pair in file order is the one reported
        assert f"{objs[a].id!r}" in message and f"{objs[b].id!r}" in message
        assert "overlap" in message or "2*r_min" in message
    else:
        assert "[depot]" in message


# ---- schema ------------------------------------------------------------------------


def test_schema_describes_mission():
    schema = mission_schema()
    mission_def = schema["$defs"]["Mission"]
    assert set(mission_def["properties"]) == set(Mission.__struct_fields__)
    assert set(mission_def["required"]) == {"name", "sensor", "depot", "team", "objects"}
    assert schema["$defs"]["Circle"]["additionalProperties"] is False
    jsonschema = pytest.importorskip("jsonschema")
    for path in SHIPPED_MISSIONS:
        jsonschema.validate(tomllib.loads(path.read_text()), schema)  # what an editor checks


# ---- shipped missions --------------------------------------------------------------


def test_the_four_missions_are_shipped():
    names = {p.name for p in SHIPPED_MISSIONS}
    assert {"sparse.toml", "dense.toml", "lone.toml", "field-120.toml"} <= names


@pytest.mark.parametrize("path", SHIPPED_MISSIONS, ids=[p.name for p in SHIPPED_MISSIONS])
def test_shipped_mission_validates_and_has_header(path):
    mission = load(path)
    assert len(mission.objects) >= 1
    assert path.read_text().startswith("#")


def test_sparse_mission_is_like_fig_3():
    m = load(ROOT / "missions" / "sparse.toml")
    assert (m.sensor.r_min, m.sensor.r_max, m.team.robots, m.team.speed) == (5.0, 25.0, 3, 2.0)
    assert 10 <= len(m.objects) <= 12
    kinds = {k for o in m.objects for k in ("circle", "polygon", "ellipse") if getattr(o, k) is not None}
    assert kinds == {"circle", "polygon", "ellipse"}
    regions = _regions(m)
    assert len(regions) >= 3
    assert all(2 <= len(r) <= 4 for r in regions)
    ids = {o.id for o in m.objects}
    centre = {i for i in ids if i.startswith("centre-")}
    assert centre in regions
    # The three rightmost objects (by their rightmost point) are east-1..3, one region.
    right = sorted(m.objects, key=lambda o: shape_of(o).bounds[2])[-3:]
    assert {o.id for o in right} == {"east-1", "east-2", "east-3"}
    assert {"east-1", "east-2", "east-3"} in regions
    # Depot at a corner of the site's bounding box.
    minx, miny, _, _ = unary_union([shape_of(o) for o in m.objects]).bounds
    assert m.depot.position[0] <= minx and m.depot.position[1] <= miny


def test_dense_mission_is_one_region():
    m = load(ROOT / "missions" / "dense.toml")
    assert (m.sensor.r_min, m.sensor.r_max) == (5.0, 50.0)
    assert 8 <= len(m.objects) <= 12
    assert len(_regions(m)) == 1


def test_lone_mission_has_one_object():
    assert len(load(ROOT / "missions" / "lone.toml").objects) == 1


def test_field_120_is_large_and_mixed():
    m = load(ROOT / "missions" / "field-120.toml")
    assert len(m.objects) >= 100
    for kind in ("circle", "polygon", "ellipse"):
        assert sum(getattr(o, kind) is not None for o in m.objects) >= 10


def test_generator_reproduces_field_120():
    spec = importlib.util.spec_from_file_location("generate_field", ROOT / "missions" / "generate_field.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert module.main(["--seed", "7", "--objects", "120"]) == 0
    assert out.getvalue() == (ROOT / "missions" / "field-120.toml").read_text()
    small = io.StringIO()
    with contextlib.redirect_stdout(small):
        module.main(["--seed", "3", "--objects", "15"])
    assert len(loads(small.getvalue(), "gen").objects) == 15


# ---- tests/common.py -------------------------------------------------------------


def test_canonical_shapes():
    mission_from(CANONICAL)
    for obj in CANONICAL:
        mission_from([obj])
    assert shape_of(UNIT_SQUARE).area == pytest.approx(1.0)
    assert shape_of(SQUARE).area == pytest.approx(400.0)
    assert shape_of(CIRCLE).area == pytest.approx(math.pi * 100.0, rel=1e-3)
    assert shape_of(ELLIPSE).area == pytest.approx(math.pi * 72.0, rel=1e-3)
    assert shape_of(TRIANGLE).is_valid and shape_of(TRIANGLE).area > 0
    assert shape_of(regular_polygon("h", (0.0, 0.0), 10.0, 6)).area == pytest.approx(1.5 * math.sqrt(3) * 100.0)


@pytest.mark.parametrize("tight", [False, True])
def test_random_mission_is_valid_for_200_seeds(tight):
    near_limit = 0
    for seed in range(100):
        n = 1 + seed % 30
        m = random_mission(random.Random(seed * 2 + tight), n, tight=tight)
        assert len(m.objects) == n
        validate(m)
        # Independent oracle: brute-force gaps with the generator's margin.
        gap = _min_gap(m)
        assert gap >= 2 * m.sensor.r_min * SPACING_MARGIN * (1 - 1e-6)
        if n > 1 and gap < 2 * m.sensor.r_min * 1.2:
            near_limit += 1
        kinds = {k for o in m.objects for k in ("circle", "polygon", "ellipse") if getattr(o, k) is not None}
        if n >= 12:
            assert kinds == {"circle", "polygon", "ellipse"}
    if tight:
        assert near_limit >= 90  # tight fields really test spacing near 2*r_min


def test_random_mission_is_deterministic():
    a = random_mission(random.Random(5), 12, tight=True)
    b = random_mission(random.Random(5), 12, tight=True)
    c = random_mission(random.Random(6), 12, tight=True)
    assert msgspec.json.encode(a) == msgspec.json.encode(b)
    assert msgspec.json.encode(a) != msgspec.json.encode(c)


def test_random_mission_honours_r_min():
    m = random_mission(random.Random(1), 15, r_min=8.0, r_max=30.0, tight=True)
    assert _min_gap(m) >= 16.0 * SPACING_MARGIN * (1 - 1e-6)
    assert (m.sensor.r_min, m.sensor.r_max) == (8.0, 30.0)


# ---- object files (add-object) -----------------------------------------------------

OBJECTS_OK = """\
# new objects
[[objects]]
id = "new-tank"
circle = { center = [50.0, 150.0], radius = 6.0 }
[[objects]]
id = "new-hut"
polygon = [[80.0, 140.0], [95.0, 140.0], [88.0, 155.0]]
"""


def test_load_objects(tmp_path):
    path = tmp_path / "new.toml"
    path.write_text(OBJECTS_OK)
    mission = loads(BASE, "base")
    objs = load_objects(path)
    assert [o.id for o in objs] == ["new-tank", "new-hut"]
    assert load_objects(path, mission) == objs
    check_new_objects(mission, objs)


@pytest.mark.parametrize(
    ("text", "pattern"),
    [
        (OBJECTS_OK.replace("radius", "radious"), r"obj.toml: object 'new-tank': unknown field 'radious' in circle"),
        ('name = "x"\n' + OBJECTS_OK, r"obj.toml: unknown top-level field 'name'"),
        ("", r"obj.toml: no objects"),
        ("objects = []", r"obj.toml: no objects"),
        (OBJECTS_OK.replace('"new-hut"', '"new-tank"'), r"duplicate object id 'new-tank'"),
        (OBJECTS_OK.replace("[88.0, 155.0]", "[88.0, 140.0]"), r"object 'new-hut': polygon has zero area"),
        (OBJECTS_OK.replace("[80.0, 140.0]", "[50.0, 150.0]"), r"objects 'new-tank' and 'new-hut' overlap"),
        (OBJECTS_OK.replace("= [", "= ]", 1), r"not valid TOML: .*\(line 4\)"),
    ],
)
def test_bad_object_file(text, pattern):
    with pytest.raises(MissionError, match=pattern):
        loads_objects(text, "obj.toml")


@pytest.mark.parametrize(
    ("new", "pattern"),
    [
        (circle("tank-1", (50.0, 150.0), 5.0), r"object 'tank-1': id already used by an object of the mission"),
        (circle("near", (50.0, 60.0), 5.0), r"object 'tank-1' is 7.00 from 'near'; objects must be at least 2\*r_min"),
        (circle("over", (55.0, 40.0), 5.0), r"objects 'tank-1' and 'over' overlap"),
        (circle("by-depot", (0.0, 8.0), 5.0), r"\[depot\] position \(0, 0\) is 3.00 from object 'by-depot'"),
    ],
)
def test_check_new_objects_against_mission(new, pattern):
    mission = loads(BASE, "base")
    with pytest.raises(MissionError, match=pattern):
        check_new_objects(mission, [new], "obj.toml")


def test_new_objects_checked_among_themselves():
    mission = loads(BASE, "base")
    a = circle("a", (50.0, 150.0), 5.0)
    b = circle("b", (50.0, 166.0), 5.0)  # 6 from a
    with pytest.raises(MissionError, match=r"object 'a' is 6.00 from 'b'"):
        check_new_objects(mission, [a, b])
    check_new_objects(mission, [a, circle("b", (50.0, 171.0), 5.0)])


def test_polygon_with_thousands_of_vertices():
    """Convex: valid (the self-intersection check is O(n log n), not pairwise); wound twice: named."""
    n = 3000
    ring = [(100 + 50 * math.cos(2 * math.pi * k / n), 100 + 50 * math.sin(2 * math.pi * k / n)) for k in range(n)]
    validate(mission_from([SiteObject(id="big", polygon=ring)], check=False))
    twice = [(100 + 50 * math.cos(4 * math.pi * k / 1001), 100 + 50 * math.sin(4 * math.pi * k / 1001)) for k in range(1001)]
    with pytest.raises(MissionError, match=r"object 'big': polygon is self-intersecting: edge from vertex 0 "):
        validate(mission_from([SiteObject(id="big", polygon=twice)], check=False))
