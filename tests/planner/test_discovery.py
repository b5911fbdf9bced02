"""Robots that discover objects (issue 13 pt 3): the sensor geometry of ``planner.discovery`` and
the mission core's handling of detections: added once, duplicates and refusals counted."""

from __future__ import annotations

import pytest

from planner import mission_core as core
from planner.discovery import detected_object, outline, sightings
from planner.mission import Circle, SiteObject, load, load_objects
from planner.shapes import shape_of
from tests.executive.procs import MISSIONS


def _box(oid, x0, y0, x1, y1):
    return SiteObject(id=oid, polygon=[(x0, y0), (x1, y0), (x1, y1), (x0, y1)])


def test_an_object_is_seen_within_r_max_and_not_beyond():
    obj = _box("u", 10.0, -1.0, 12.0, 1.0)  # nearest boundary point to the x axis origin side: x = 10
    assert sightings([(-20.0, 0.0), (-0.5, 0.0)], [obj], [], r_max=10.0) == []
    seen = sightings([(-20.0, 0.0), (5.0, 0.0)], [obj], [], r_max=10.0)
    assert [f[0] for f in seen] == ["u"]
    (x, y) = seen[0][1]
    assert 0.0 - 1e-9 <= x <= 10.0 / 16 + 1e-9 and y == 0.0  # the first path sample within r_max of x = 10


def test_a_known_object_in_between_blocks_the_line_of_sight():
    target = _box("u", 10.0, -1.0, 12.0, 1.0)
    wall = _box("wall", 5.0, -6.0, 6.0, 6.0)
    assert sightings([(0.0, 0.0), (1.0, 0.0)], [target], [wall], r_max=30.0) == []
    # from high enough the sight line passes over the wall
    seen = sightings([(0.0, 0.0), (0.0, 20.0)], [target], [wall], r_max=30.0)
    assert [f[0] for f in seen] == ["u"] and seen[0][1][1] > 13.0  # over the corner (6, 6)


def test_sightings_come_in_the_order_the_path_meets_them():
    a, b = _box("a", 40.0, 3.0, 42.0, 5.0), _box("b", 10.0, 3.0, 12.0, 5.0)
    assert [f[0] for f in sightings([(0.0, 0.0), (60.0, 0.0)], [a, b], [], r_max=5.0)] == ["b", "a"]


def test_the_outline_is_the_world_shape_as_a_convex_polygon():
    c = SiteObject(id="c", circle=Circle((3.0, 4.0), 2.0))
    det = detected_object("c", outline(c))
    assert det.polygon is not None and len(det.polygon) >= 64
    assert shape_of(det).symmetric_difference(shape_of(c)).area < 1e-9
    assert shape_of(det).convex_hull.equals(shape_of(det))


@pytest.fixture(scope="module")
def sparse():
    return load(MISSIONS / "sparse.toml")


def _started(mission, k=2):
    s, _ = core.start(core.Started(t=0.0, config=core.CoreConfig(robots=k), mission=mission))
    for n in [f"r{i + 1}" for i in range(k)]:
        s, _ = core.step(s, core.Joined(t=0.1, robot=n))
        s, _ = core.step(s, core.Beat(t=0.1, robot=n, state="driving", plan_seq=1))
    return s


def _detect(state, obj, robot="r1", t=1.0):
    return core.step(state, core.AddObjects(t=t, objects=(detected_object(obj.id, outline(obj)),), detected_by=robot))


def _kinds(actions):
    return [a.kind for a in actions if isinstance(a, core.Emit)]


def test_a_detection_overlapping_a_known_object_is_refused_counted_and_the_mission_goes_on(sparse):
    s = _started(sparse)
    tank = next(o for o in sparse.objects if o.id == "west-tank")
    ghost = SiteObject(id="ghost", circle=Circle((tank.circle.center[0] + 3.0, tank.circle.center[1]), 4.0))
    s2, acts = _detect(s, ghost)
    assert _kinds(acts) == ["detection_refused"]
    assert "overlap" in next(a.detail for a in acts if isinstance(a, core.Emit))
    assert s2.detections == (0, 0, 1)
    assert s2.phase == "running" and s2.plan_seq == s.plan_seq and s2.digest == s.digest
    assert not [a for a in acts if isinstance(a, (core.Publish, core.CommandReply, core.End))]
    # too close (spacing rule 2*r_min), not overlapping: refused too
    r_min = sparse.sensor.r_min
    near = SiteObject(id="near", circle=Circle((tank.circle.center[0], tank.circle.center[1] + tank.circle.radius + r_min + 2.0), 2.0))
    s3, acts = _detect(s2, near, robot="r2")
    assert _kinds(acts) == ["detection_refused"] and "apart" in acts[-1].detail and s3.detections == (0, 0, 2)
    # an outline no perception stack gives (beyond the mission files' magnitude limit): refused
    s3, acts = core.step(s3, core.AddObjects(t=1.0, objects=(detected_object("far", [(0.0, 0.0), (1e300, 0.0), (0.0, 1e300)]),), detected_by="r1"))
    assert _kinds(acts) == ["detection_refused"] and "magnitude" in acts[-1].detail and s3.detections == (0, 0, 3)
    # and a good detection afterwards is still added
    world = load_objects(MISSIONS / "sparse-world.toml", sparse)
    s4, acts = _detect(s3, world[0])
    assert "detected" in _kinds(acts) and s4.detections == (1, 0, 3) and s4.plan_seq == s.plan_seq + 1


