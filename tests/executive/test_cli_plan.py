"""`bcov-mission krpp` and `bcov-mission plan` through typer's CliRunner."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from executive.cli import app
from planner.carp import load_carp

ROOT = Path(__file__).resolve().parents[2]
CARP = ROOT / ".." / "shared" / "benchmarks" / "carp"
MISSIONS = ROOT / "missions"
needs_carp = pytest.mark.skipif(not CARP.is_dir(), reason="shared CARP benchmarks not present")
runner = CliRunner()


def _invoke(*args: str):
    return runner.invoke(app, [str(a) for a in args], catch_exceptions=False)


@needs_carp
@pytest.mark.parametrize("method", ["paper", "improved"])
def test_krpp_json_walks_are_closed_and_cover_every_edge(method):
    path = CARP / "gdb" / "gdb19.dat"
    res = _invoke("krpp", path, "--robots", "3", "--method", method, "--json", "--iterations", "5")
    assert res.exit_code == 0, res.stderr
    doc = json.loads(res.stdout)
    net = load_carp(path).network
    assert len(doc["tours"]) == 3
    covered = set()
    for t in doc["tours"]:
        walk, edges = t["walk"], t["edges"]
        assert walk[0] == walk[-1] == net.depot + 1
        assert len(edges) == len(walk) - 1
        for j, eid in enumerate(edges):
            e = net.edges[eid]
            assert {walk[j], walk[j + 1]} == {e.u + 1, e.v + 1}
            covered.add(eid)
        assert t["length"] == pytest.approx(sum(net.edges[i].cost for i in edges))
    assert covered == set(range(len(net.edges)))
    assert doc["max_tour_length"] == pytest.approx(max(t["length"] for t in doc["tours"]))
    assert doc["lower_bound"] <= doc["max_tour_length"]


@needs_carp
def test_krpp_summary_table():
    res = _invoke("krpp", CARP / "gdb" / "gdb1.dat", "--robots", "2", "--method", "paper")
    assert res.exit_code == 0
    assert "r1" in res.stdout and "r2" in res.stdout and "lower bound" in res.stdout


def test_krpp_rejects_bad_input(tmp_path):
    bad = tmp_path / "bad.dat"
    bad.write_text(" NOMBRE : x\n VERTICES : 2\n LISTA_ARISTAS_REQ :\n ( 1, 2) coste oops demanda 1\n DEPOSITO : 1\n")
    for args, msg in (
        ((bad, "--robots", "2"), "bad.dat:4"),
        ((tmp_path / "missing.dat", "--robots", "2"), "cannot read"),
    ):
        res = _invoke("krpp", *args)
        assert res.exit_code == 2
        assert msg in res.stderr and res.stderr.startswith("error:")
    good = tmp_path / "good.dat"
    good.write_text(" NOMBRE : x\n VERTICES : 2\n LISTA_ARISTAS_REQ :\n ( 1, 2) coste 3 demanda 1\n DEPOSITO : 1\n")
    res = _invoke("krpp", good, "--robots", "0")
    assert res.exit_code == 2 and "at least 1" in res.stderr
    res = _invoke("krpp", good, "--robots", "2", "--method", "magic")
    assert res.exit_code == 2 and "--method" in res.stderr
    res = _invoke("krpp", good, "--robots", "2", "--budget", "0")
    assert res.exit_code == 2 and "--budget" in res.stderr
    res = _invoke("krpp", good, "--robots", "2", "--budget", "0.05", "--json")
    assert res.exit_code == 0 and json.loads(res.stdout)["max_tour_length"] == 6


def test_plan_json_shape_and_waypoints(tmp_path):
    fig = tmp_path / "plan.png"
    res = _invoke("plan", MISSIONS / "sparse.toml", "--robots", "3", "--json", "--iterations", "5", "--plot", fig)
    assert res.exit_code == 0, res.stderr
    doc = json.loads(res.stdout)
    assert doc["robots"] == 3 and doc["method"] == "improved"
    assert [t["robot"] for t in doc["tours"]] == ["r1", "r2", "r3"]
    for key in ("graph", "partition", "connect", "postman", "refine", "improve", "total"):
        assert key in doc["timings_ms"]
    assert doc["graph"]["required_edges"] == len({e for t in doc["tours"] for e in t["required_edges"]})
    for t in doc["tours"]:
        assert t["waypoints"][0] == [0.0, 0.0] and t["waypoints"][-1] == [0.0, 0.0]
        assert set(t["required_edges"]) <= set(t["edges"])
    assert doc["max_tour_length"] == pytest.approx(max(t["length"] for t in doc["tours"]))
    assert doc["lower_bound"] <= doc["max_tour_length"]
    assert fig.exists() and fig.stat().st_size > 1000


def test_plan_defaults_to_team_size_and_reports_idle_robots():
    res = _invoke("plan", MISSIONS / "lone.toml", "--method", "paper")
    assert res.exit_code == 0
    assert "max tour" in res.stdout
    res = _invoke("plan", MISSIONS / "lone.toml", "--robots", "12", "--method", "paper", "--json")
    doc = json.loads(res.stdout)
    assert len(doc["tours"]) == 12 and doc["idle_robots"]
    for t in doc["tours"]:
        if t["robot"] in doc["idle_robots"]:
            assert t["edges"] == [] and t["length"] == 0


def test_plan_rejects_bad_input(tmp_path):
    res = _invoke("plan", tmp_path / "missing.toml")
    assert res.exit_code == 2 and res.stderr.startswith("error:")
    res = _invoke("plan", MISSIONS / "lone.toml", "--robots", "0")
    assert res.exit_code == 2 and "at least 1" in res.stderr
    res = _invoke("plan", MISSIONS / "lone.toml", "--plot", tmp_path / "x.jpg")
    assert res.exit_code == 2 and "--plot" in res.stderr
