"""`bcov-mission simulate`: JSON shape, timeline, figure, event times, bad events (exit 2)."""

from __future__ import annotations

import json
import math

import pytest
from typer.testing import CliRunner

from executive.cli import app
from tests.common import ROOT

SPARSE = str(ROOT / "missions" / "sparse.toml")
runner = CliRunner()


def run(*args):
    return runner.invoke(app, ["simulate", SPARSE, "--method", "paper", *args])


def test_json_shape_and_failure():
    res = run("--fail", "r1@0.4", "--json")
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    assert {"tours", "events", "planned_makespan", "makespan", "coverage"} <= set(doc)
    assert [t["robot"] for t in doc["tours"]] == ["r1", "r2", "r3"]
    for t in doc["tours"]:
        assert {"robot", "partial", "waypoints"} <= set(t)
        assert all(len(p) == 2 for p in t["waypoints"])
    r1, r2, r3 = doc["tours"]
    assert r1["partial"] and not r2["partial"] and not r3["partial"]
    assert math.dist(r2["waypoints"][-1], [0.0, 0.0]) < 1e-6 and math.dist(r1["waypoints"][0], [0.0, 0.0]) < 1e-6
    (ev,) = doc["events"]
    assert {"t", "kind", "detail", "revision_ms"} <= set(ev)
    assert ev["kind"] == "fail" and ev["t"] == pytest.approx(0.4 * doc["planned_makespan"])
    assert isinstance(ev["revision_ms"], float) and ev["revision_ms"] >= 0.0
    assert doc["coverage"] == pytest.approx(1.0)


def test_seconds_suffix_and_repeated_flags():
    res = run("--fail", "r1@40s", "--fail", "r2@40s", "--add-robot", "60s", "--ignore", "centre-tank,centre-silo@0.5", "--json")
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    kinds = [(e["kind"], e["t"]) for e in doc["events"]]
    assert ("fail", 40.0) in kinds and ("add_robot", 60.0) in kinds
    assert sum(1 for k, _ in kinds if k == "fail") == 2
    assert [t["robot"] for t in doc["tours"]] == ["r1", "r2", "r3", "r4"]
    assert doc["coverage"] == pytest.approx(1.0)
    assert "centre-tank" not in doc["required_objects"]


def test_timeline_text():
    res = run("--retask", "r2@0.3", "--ignore", "east-1@0.5")
    assert res.exit_code == 0, res.output
    out = res.stdout
    assert "retask" in out and "ignore" in out and "revision" in out and " ms" in out
    assert "new tour lengths" in out and "makespan" in out and "planned" in out
    assert "coverage 100.0%" in out


def test_plot_is_written(tmp_path):
    fig = tmp_path / "sim.png"
    res = run("--fail", "r3@0.5", "--plot", str(fig))
    assert res.exit_code == 0, res.output
    assert fig.stat().st_size > 10_000
    assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_add_object_file(tmp_path):
    f = tmp_path / "new.toml"
    f.write_text('[[objects]]\nid = "new-tank"\ncircle = { center = [100.0, 20.0], radius = 6.0 }\n')
    res = run("--add-object", f"{f}@0.3", "--json")
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    assert "new-tank" in doc["required_objects"] and doc["coverage"] == pytest.approx(1.0)


@pytest.mark.parametrize(
    "args, pattern",
    [
        (["--fail", "r9@0.5"], "unknown robot 'r9'"),
        (["--retask", "bob@0.5"], "unknown robot 'bob'"),
        (["--ignore", "nope@0.5"], "unknown object id 'nope'"),
        (["--ignore", "west-tank,,east-1@0.5"], "malformed"),
        (["--fail", "r1@1.5"], r"outside \[0, 1\]"),
        (["--add-robot", "-0.1"], r"outside \[0, 1\]"),
        (["--fail", "r1@-3s"], "negative"),
        (["--fail", "r1"], "malformed"),
        (["--fail", "@0.5"], "malformed"),
        (["--fail", "r1@soon"], "not a number"),
        (["--add-robot", "x"], "not a number"),
        (["--method", "fast"], "--method"),
        (["--robots", "0"], "between 1 and 1000"),
        (["--robots", "5000"], "between 1 and 1000"),
        (["--fail", "r1@nan"], "not finite"),
        (["--fail", "r1@1e400s"], "not finite"),
        (["--plot", "sim.pdf"], r"sim\.pdf: --plot needs a \.png or \.svg"),
    ],
)
def test_bad_events_exit_2(args, pattern):
    res = run(*args)
    assert res.exit_code == 2, res.output
    assert res.stderr.startswith("error: ")
    assert "Traceback" not in res.output
    import re

    assert re.search(pattern, res.stderr), res.stderr


def test_unwritable_figure_exit_2(tmp_path):
    res = run("--plot", str(tmp_path / "no-such-dir" / "sim.png"))
    assert res.exit_code == 2, res.output
    assert "sim.png: cannot write the figure" in res.stderr


@pytest.mark.parametrize(
    "content, pattern",
    [(b"", "no objects"), (b"objects = []\n", "no objects"), (b"\xff\xfe\x00binary", "not UTF-8"), (b"[[objects]]\nid = 3\n", "expected a string")],
    ids=["empty", "zero-objects", "binary", "bad-id"],
)
def test_bad_object_file_contents_exit_2(tmp_path, content, pattern):
    f = tmp_path / "objs.toml"
    f.write_bytes(content)
    res = run("--add-object", f"{f}@0.5")
    assert res.exit_code == 2, res.output
    assert res.stderr.startswith(f"error: --add-object {f}@0.5: {f}: ") and pattern in res.stderr, res.stderr
    res = run("--add-object", f"{tmp_path}@0.5")  # a directory
    assert res.exit_code == 2 and "is a directory" in res.stderr


def test_overlapping_or_unreadable_object_file_exit_2(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text('[[objects]]\nid = "blob"\ncircle = { center = [25.0, 30.0], radius = 5.0 }\n')  # on west-tank
    res = run("--add-object", f"{f}@0.5")
    assert res.exit_code == 2 and "blob" in res.stderr and "Traceback" not in res.output
    res = run("--add-object", f"{tmp_path / 'missing.toml'}@0.5")
    assert res.exit_code == 2 and "missing.toml" in res.stderr
    g = tmp_path / "dup.toml"
    g.write_text('[[objects]]\nid = "west-tank"\ncircle = { center = [100.0, 20.0], radius = 6.0 }\n')
    res = run("--add-object", f"{g}@0.5")
    assert res.exit_code == 2 and "west-tank" in res.stderr
