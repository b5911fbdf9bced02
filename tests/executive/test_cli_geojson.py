"""GeoJSON sites through the CLI: every command takes one, bad ones exit 2 naming the feature,
`plan --geojson`, `convert`, and a real `start` run with `log paths --geojson` (issue 13 point 2)."""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest
from typer.testing import CliRunner

from executive import bus
from executive.cli import app
from planner.frame import to_local
from planner.mission import load, load_site
from tests.executive.procs import MISSIONS, ROOT, Observer, cli, kill_all
from tests.planner.test_geojson_site import BAD, _break

SITE = MISSIONS / "tank-farm.geojson"
runner = CliRunner()


def _invoke(*args):
    return runner.invoke(app, [str(a) for a in args], catch_exceptions=False)


def _round_trip_error(frame, geo: dict, local: dict[str, list]) -> float:
    """Max distance (m) between each exported LineString, projected back, and its local polyline."""
    worst = 0.0
    for f in geo["features"]:
        pts = local[f["properties"]["robot"]]
        if f["geometry"] is None:
            assert len(pts) < 2
            continue
        assert f["geometry"]["type"] == "LineString"
        back = to_local(frame, f["geometry"]["coordinates"])
        assert back.shape == (len(pts), 2)
        worst = max(worst, float(np.hypot(*(back - np.asarray(pts, dtype=float)).T).max()))
    return worst


@pytest.mark.parametrize("kind", BAD)
def test_bad_site_exits_2_naming_the_feature(tmp_path, kind):
    d, pattern = _break(kind)
    path = tmp_path / "site.geojson"
    path.write_text(json.dumps(d))
    res = _invoke("validate", path)
    assert res.exit_code == 2, res.output
    err = res.stderr.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in res.output
    import re

    assert re.match(r"^error: " + re.escape(str(path)) + ": " + pattern, err), err


@pytest.mark.parametrize("command", [["graph"], ["plan"], ["simulate"], ["start", "--plain"], ["convert", "-o", "x.toml"]])
def test_every_command_loads_a_site_through_the_same_dispatch(tmp_path, command):
    d, _ = _break("two-depots")
    path = tmp_path / "site.geojson"
    path.write_text(json.dumps(d))
    res = _invoke(command[0], path, *command[1:])
    assert res.exit_code == 2 and "two depots: features[0] 'gate'" in res.stderr, res.output


def test_plan_geojson_covers_the_site_and_round_trips_within_half_a_metre(tmp_path):
    from planner.coverage import coverage

    out = tmp_path / "tours.geojson"
    res = _invoke("plan", SITE, "--json", "--geojson", out, "--iterations", "5")
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    site = load_site(SITE)
    m = site.mission
    assert len(m.objects) >= 20
    rep = coverage(m.objects, m.sensor, [t["waypoints"] for t in doc["tours"]])
    assert rep.overall_pct == 100.0, rep.per_object
    assert not rep.intrusions
    geo = json.loads(out.read_text())
    assert geo["type"] == "FeatureCollection"
    assert [f["properties"]["robot"] for f in geo["features"]] == [t["robot"] for t in doc["tours"]] == ["r1", "r2", "r3", "r4"]
    for f, t in zip(geo["features"], doc["tours"]):
        assert f["properties"]["length_m"] == t["length"] and f["properties"]["edges"] == t["edges"]
        lon, lat = np.asarray(f["geometry"]["coordinates"]).T
        assert (4.28 < lon).all() and (lon < 4.30).all() and (51.28 < lat).all() and (lat < 51.29).all()
    err = _round_trip_error(site.frame, geo, {t["robot"]: t["waypoints"] for t in doc["tours"]})
    assert err < 0.5, err
    res = _invoke("plan", MISSIONS / "lone.toml", "--geojson", out)
    assert res.exit_code == 2 and "--geojson needs a GeoJSON site" in res.stderr


def test_convert_writes_a_toml_mission_that_loads_back_the_same(tmp_path):
    out = tmp_path / "tank-farm.toml"
    res = _invoke("convert", SITE, "-o", out)
    assert res.exit_code == 0, res.output
    text = out.read_text()
    origin = load_site(SITE).frame.origin
    assert f"origin (0, 0) at lon {origin[0]!r}, lat {origin[1]!r}" in text.splitlines()[1]
    assert load(out) == load(SITE)
    res = _invoke("convert", MISSIONS / "lone.toml", "-o", tmp_path / "x.toml")
    assert res.exit_code == 2 and "is a TOML mission already" in res.stderr


def test_start_on_the_geojson_site_covers_it_and_log_paths_exports_wgs84(tmp_path):
    from planner.coverage import coverage

    site = load_site(SITE)
    mission = site.mission
    ep = f"tcp/127.0.0.1:{bus.free_port()}"
    log = tmp_path / "run.mcap"
    p = subprocess.Popen(cli("start", str(SITE), "--time-scale", "100", "--listen", ep, "--log", str(log),
                             "--heartbeat-timeout", "5"),
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT, start_new_session=True)
    obs = None
    try:
        obs = Observer(ep, mission.name)
        out, _ = p.communicate(timeout=150)
        assert p.returncode == 0, out
        assert "coverage 100.0%" in out, out
        rep = coverage(mission.objects, mission.sensor, obs.driven_paths(obs.graph(mission)))
        assert rep.overall_pct >= 99.9, rep.per_object
        assert not rep.intrusions
    finally:
        if obs is not None:
            obs.close()
        kill_all([p], interrupt=30)
    geo_path = tmp_path / "paths.geojson"
    res = _invoke("log", "paths", log, "--json", "--geojson", geo_path)
    assert res.exit_code == 0, res.output
    local = {t["robot"]: t["waypoints"] for t in json.loads(res.stdout)["tours"]}
    geo = json.loads(geo_path.read_text())
    assert sorted(f["properties"]["robot"] for f in geo["features"]) == ["r1", "r2", "r3", "r4"]
    # (a robot starved of CPU on a loaded machine may still be declared lost: its path is then partial)
    assert all(f["properties"]["length_m"] > 100 for f in geo["features"] if not f["properties"]["partial"])
    assert _round_trip_error(site.frame, geo, local) < 0.5
    # the driven paths, back in local metres, inspect the whole site too
    back = [to_local(site.frame, f["geometry"]["coordinates"]).tolist() for f in geo["features"] if f["geometry"]]
    assert coverage(mission.objects, mission.sensor, back).overall_pct >= 99.9
