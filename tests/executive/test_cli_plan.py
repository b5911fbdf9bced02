"""`bcov-mission krpp` and `bcov-mission plan` through typer's CliRunner."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from executive.cli import app
from planner.carp import load_carp
from tests.common import SHARED, needs_shared

ROOT = Path(__file__).resolve().parents[2]
CARP = SHARED / "benchmarks" / "carp"
MISSIONS = ROOT / "missions"
needs_carp = needs_shared("benchmarks/carp")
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
    res = _invoke("krpp", good, "--robots", "1001")
    assert res.exit_code == 2 and "at most 1000" in res.stderr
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


def test_krpp_json_parallel_edges_and_file_order(tmp_path):
    """edges[j] is the file-order index (required list, then non-required) of the edge actually walked:
    between 1 and 2 there are three parallel edges of different costs, and the cheap ones are non-required."""
    inst = tmp_path / "par.dat"
    inst.write_text(
        " NOMBRE : par\n VERTICES : 3\n ARISTAS_REQ : 2\n ARISTAS_NOREQ : 2\n"
        " LISTA_ARISTAS_REQ :\n ( 1, 2) coste 9 demanda 1\n ( 2, 3) coste 2 demanda 1\n"
        " LISTA_ARISTAS_NOREQ :\n ( 2, 1) coste 1\n ( 1, 2) coste 4\n DEPOSITO : 3\n"
    )
    for method in ("paper", "improved"):
        res = _invoke("krpp", inst, "--robots", "1", "--method", method, "--json")
        assert res.exit_code == 0, res.stderr
        (t,) = json.loads(res.stdout)["tours"]
        net = load_carp(inst).network
        assert t["walk"][0] == t["walk"][-1] == 3
        for j, eid in enumerate(t["edges"]):
            e = net.edges[eid]
            assert {t["walk"][j], t["walk"][j + 1]} == {e.u + 1, e.v + 1}
        assert {0, 1} <= set(t["edges"])
        assert 3 not in t["edges"], "the cost-4 parallel edge is never the cheapest way back"
        # 3 -> 2 (2), 2 -> 1 on the required edge (9), 1 -> 2 on the cheap edge 2 (1), 2 -> 3 (2)
        assert t["length"] == pytest.approx(14) == sum(net.edges[i].cost for i in t["edges"])


def test_plan_json_keys_and_waypoints_follow_the_driven_edges():
    """Every key of the issue's shape; waypoints = each driven edge's polyline in driving direction, depot to depot."""
    from planner.graph import build_graph
    from planner.mission import load

    res = _invoke("plan", MISSIONS / "sparse.toml", "--robots", "4", "--json", "--method", "paper")
    assert res.exit_code == 0, res.stderr
    doc = json.loads(res.stdout)
    for key in ("mission", "robots", "method", "graph", "tours", "max_tour_length", "total_length", "lower_bound",
                "timings_ms"):
        assert key in doc
    assert set(doc["graph"]) >= {"vertices", "edges", "required_edges"}
    assert set(doc["timings_ms"]) >= {"graph", "partition", "connect", "postman", "refine", "improve", "total"}
    mission = load(MISSIONS / "sparse.toml")
    graph = build_graph(mission, graph="paper")  # --method paper plans on the paper's graph
    depot = list(map(float, mission.depot.position))
    assert doc["graph"]["vertices"] == len(graph.vertices) and doc["graph"]["edges"] == len(graph.edges)
    for t in doc["tours"]:
        assert {"robot", "length", "edges", "waypoints"} <= set(t)
        wp = [tuple(p) for p in t["waypoints"]]
        assert list(wp[0]) == depot and list(wp[-1]) == depot, "starts and ends exactly at the depot"
        # rebuild the polyline from the edge list: the walk's vertices decide each edge's direction
        at = graph.depot
        expect = [wp[0]]
        for eid in t["edges"]:
            e = graph.edges[eid]
            assert at in (e.u, e.v)
            pts = [tuple(map(float, p)) for p in e.waypoints]
            if at != e.u:
                pts.reverse()
            at = e.v if at == e.u else e.u
            assert max(abs(pts[0][0] - expect[-1][0]), abs(pts[0][1] - expect[-1][1])) < 1e-6, "edges join up"
            expect.extend(pts[1:])
        assert at == graph.depot
        assert len(wp) <= len(expect)
        # same polyline up to dropped duplicate points
        dedup = [expect[0]] + [p for a, p in zip(expect, expect[1:]) if max(abs(p[0] - a[0]), abs(p[1] - a[1])) > 1e-6]
        assert len(wp) == len(dedup)
        for p, q in zip(wp, dedup):
            assert p == pytest.approx(q, abs=1e-6)
        assert t["length"] == pytest.approx(sum(graph.edges[i].cost for i in t["edges"]))
