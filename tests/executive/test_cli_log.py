"""`bcov-mission log info|paths|plot|replay|recover` on a recorded fixture mission, and
the error cases (missing, non-MCAP, truncated, corrupt: exit 2)."""

from __future__ import annotations

import json
import math
import threading
from collections import defaultdict

import pytest
import shapely
import zenoh
from typer.testing import CliRunner

from executive import bus
from executive import messages as m
from executive.cli import app
from executive.log_plot import log_figure, log_site, revision_points
from executive.log_tools import read_log
from planner.coverage import coverage
from planner.graph import driven_waypoints
from planner.shapes import shape_of
from tests.executive.recorder_support import mission_traffic, record_fixture, rewrite_log, router, validate_strict, wait_until

runner = CliRunner()


@pytest.fixture(scope="module")
def fixture_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("cli_log") / "mission.mcap"
    traffic = record_fixture(path)
    return path, traffic


def _run(*args: str):
    return runner.invoke(app, list(args))


def test_info_reports_the_mission(fixture_log):
    path, traffic = fixture_log
    log = read_log(str(path))
    res = _run("log", "info", str(path), "--json")
    assert res.exit_code == 0, res.output
    info = json.loads(res.output)
    counts = defaultdict(int)
    for lm in log.messages:
        counts[lm.topic] += 1
    assert info["channels"] == dict(counts)
    assert info["total_messages"] == len(log.messages)
    assert info["robots"] == ["r1", "r2"] and info["lost"] == ["r2"]
    assert info["plan_seqs"] == [1, 2] and info["revisions"] == 1
    assert info["commands"] == ["Pause", "Resume"]
    assert info["malformed"] == 2 and info["dropped"] == {"garbage": 1, "wrong_type": 1}
    assert info["coverage_status"] == 1.0 and info["phase"] == "finished"
    assert info["coverage_recomputed"] == pytest.approx(1.0)  # a fraction in JSON
    assert info["duration"] == pytest.approx((max(lm.log_time for lm in log.messages)
                                              - min(lm.log_time for lm in log.messages)) / 1e9)
    text = _run("log", "info", str(path))
    assert text.exit_code == 0
    for needle in ("robots:     2 (r1, r2); lost: r2", "revisions:  1", "commands:   2", "malformed samples seen by the recorder: 2",
                   "100.0% of the boundary by planner.coverage"):
        assert needle in text.output


def _runs_in(path: list[tuple[float, float]], edge_pts: list[tuple[float, float]], tol: float = 1e-6) -> bool:
    """Is ``edge_pts`` (either direction) a contiguous run of ``path``?"""
    n = len(edge_pts)
    for pts in (edge_pts, edge_pts[::-1]):
        for i in range(len(path) - n + 1):
            if all(math.dist(path[i + j], pts[j]) <= tol for j in range(n)):
                return True
    return False


def test_paths_json_reconstructs_the_driven_paths(fixture_log):
    path, traffic = fixture_log
    res = _run("log", "paths", str(path), "--json")
    assert res.exit_code == 0, res.output
    data = json.loads(res.output)
    tours = {t["robot"]: t for t in data["tours"]}
    assert set(tours) == {"r1", "r2"}
    assert tours["r2"]["partial"] is True and tours["r1"]["partial"] is False
    assert all(set(t) == {"robot", "partial", "waypoints"} for t in data["tours"])
    paths = {r: [tuple(p) for p in t["waypoints"]] for r, t in tours.items()}
    # every required edge's polyline was driven by some robot, as a contiguous run
    for e in traffic.graph.edges:
        if e.required:
            assert any(_runs_in(p, [tuple(w) for w in e.waypoints]) for p in paths.values()), e.id
    # r1 ends at the depot; r2 stops where its last pose was
    depot = traffic.graph.vertices[traffic.graph.depot]
    assert math.dist(paths["r1"][-1], (depot.x, depot.y)) < 1e-9
    last_r2 = [v for op, k, v in traffic.ops if op == "put" and isinstance(v, m.Pose) and v.robot == "r2"][-1]
    assert math.dist(paths["r2"][-1], (last_r2.x, last_r2.y)) < 1e-9
    # every recorded pose lies on the reconstructed path
    for op, _k, v in traffic.ops:
        if op == "put" and isinstance(v, m.Pose):
            assert shapely.LineString(paths[v.robot]).distance(shapely.Point(v.x, v.y)) < 1e-6
    # and the paths inspect the whole boundary (the sensor model of Section II)
    rep = coverage(traffic.mission.objects, traffic.mission.sensor, list(paths.values()))
    assert rep.overall_pct == pytest.approx(100.0) and not rep.intrusions


