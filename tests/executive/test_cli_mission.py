"""`bcov-mission validate` and `bcov-mission schema` through typer's CliRunner."""

from __future__ import annotations

import json
import re

import pytest
from typer.testing import CliRunner

from executive.cli import app
from planner.mission import Mission, load
from tests.common import SHIPPED_MISSIONS
from tests.mission_cases import BAD_CASES, BASE

runner = CliRunner()


def _invoke(*args: str):
    return runner.invoke(app, list(args), catch_exceptions=False)


@pytest.mark.parametrize(("case_id", "text", "pattern"), BAD_CASES, ids=[c[0] for c in BAD_CASES])
def test_validate_bad_mission_exits_2_with_one_line(tmp_path, case_id, text, pattern):
    path = tmp_path / f"{case_id}.toml"
    path.write_text(text)
    result = _invoke("validate", str(path))
    assert result.exit_code == 2
    assert result.stdout == ""
    lines = result.stderr.splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith(f"error: {path}: ")
    assert re.search(pattern, lines[0]), lines[0]
    assert "Traceback" not in result.output


def test_validate_missing_file(tmp_path):
    path = tmp_path / "missing.toml"
    result = _invoke("validate", str(path))
    assert result.exit_code == 2
    assert result.stderr.strip() == f"error: {path}: no such file"
    assert "Traceback" not in result.output


def test_validate_directory(tmp_path):
    result = _invoke("validate", str(tmp_path))
    assert result.exit_code == 2
    assert "is a directory" in result.stderr
    assert "Traceback" not in result.output


@pytest.mark.parametrize("path", SHIPPED_MISSIONS, ids=[p.name for p in SHIPPED_MISSIONS])
def test_validate_shipped_mission_prints_summary(path):
    result = _invoke("validate", str(path))
    assert result.exit_code == 0, result.stderr
    lines = result.stdout.splitlines()
    assert len(lines) == 1
    mission = load(path)
    line = lines[0]
    assert f"{mission.name}:" in line
    assert f"{len(mission.objects)} object" in line
    for kind in ("circle", "polygon", "ellipse"):
        n = sum(getattr(o, kind) is not None for o in mission.objects)
        if n:
            assert re.search(rf"\b{n} {kind}s?\b", line), line
        else:
            assert kind not in line
    assert f"{mission.team.robots} robot" in line
    assert f"r_min {mission.sensor.r_min:g}" in line and f"r_max {mission.sensor.r_max:g}" in line


def test_validate_summary_counts_follow_the_file(tmp_path):
    path = tmp_path / "m.toml"
    path.write_text(BASE.replace("robots = 3", "robots = 5"))
    result = _invoke("validate", str(path))
    assert result.exit_code == 0
    assert "base: 3 objects (1 circle, 1 polygon, 1 ellipse), 5 robots" in result.stdout


def test_schema_is_json_with_mission_properties():
    result = _invoke("schema")
    assert result.exit_code == 0
    schema = json.loads(result.stdout)
    props = schema["$defs"]["Mission"]["properties"]
    assert set(props) == set(Mission.__struct_fields__)
    assert {"Sensor", "Depot", "Team", "SiteObject", "Circle", "Ellipse"} <= set(schema["$defs"])
