"""GeoJSON sites (planner.geojson_site) and their map frames (planner.frame)."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pyproj
import pytest

from planner.errors import MissionError
from planner.frame import Frame, site_frame, source_crs, to_local, to_wgs84
from planner.geojson_site import is_geojson, lines_geojson, loads_site, site_of_text
from planner.mission import load, load_site, loads
from planner.mission_toml import dumps

MISSIONS = Path(__file__).resolve().parents[2] / "missions"
SITE = MISSIONS / "tank-farm.geojson"


def _site() -> dict:
    return json.loads(SITE.read_text())


def test_shipped_site_is_a_mission_in_ground_metres():
    site = load_site(SITE)
    m = site.mission
    assert m.name == "tank-farm" and len(m.objects) >= 20
    assert sum(o.circle is not None for o in m.objects) == 18
    assert site.labels["T-101"] == "features[1] 'T-101'"
    # local metres are ground metres: distances match the WGS84 ellipsoid's geodesics
    geod = pyproj.Geod(ellps="WGS84")
    centres = np.array([o.circle.center for o in m.objects if o.circle is not None])
    ll = to_wgs84(site.frame, centres)
    for a, b in [(0, 1), (0, 17), (5, 12)]:
        _, _, d = geod.inv(ll[a, 0], ll[a, 1], ll[b, 0], ll[b, 1])
        assert np.hypot(*(centres[a] - centres[b])) == pytest.approx(d, rel=1e-5)
    # the origin is the site's centre: every object within a few hundred metres of it
    assert np.abs(centres).max() < 200


def test_frame_round_trip_is_exact_to_a_micrometre():
    frame = site_frame(np.array([[4.28, 51.28], [4.30, 51.29]]))
    rng = np.random.default_rng(1)
    xy = rng.uniform(-2000, 2000, size=(200, 2))
    back = to_local(frame, to_wgs84(frame, xy))
    assert np.abs(back - xy).max() < 1e-6
    assert np.allclose(to_local(frame, [frame.origin]), 0.0, atol=1e-9)


def test_loads_dispatches_on_the_text_and_load_site_keeps_the_frame():
    text = SITE.read_text()
    assert is_geojson(text) and not is_geojson((MISSIONS / "sparse.toml").read_text())
    assert loads(text, "x") == loads_site(text, "x").mission == load(SITE)
    toml_site = site_of_text((MISSIONS / "sparse.toml").read_text())
    assert toml_site.frame is None and toml_site.mission == load(MISSIONS / "sparse.toml")


def test_projected_crs_gives_the_same_site():
    """The same site in UTM zone 31N (grid metres, legacy crs member) lands within 1 cm."""
    d = _site()
    to_utm = pyproj.Transformer.from_crs("OGC:CRS84", "EPSG:32631", always_xy=True)

    def conv(pos):
        return list(to_utm.transform(pos[0], pos[1]))

    for f in d["features"]:
        g = f["geometry"]
        if g["type"] == "Point":
            g["coordinates"] = conv(g["coordinates"])
        else:
            g["coordinates"] = [[conv(p) for p in ring] for ring in g["coordinates"]]
    d["crs"] = {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::32631"}}
    utm = loads_site(json.dumps(d), "utm.geojson")
    ref = load_site(SITE)
    assert utm.frame.crs == "urn:ogc:def:crs:EPSG::32631"
    # same ground geometry, expressed in each one's own frame: compare in WGS84
    for a, b in zip(utm.mission.objects, ref.mission.objects):
        assert a.id == b.id
        pa = np.array([a.circle.center] if a.circle else a.polygon)
        pb = np.array([b.circle.center] if b.circle else b.polygon)
        la, lb = to_wgs84(utm.frame, pa), to_wgs84(ref.frame, pb)
        assert np.abs(to_local(ref.frame, la) - to_local(ref.frame, lb)).max() < 0.01
        if a.circle:
            assert a.circle.radius == b.circle.radius


def test_unprojectable_crs_is_an_error():
    with pytest.raises(MissionError, match=r"crs 'EPSG:4978' \(Geocentric CRS\) cannot be projected"):
        source_crs("EPSG:4978", "s.geojson")
    with pytest.raises(MissionError, match="unknown coordinate reference system"):
        source_crs("EPSG:999999", "s.geojson")
    assert source_crs("EPSG:32633") == "EPSG:32633"


def test_mission_toml_round_trip():
    for path in (SITE, MISSIONS / "sparse.toml", MISSIONS / "dense.toml"):
        m = load(path)
        text = dumps(m, "a comment\nsecond line")
        assert text.startswith("# a comment\n# second line\n")
        assert loads(text, "dumped") == m


def test_lines_geojson_writes_wgs84_linestrings():
    frame = Frame(origin=(4.289, 51.286))
    doc = lines_geojson(frame, [([(0.0, 0.0), (100.0, 0.0)], {"robot": "r1"}), ([(1.0, 1.0)], {"robot": "r2"})])
    f1, f2 = doc["features"]
    assert f1["geometry"]["type"] == "LineString" and f1["properties"] == {"robot": "r1"}
    assert f1["geometry"]["coordinates"][0] == [4.289, 51.286]
    assert f1["geometry"]["coordinates"][1][0] > 4.289  # east
    assert f2["geometry"] is None  # one point is no LineString
    assert doc["properties"]["frame_origin_lonlat"] == [4.289, 51.286]


def _break(kind: str) -> tuple[dict, str]:
    """The shipped site with one defect, and the pattern its message must match."""
    d = _site()
    feats = d["features"]
    k = next(i for i, f in enumerate(feats) if f["properties"].get("name") == "control-room")
    ring = feats[k]["geometry"]["coordinates"][0]
    if kind == "non-convex":
        a, b = ring[2], ring[4]
        ring[3] = [(a[0] + b[0]) / 2, (a[1] + b[1]) / 2 - 3e-5]  # the top vertex pushed inside
        return d, rf"features\[{k}\] 'control-room': polygon is not convex at vertex 3 \["
    if kind == "holes":
        feats[k]["geometry"]["coordinates"].append(ring[::-1])
        return d, rf"features\[{k}\] 'control-room': the Polygon has 1 hole; .*remove the inner rings"
    if kind == "multipolygon":
        feats[k]["geometry"] = {"type": "MultiPolygon", "coordinates": [[ring], [ring]]}
        return d, rf"features\[{k}\] 'control-room': a MultiPolygon \(2 parts\) .*split it into one convex Polygon feature per part"
    if kind == "self-intersecting":
        ring[1], ring[2] = ring[2], ring[1]
        return d, rf"features\[{k}\] 'control-room': polygon is self-intersecting: edge from vertex 0 \["
    if kind == "crs":
        d["crs"] = {"type": "name", "properties": {"name": "EPSG:4978"}}
        return d, r"crs 'EPSG:4978' \(Geocentric CRS\) cannot be projected to a map plane"
    if kind == "too-close":
        # T-102 moved 9.5 m west: about 4 m from T-101 (radii 9 and 7.5, 30 m apart), 2*r_min = 6
        frame = Frame(origin=(4.289, 51.286))
        x, y = to_local(frame, [feats[2]["geometry"]["coordinates"]])[0]
        feats[2]["geometry"]["coordinates"] = [float(v) for v in to_wgs84(frame, [(x - 9.5, y)])[0]]
        return d, r"features\[1\] 'T-101' is [34]\.\d+ from features\[2\] 'T-102'; objects must be at least 2\*r_min = 6\.00 apart"
    if kind == "no-depot":
        feats.pop(0)
        return d, r"no depot: add a Point feature with .*\"role\": \"depot\""
    if kind == "two-depots":
        feats.append({"type": "Feature", "id": "gate-2", "properties": {"role": "depot"},
                      "geometry": copy.deepcopy(feats[0]["geometry"])})
        return d, rf"two depots: features\[0\] 'gate' and features\[{len(feats) - 1}\] 'gate-2'"
    if kind == "depot-polygon":
        feats[0]["geometry"] = copy.deepcopy(feats[k]["geometry"])
        return d, r"features\[0\] 'gate': the depot must be a Point, not a Polygon"
    raise AssertionError(kind)


BAD = ("non-convex", "holes", "multipolygon", "self-intersecting", "crs", "too-close", "no-depot", "two-depots",
       "depot-polygon")


@pytest.mark.parametrize("kind", BAD)
def test_bad_site_names_the_feature(kind):
    d, pattern = _break(kind)
    with pytest.raises(MissionError, match=r"^site\.geojson: " + pattern) as info:
        loads_site(json.dumps(d), "site.geojson")
    assert "\n" not in str(info.value)


def test_other_bad_sites():
    d = _site()
    d["features"][3]["geometry"] = {"type": "LineString", "coordinates": [[4.0, 51.0], [4.1, 51.0]]}
    with pytest.raises(MissionError, match=r"features\[3\] 'T-103': a LineString is not an object"):
        loads_site(json.dumps(d), "s")
    d = _site()
    d["features"][3]["geometry"]["coordinates"] = [590000.0, 5684000.0]
    with pytest.raises(MissionError, match=r"features\[3\] 'T-103': position \[590000, 5\.684e\+06\] is not a lon/lat"):
        loads_site(json.dumps(d), "s")
    d = _site()
    d["features"][3]["geometry"]["coordinates"] = [7.5, 51.286]  # 220 km east of the rest: 110 km from the centre
    with pytest.raises(MissionError, match=r"features\[\d+\] '.*': position \[.*\] is more than 100 km from the site centre"):
        loads_site(json.dumps(d), "s")
    d = _site()
    d["features"][3]["geometry"]["coordinates"] = [float("nan"), 51.286]
    with pytest.raises(MissionError, match=r"features\[3\] 'T-103': position \[nan, 51.286\] is not finite"):
        loads_site(json.dumps(d), "s")
    d = _site()
    d["crs"] = {"type": "name", "properties": {"name": "EPSG:32631"}}
    for f in d["features"]:  # metres, but one point far outside zone 31N's area
        g = f["geometry"]
        g["coordinates"] = [500000.0, 5.68e6] if g["type"] == "Point" else [[[500000.0 + 20 * k, 5.68e6 + 30 * (k % 2)] for k in range(3)]]
    d["features"][3]["geometry"]["coordinates"] = [1e30, 5.68e6]
    with pytest.raises(MissionError, match=r"features\[3\] 'T-103': position \[1e\+30, 5680000.0\] is outside the area of crs"):
        loads_site(json.dumps(d), "s")
    d = _site()
    del d["features"][3]["properties"]["radius"]
    with pytest.raises(MissionError, match=r"features\[3\] 'T-103': a Point needs a \"radius\" property"):
        loads_site(json.dumps(d), "s")
    d = _site()
    d["features"][4]["properties"]["name"] = "T-103"
    with pytest.raises(MissionError, match=r"features\[4\] 'T-103': id 'T-103' is already used by features\[3\]"):
        loads_site(json.dumps(d), "s")
    d = _site()
    d["features"][0]["geometry"]["coordinates"] = d["features"][1]["geometry"]["coordinates"]
    with pytest.raises(MissionError, match=r"the depot features\[0\] 'gate' is inside features\[1\] 'T-101'"):
        loads_site(json.dumps(d), "s")
    d = _site()
    d["features"][5]["bogus"] = 1
    with pytest.raises(MissionError, match=r"features\[5\] 'T-105': object contains unknown field `bogus`"):
        loads_site(json.dumps(d), "s")
    d = _site()
    del d["properties"]
    with pytest.raises(MissionError, match=r"no \"properties\" with the sensor band and the team"):
        loads_site(json.dumps(d), "s")
    d = _site()
    d["properties"]["sensor"]["r_min"] = 20.0
    with pytest.raises(MissionError, match=r"^s: properties\.sensor: r_min = 20 must be less than r_max = 15$"):
        loads_site(json.dumps(d), "s")
    d = _site()
    d["features"] = d["features"][:1]
    with pytest.raises(MissionError, match=r"^s: no objects: add Polygon features"):
        loads_site(json.dumps(d), "s")
    with pytest.raises(MissionError, match=r"^s: not valid JSON: .* \(line 1, column 2\)"):
        loads_site("{oops", "s")
    with pytest.raises(MissionError, match=r"expected a GeoJSON FeatureCollection, got 'Feature'"):
        loads_site('{"type": "Feature"}', "s")


def test_readme_example_is_a_valid_site():
    readme = (MISSIONS.parent / "README.md").read_text()
    section = readme[readme.index("## GeoJSON sites"):]
    block = section[section.index("```json\n") + 8:]
    site = loads_site(block[:block.index("```")], "README example")
    assert [o.id for o in site.mission.objects] == ["T-101", "pump-house-1"]
    assert site.mission.objects[0].circle.radius == 9.0