def test_paths_raw_are_the_poses(fixture_log):
    path, traffic = fixture_log
    res = _run("log", "paths", str(path), "--json", "--raw")
    assert res.exit_code == 0
    tours = {t["robot"]: t["waypoints"] for t in json.loads(res.output)["tours"]}
    poses = defaultdict(list)
    for op, _k, v in traffic.ops:
        if op == "put" and isinstance(v, m.Pose):
            if not poses[v.robot] or poses[v.robot][-1] != [v.x, v.y]:
                poses[v.robot].append([v.x, v.y])
    assert tours == dict(poses)
    text = _run("log", "paths", str(path))
    assert text.exit_code == 0 and "r2:" in text.output and "partial" in text.output


def test_plot_writes_a_png_with_revision_points(fixture_log, tmp_path):
    path, traffic = fixture_log
    out = tmp_path / "mission.png"
    res = _run("log", "plot", str(path), "-o", str(out))
    assert res.exit_code == 0, res.output
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 10_000
    revs = revision_points(read_log(str(path)))
    assert [r[0] for r in revs] == [2]
    where = {robot: (x, y) for robot, x, y in revs[0][2]}
    last_r2 = [v for op, k, v in traffic.ops if op == "put" and isinstance(v, m.Pose) and v.robot == "r2"][-1]
    assert where["r2"] == (last_r2.x, last_r2.y)
    res = _run("log", "plot", str(path), "-o", str(tmp_path / "no-such-dir" / "x.png"))
    assert res.exit_code == 2


def _drawn(fig) -> tuple[dict[str, shapely.Polygon], set[str]]:
    """Object patches (gid object/<id>) as polygons, and the gids of every drawn line."""
    ax = fig.axes[0]
    objects = {}
    for patch in ax.patches:
        gid = patch.get_gid() or ""
        if gid.startswith("object/"):
            objects[gid[len("object/"):]] = shapely.Polygon(patch.get_path().vertices[:-1])
    lines = {ln.get_gid() for ln in ax.lines if ln.get_gid()}
    return objects, lines


def _assert_site_objects_drawn(fig, mission) -> None:
    objects, lines = _drawn(fig)
    assert set(objects) == {o.id for o in mission.objects}
    for o in mission.objects:
        shape = shape_of(o)
        assert objects[o.id].symmetric_difference(shape).area < 0.01 * shape.area, o.id
    assert {"path/r1", "path/r2", "lost/r2", "revision/2"} <= lines


def test_plot_draws_the_objects_from_the_recorded_mission(fixture_log):
    path, traffic = fixture_log
    log = read_log(str(path))
    assert log_site(log).source == "mission"
    fig = log_figure(log)
    _assert_site_objects_drawn(fig, traffic.mission)
    required = [c for c in fig.axes[0].collections if c.get_gid() == "required"]
    assert len(required) == 1 and len(required[0].get_segments()) == sum(e.required for e in traffic.graph.edges)


def test_plot_draws_the_objects_from_the_scene_when_the_mission_is_not_in_the_metadata(fixture_log, tmp_path):
    path, traffic = fixture_log
    old = tmp_path / "no-mission-metadata.mcap"
    rewrite_log(path, old, drop_metadata=("mission",))
    log = read_log(str(old))
    assert "mission" not in log.metadata
    view = log_site(log)
    assert view.source == "scene" and len(view.r_min_rings) == len(view.r_max_rings) == len(traffic.mission.objects)
    _assert_site_objects_drawn(log_figure(log), traffic.mission)
    res = _run("log", "plot", str(old), "-o", str(tmp_path / "old.png"))
    assert res.exit_code == 0, res.output


