"""`bcov-mission graph` through typer's CliRunner."""

from __future__ import annotations

import json
import re

from typer.testing import CliRunner

from executive.cli import app
from planner.graph import build_graph
from planner.mission import load
from tests.common import ROOT

runner = CliRunner()
SPARSE = ROOT / "missions" / "sparse.toml"


def _invoke(*args: str):
    return runner.invoke(app, list(args), catch_exceptions=False)


def test_summary_reports_sizes_regions_and_step_times():
    result = _invoke("graph", str(SPARSE))
    assert result.exit_code == 0, result.output
    g = build_graph(load(SPARSE))
    n_req = sum(e.required for e in g.edges)
    out = result.stdout
    assert f"|V| = {len(g.vertices)}, |E| = {len(g.edges)}, |E_R| = {n_req}" in out
    assert f"{g.inspection_regions} inspection, {g.multiview_regions} multiview" in out
    times = re.search(r"step times \(ms\): (.*)", out).group(1)
    for step in ("inspection_regions", "multiview_regions", "gvg", "connectivity"):
        assert re.search(rf"{step} \d+\.\d", times), times


def test_json_has_the_documented_shape_and_matches_the_planner():
    result = _invoke("graph", str(SPARSE), "--json")
    assert result.exit_code == 0, result.output
    doc = json.loads(result.stdout)
    g = build_graph(load(SPARSE))
    assert set(doc) >= {"vertices", "depot", "edges", "stats"}
    assert doc["depot"] == g.depot
    assert [(v["id"], v["x"], v["y"]) for v in doc["vertices"]] == [(v.id, v.x, v.y) for v in g.vertices]
    assert len(doc["edges"]) == len(g.edges)
    keys = {"id", "u", "v", "required", "kind", "cost", "objects", "waypoints"}
    for d, e in zip(doc["edges"], g.edges):
        assert set(d) >= keys
        assert (d["id"], d["u"], d["v"], d["required"], d["kind"]) == (e.id, e.u, e.v, e.required, e.kind)
        assert d["cost"] == e.cost and d["objects"] == list(e.objects)
        assert [tuple(p) for p in d["waypoints"]] == list(e.waypoints)
    assert doc["stats"] == {
        "vertices": len(g.vertices),
        "edges": len(g.edges),
        "required_edges": sum(e.required for e in g.edges),
        "inspection_regions": g.inspection_regions,
        "multiview_regions": g.multiview_regions,
    }


def test_plot_writes_png_and_svg(tmp_path):
    for name, magic in (("g.png", b"\x89PNG"), ("g.svg", b"<?xml")):
        path = tmp_path / name
        result = _invoke("graph", str(SPARSE), "--plot", str(path))
        assert result.exit_code == 0, result.output
        assert path.read_bytes().startswith(magic)


def test_plot_with_json_keeps_stdout_pure_json(tmp_path):
    path = tmp_path / "g.png"
    result = _invoke("graph", str(SPARSE), "--json", "--plot", str(path))
    assert result.exit_code == 0
    json.loads(result.stdout)
    assert path.exists()


def test_bad_inputs_exit_2_without_traceback(tmp_path):
    cases = [
        (["graph", str(tmp_path / "missing.toml")], r"missing\.toml"),
        (["graph", str(SPARSE), "--plot", str(tmp_path / "g.pdf")], r"g\.pdf.*\.png or \.svg"),
        (["graph", str(SPARSE), "--plot", str(tmp_path / "no-such-dir" / "g.png")], r"g\.png: cannot write"),
    ]
    bad = tmp_path / "bad.toml"
    bad.write_text(SPARSE.read_text().replace("r_min", "radious_min", 1))
    cases.append((["graph", str(bad)], r"radious_min"))
    for args, pattern in cases:
        result = _invoke(*args)
        assert result.exit_code == 2, (args, result.output)
        assert "Traceback" not in result.output
        lines = result.stderr.splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: ") and re.search(pattern, lines[0]), result.stderr