def test_duplicate_detections_add_the_object_once(sparse):
    s = _started(sparse)
    world = load_objects(MISSIONS / "sparse-world.toml", sparse)
    obj = world[0]
    s, acts = _detect(s, obj, robot="r1")
    assert "detected" in _kinds(acts) and any(isinstance(a, core.GraphChanged) for a in acts)
    seq, digest, n = s.plan_seq, s.digest, len(s.mission.objects)
    for robot in ("r2", "r1"):  # another robot, and the same one again
        s, acts = _detect(s, obj, robot=robot, t=2.0)
        assert acts == []
    assert (s.plan_seq, s.digest, len(s.mission.objects)) == (seq, digest, n)
    assert [o.id for o in s.mission.objects].count(obj.id) == 1
    assert s.detections == (1, 2, 0)
    # the added object's boundary edges are required now
    assert any(obj.id in e.objects for e in s.graph.edges if e.id in s.required)


def test_detections_replay_to_the_same_state(sparse):
    world = load_objects(MISSIONS / "sparse-world.toml", sparse)
    events = [core.Started(t=0.0, config=core.CoreConfig(robots=2), mission=sparse),
              core.Joined(t=0.1, robot="r1"), core.Beat(t=0.1, robot="r1", state="driving", plan_seq=1)]
    events += [core.AddObjects(t=1.0 + i, objects=(detected_object(o.id, outline(o)),), detected_by="r1") for i, o in enumerate(world)]
    events.append(events[-1])
    a = [st.fingerprint() for _, st, _ in core.replay(events)]
    b = [st.fingerprint() for _, st, _ in core.replay(events)]
    assert a == b and a[-1]["plan_seq"] == 3


def test_simulate_with_a_world_detects_in_time_order_and_inspects_every_world_object():
    """`simulate --world` offline (``planner.discovery.discover`` around ``planner.simulate``): each
    hidden object is added at the instant a robot's path first comes within r_max of it with a clear
    sight line, the run is revised, and the driven paths inspect every world object at 100%; an
    object overlapping a known one is refused, not added."""
    import math

    from shapely.geometry import Point

    from planner.coverage import coverage
    from planner.discovery import discover
    from planner.graph import build_graph
    from planner.krpp import solve
    from planner.network import network_from_graph, shortest_paths
    from planner.simulate import simulate

    m = load(MISSIONS / "lone.toml")
    g = build_graph(m)
    net = network_from_graph(g)
    sp = shortest_paths(net)
    plan = solve(net, sp, 2)
    hidden = [SiteObject(id="h-east", circle=Circle((84.0, 40.0), 4.0)), SiteObject(id="h-north", circle=Circle((50.0, 76.0), 4.0))]
    ghost = SiteObject(id="ghost", circle=Circle((60.0, 40.0), 4.0))  # pokes out of the tank: seen, refused
    events, result, refused = discover(m, hidden + [ghost], [], lambda evs: simulate(m, g, net, sp, plan, evs))
    added = [e for e in events if e.kind == "add_object"]
    assert sorted(o.id for e in added for o in e.objects) == ["h-east", "h-north"]
    assert [e.t for e in added] == sorted(e.t for e in added) and all(0 < e.t < result.makespan for e in added)
    assert len(refused) == 1 and "overlap" in refused[0]
    for e in added:  # at that instant the detecting robot is within r_max of the object's boundary
        robot = e.source.split("detected by ")[1]
        r = next(x for x in result.robots if x.robot == robot)
        i = next(i for i, t in enumerate(r.times) if t >= e.t - 1e-9)
        pts = [r.waypoints[max(i - 1, 0)], r.waypoints[i]]
        d = min(shape_of(e.objects[0]).exterior.distance(Point(p)) for p in pts)
        assert d <= m.sensor.r_max + math.dist(*pts) + 1e-6
    rep = coverage(list(m.objects) + hidden, m.sensor, [r.waypoints for r in result.robots])
    assert rep.overall_pct == 100.0 and not rep.intrusions, rep.per_object


def test_each_shipped_world_is_valid_against_its_mission_and_hidden_from_it():
    from tests.common import SHIPPED_MISSIONS, SHIPPED_WORLDS

    assert SHIPPED_WORLDS and not set(SHIPPED_WORLDS) & set(SHIPPED_MISSIONS)
    for path in SHIPPED_WORLDS:
        mission = load(path.with_name(path.name.replace("-world", "")))
        world = load_objects(path, mission)
        assert len(world) >= 2 and not {o.id for o in world} & {o.id for o in mission.objects}