def test_plot_without_objects_in_the_log_draws_the_graph_and_names_the_objects(tmp_path):
    path = tmp_path / "graph-only.mcap"
    traffic = record_fixture(path, with_mission=False)
    log = read_log(str(path))
    view = log_site(log)
    assert view.source == "graph" and not view.objects
    names = {o.id for o in traffic.mission.objects}
    assert view.labels and {lab[0] for lab in view.labels} <= names
    fig = log_figure(log)
    objects, lines = _drawn(fig)
    assert not objects and {"path/r1", "path/r2", "lost/r2"} <= lines
    required = [c for c in fig.axes[0].collections if c.get_gid() == "required"]
    assert len(required[0].get_segments()) == sum(e.required for e in traffic.graph.edges)
    assert {t.get_text() for t in fig.axes[0].texts} >= {lab[0] for lab in view.labels}


@pytest.mark.parametrize("into_live", [False, True], ids=["under-replay-prefix", "into-live"])
def test_replay_republishes_the_recorded_traffic(fixture_log, into_live):
    """By default under replay/ (never into a live mission); --into-live to the original keys."""
    path, _traffic = fixture_log
    pre = "" if into_live else "replay/"
    log = read_log(str(path))
    expected: dict[str, list[bytes]] = defaultdict(list)
    for lm in log.messages:
        if lm.topic.startswith("bcov/"):
            expected[pre + lm.topic].append(lm.data)
    total = sum(len(v) for v in expected.values())
    got: dict[str, list[bytes]] = defaultdict(list)
    tokens: list[tuple[str, str]] = []
    lock = threading.Lock()

    def on_sample(s):
        with lock:
            got[str(s.key_expr)].append(s.payload.to_bytes())

    def on_token(s):
        with lock:
            tokens.append((str(s.key_expr), "put" if s.kind == zenoh.SampleKind.PUT else "delete"))

    with router() as ep:
        sub_s = zenoh.open(bus.client_config([ep]))
        try:
            sub = sub_s.declare_subscriber("**", on_sample)
            lsub = sub_s.liveliness().declare_subscriber("**", on_token)
            res = _run("log", "replay", str(path), "--connect", ep, "--speed", "4", "--wait", "10", *(["--into-live"] if into_live else []))
            assert res.exit_code == 0, res.output
            assert f"replayed {total + sum(lm.topic == '/liveliness' for lm in log.messages)} samples" in res.output
            wait_until(lambda: sum(len(v) for v in got.values()) >= total, what=f"replayed samples {total} {[(k, len(v), len(got[k])) for k, v in expected.items()]}")
            sub.undeclare()
            lsub.undeclare()
        finally:
            sub_s.close()
    assert dict(got) == dict(expected)  # same keys, same bytes, same order per key
    assert (pre + "bcov/fixture/robot/r2/alive", "put") in tokens and (pre + "bcov/fixture/robot/r2/alive", "delete") in tokens


def test_replay_rejects_a_bad_speed(fixture_log):
    path, _ = fixture_log
    res = _run("log", "replay", str(path), "--speed", "0")
    assert res.exit_code == 2 and "speed" in res.output


def test_recover_of_a_complete_file_is_a_faithful_copy(fixture_log, tmp_path):
    path, _ = fixture_log
    out = tmp_path / "copy.mcap"
    res = _run("log", "recover", str(path), "-o", str(out))
    assert res.exit_code == 0 and "the file was complete" in res.output
    a, b = read_log(str(path)), read_log(str(out))
    assert [(x.topic, x.log_time, x.publish_time, x.data) for x in a.messages] == \
           [(x.topic, x.log_time, x.publish_time, x.data) for x in b.messages]
    assert {k: v for k, v in b.metadata.items() if k != "recovered"} == a.metadata
    assert validate_strict(out).returncode == 0


def _damaged(fixture_log, tmp_path):
    path, _ = fixture_log
    data = path.read_bytes()
    missing = tmp_path / "missing.mcap"
    not_mcap = tmp_path / "text.mcap"
    not_mcap.write_text("this is not an MCAP file\n")
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    truncated = tmp_path / "truncated.mcap"
    truncated.write_bytes(data[: len(data) // 2])
    corrupt = tmp_path / "corrupt.mcap"
    mid = bytearray(data)
    at = len(data) // 3
    mid[at:at + 64] = bytes(b ^ 0x5A for b in mid[at:at + 64])
    corrupt.write_bytes(bytes(mid))
    return {"missing": missing, "not MCAP": not_mcap, "empty": empty, "truncated": truncated, "corrupt": corrupt}


@pytest.mark.parametrize("command", [["info"], ["paths", "--json"], ["plot", "-o", "OUT"], ["replay", "--wait", "0"]],
                         ids=["info", "paths", "plot", "replay"])
def test_damaged_files_exit_2_with_a_clear_error(fixture_log, tmp_path, command):
    for what, bad in _damaged(fixture_log, tmp_path).items():
        args = [str(tmp_path / "out.png") if a == "OUT" else a for a in command]
        res = _run("log", args[0], str(bad), *args[1:])
        assert res.exit_code == 2, (what, res.output)
        assert res.output.startswith("error: ") and str(bad) in res.output, (what, res.output)
        assert "Traceback" not in res.output
        expect = {"missing": "no such file", "not MCAP": "not an MCAP file", "empty": "not an MCAP file",
                  "truncated": "log recover", "corrupt": "corrupt"}[what]
        assert expect in res.output, (what, res.output)


def test_recover_refuses_non_mcap_and_saves_a_truncated_prefix(fixture_log, tmp_path):
    bad = _damaged(fixture_log, tmp_path)
    for what in ("missing", "not MCAP", "empty"):
        res = _run("log", "recover", str(bad[what]))
        assert res.exit_code == 2 and res.output.startswith("error: "), what
    out = tmp_path / "prefix.mcap"
    res = _run("log", "recover", str(bad["truncated"]), "-o", str(out))
    assert res.exit_code == 0, res.output
    full = read_log(str(fixture_log[0])).messages
    got = read_log(str(out)).messages
    assert 0 < len(got) < len(full)
    assert [x.data for x in got] == [x.data for x in full[: len(got)]]
    assert validate_strict(out).returncode == 0


def test_plot_of_a_large_fleet_keeps_the_legend_short():
    from executive.log_tools import Log, LogMessage

    msgs = []
    for k in range(3):
        for i in range(30):
            pose = m.Pose(robot=f"r{i + 1}", x=10.0 * i + k, y=2.0 * k, heading=0.0, plan_seq=1, state="driving",
                          remaining=1.0, stamp=1000.0 + k)
            t = int((1000.0 + k) * 1e9) + i
            msgs.append(LogMessage(f"bcov/big/robot/r{i + 1}/pose", "bcov.Pose", t, t, m.encode(pose)))
    log = Log(path="big.mcap", messages=msgs, metadata={}, channels={}, complete=True)
    fig = log_figure(log)
    _objects, lines = _drawn(fig)
    assert {f"path/r{i + 1}" for i in range(30)} <= lines
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert labels == ["robot paths (30)"]
    assert log_site(log).source == ""


def _memory_log(traffic, unheard: frozenset[int] = frozenset()):
    """The log a recorder would write of ``traffic``'s puts (and the supervisor's graph), in memory,
    without the ops at the indices ``unheard``."""
    from executive.log_tools import Log, LogMessage

    ks = bus.KeySpace(traffic.mission.name)
    graph_msg = m.GraphMessage(mission=traffic.mission.name, digest=m.graph_digest(traffic.graph),
                               speed=traffic.mission.team.speed, graph=traffic.graph)
    puts = [(ks.graph, graph_msg)] + [(k, v) for i, (op, k, v) in enumerate(traffic.ops) if op == "put" and i not in unheard]
    msgs = [LogMessage(topic=k, schema=f"bcov.{type(v).__name__}", log_time=(j + 1) * 10_000_000,
                       publish_time=(j + 1) * 10_000_000, data=m.encode(v)) for j, (k, v) in enumerate(puts)]
    return Log(path="<memory>", messages=msgs, metadata={}, channels={k: f"bcov.{type(v).__name__}" for k, v in puts},
               complete=True)


def test_an_edge_whose_start_went_unheard_is_still_a_driven_piece():
    """A robot cut from its router finishes, after the heal, the edge it started out of contact: its
    start and its poses were never heard, only its finish (the partition test once lost 10 % of an
    object's boundary this way).  The finish names the edge and where it was driven from, so the
    whole edge is a driven piece of its own, with no line drawn to it from the poses before."""
    from executive.log_tools import driven_paths

    traffic = mission_traffic()
    ops = traffic.ops
    prog = [(i, v) for i, (op, _k, v) in enumerate(ops) if op == "put" and isinstance(v, m.Progress) and v.robot == "r1" and v.plan_seq == 1]
    starts = [(i, v) for i, v in prog if v.event == "start"]
    # a required edge of r1 after its first: the cut swallows the previous edge's finish, this
    # edge's start and every pose and heartbeat in between
    k, (i_start, cut_edge) = next((k, sv) for k, sv in enumerate(starts) if k > 0 and traffic.graph.edges[sv[1].edge].required)
    i_from = next(i for i, v in prog if v.event == "finish" and v.edge == starts[k - 1][1].edge)
    i_to = next(i for i, v in prog if i > i_start and v.event == "finish")
    unheard = frozenset(range(i_from, i_to))
    assert isinstance(ops[i_to][2], m.Progress) and ops[i_to][2].edge == cut_edge.edge
    log = _memory_log(traffic, unheard)
    r1 = next(p for p in driven_paths(log) if p.robot == "r1")
    edge_pts = [tuple(w) for w in traffic.graph.edges[cut_edge.edge].waypoints]
    assert any(_runs_in(piece, edge_pts) for piece in r1.pieces()), "the edge finished after the heal is missing"
    # its own piece: no chord from the last pose heard to the edge
    piece = next(pc for pc in r1.pieces() if _runs_in(pc, edge_pts))
    assert len(piece) == len(edge_pts)
    # and the whole log's paths still inspect the whole boundary
    rep = coverage(traffic.mission.objects, traffic.mission.sensor, [pc for p in driven_paths(log) for pc in p.pieces()])
    assert rep.overall_pct == pytest.approx(100.0)


def test_a_turn_back_is_drawn_from_where_the_robot_turned():
    """A revision can turn a robot back mid-edge (``Assignment.turn_back``): its agent then starts the
    edge again, from the far vertex (``from_vertex``) but at the point where it turned (``x, y``),
    and finishes it where it began.  The path is the half it drove there and back, not the whole
    edge: the far half was never driven (nor inspected)."""
    from executive.log_tools import driven_paths

    traffic = mission_traffic()
    ks = bus.KeySpace(traffic.mission.name)
    ops = traffic.ops
    i_first = next(i for i, (op, _k, v) in enumerate(ops) if op == "put" and isinstance(v, m.Progress) and v.robot == "r1"
                   and v.event == "start" and len(traffic.graph.edges[v.edge].waypoints) >= 3)
    go = ops[i_first][2]
    e = traffic.graph.edges[go.edge]
    pts = [tuple(p) for p in driven_waypoints(e, go.from_vertex)]
    mid = len(pts) // 2
    there, back = pts[: mid + 1], pts[mid::-1]
    far_half = pts[mid:]
    turn = [("put", ks.progress("r1"), m.Progress(robot="r1", plan_seq=1, tour_index=-1, edge=go.edge, fraction=0.0,
                                                  x=there[-1][0], y=there[-1][1], event="start", edges_done=[],
                                                  from_vertex=go.to_vertex, to_vertex=go.from_vertex))]
    poses = [("put", ks.pose("r1"), m.Pose(robot="r1", x=x, y=y, heading=0.0, plan_seq=1, state="driving", remaining=1.0))
             for x, y in there + back[1:]]
    finish = [("put", ks.progress("r1"), m.Progress(robot="r1", plan_seq=1, tour_index=-1, edge=go.edge, fraction=1.0,
                                                    x=back[-1][0], y=back[-1][1], event="finish", edges_done=[],
                                                    from_vertex=go.to_vertex, to_vertex=go.from_vertex))]
    head = [op for op in ops[:i_first] if not (op[0] == "put" and isinstance(op[2], (m.Pose, m.Progress)))]
    traffic.ops = head + [ops[i_first]] + poses[: mid + 1] + turn + poses[mid + 1:] + finish
    r1 = next(p for p in driven_paths(_memory_log(traffic)) if p.robot == "r1")
    assert _runs_in(r1.waypoints, there), r1.waypoints
    assert not _runs_in(r1.waypoints, far_half), "the far half of the edge was never driven"
