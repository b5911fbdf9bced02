"""The coverage oracle (planner.coverage): the sensor model of Section II.

Every case checks a property that breaks if the model does: the band, the
normal rays and cones, occlusion, segments (not waypoints), percentages by
length, intrusions.  A brute-force ray-casting reference cross-checks the fast
implementation on seeded random fields.
"""

from __future__ import annotations

import math
import random

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString
from shapely.ops import substring

from planner.coverage import (
    DEFAULT_TOLERANCE,
    RADIAL_SLACK,
    CoverageReport,
    coverage,
    inspected_intervals,
    path_intrusions,
)
from planner.errors import PlannerError
from planner.mission import Sensor, SiteObject
from planner.shapes import shape_of
from tests.common import CANONICAL, circle, ellipse, mission_from, random_mission, square, triangle
from tests.planner.coverage_support import (
    already_inspected,
    boundary_samples,
    covered_fraction,
    covered_mask,
    inspected_at,
)

R_MIN, R_MAX = 5.0, 25.0
SENSOR = Sensor(r_min=R_MIN, r_max=R_MAX)


def loop(obj: SiteObject, r: float = R_MIN, join: str = "round") -> list[tuple[float, float]]:
    """The offset curve of the object's polygon at distance r (S_min for r = r_min)."""
    ring = shape_of(obj).buffer(r, join_style=join).exterior
    return [tuple(p) for p in shapely.get_coordinates(ring)]


def arc(center, radius, a0, a1, n=720):
    th = np.linspace(a0, a1, n)
    return [(center[0] + radius * math.cos(t), center[1] + radius * math.sin(t)) for t in th]


def perimeter(obj: SiteObject) -> float:
    return shape_of(obj).exterior.length


CIRC = circle("c", (0.0, 0.0), 10.0)
SQ = square("s", (0.0, 0.0), 20.0)  # x, y in [-10, 10]


# ---- circle ------------------------------------------------------------------


def test_circle_on_s_min_loop_is_fully_inspected():
    rep = coverage([CIRC], SENSOR, [loop(CIRC)])
    assert isinstance(rep, CoverageReport)
    assert rep.overall_pct == 100.0
    assert rep.per_object == {"c": 100.0}
    assert rep.uncovered == {}
    assert rep.intrusions == []


@pytest.mark.parametrize("radius", [10.0 + R_MIN, 10.0 + (R_MIN + R_MAX) / 2, 10.0 + R_MAX * 0.999])
def test_circle_on_a_circle_inside_the_band_is_fully_inspected(radius):
    rep = coverage([CIRC], SENSOR, [arc((0, 0), radius, 0, 2 * math.pi)])
    assert rep.overall_pct == 100.0


@pytest.mark.parametrize("radius", [10.0 + 0.9 * R_MIN, 10.0 + 1.05 * R_MAX, 10.0 + 3 * R_MAX])
def test_circle_from_outside_the_band_is_not_inspected(radius):
    rep = coverage([CIRC], SENSOR, [arc((0, 0), radius, 0, 2 * math.pi)])
    assert rep.overall_pct == 0.0
    assert rep.per_object["c"] == 0.0
    # the whole boundary is reported uncovered, and it is the object's boundary
    pieces = rep.uncovered["c"]
    assert sum(math.dist(p, q) for p, q in pieces) == pytest.approx(perimeter(CIRC))
    ring = shape_of(CIRC).exterior
    assert all(ring.distance(shapely.Point(p)) < 1e-9 for p, _ in pieces)


def test_radial_slack_is_relative_and_small():
    # just inside the slack counts, just outside does not
    inside = 10.0 / math.cos(math.pi / 128) + R_MIN * (1 - 0.5 * RADIAL_SLACK)
    outside = 10.0 / math.cos(math.pi / 128) + R_MIN * (1 - 3 * RADIAL_SLACK)
    assert coverage([CIRC], SENSOR, [arc((0, 0), inside, 0, 2 * math.pi, 4000)]).overall_pct == 100.0
    # the 128-gon's edges are at 10 from the centre, its corners further: from a
    # circle too close by 3 slacks no point of the polygon is far enough
    assert coverage([CIRC], SENSOR, [arc((0, 0), outside - 0.01, 0, 2 * math.pi, 4000)]).overall_pct == 0.0


@pytest.mark.parametrize("a0,a1", [(0.0, math.pi), (0.3, 0.3 + math.pi / 2), (-1.0, 1.0)])
def test_circle_partial_arc_gives_its_angular_fraction(a0, a1):
    rep = coverage([CIRC], SENSOR, [arc((0, 0), 15.0, a0, a1)])
    expected = 100.0 * (a1 - a0) / (2 * math.pi)
    # one 128-gon edge (2.8 deg) of slack at each end
    assert rep.per_object["c"] == pytest.approx(expected, abs=100.0 / 128 * 2)
    assert rep.overall_pct == rep.per_object["c"]
    # the uncovered pieces are on the other side of the circle
    mid = (a0 + a1) / 2 + math.pi
    far = (15 * math.cos(mid), 15 * math.sin(mid))
    assert any(math.dist(p, far) < 6.0 for p, _ in rep.uncovered["c"])
    near = (10 * math.cos((a0 + a1) / 2), 10 * math.sin((a0 + a1) / 2))
    assert all(math.dist(p, near) > 1.0 for piece in rep.uncovered["c"] for p in piece)


# ---- square ------------------------------------------------------------------


@pytest.mark.parametrize("join", ["round", "mitre"])
def test_square_offset_loop_round_or_sharp_corners_is_fully_inspected(join):
    rep = coverage([SQ], SENSOR, [loop(SQ, join=join)])
    assert rep.overall_pct == 100.0


def test_square_corner_seen_through_its_normal_cone_only():
    # a short path across the diagonal of the corner (10, 10): its points'
    # nearest boundary point is the corner itself
    c = 10.0 + 10.0 / math.sqrt(2)
    path = [(c - 1.0, c + 1.0), (c + 1.0, c - 1.0)]
    rep = coverage([SQ], SENSOR, [path])
    assert rep.per_object["s"] < 0.1  # it sees a point, not a side
    mask = inspected_at([SQ], SENSOR, [path], {"s": [(10.0, 10.0), (10.0, 9.0), (9.0, 10.0), (-10.0, -10.0)]})["s"]
    assert mask.tolist() == [True, False, False, False]


def test_square_cone_fan_covers_both_sides_up_to_the_corner():
    # an L around the corner (10, 10), sharp (mitre) and at r_min: both adjacent
    # sides are inspected to the corner, with no gap there
    path = [(0.0, 15.0), (15.0, 15.0), (15.0, 0.0)]
    iv = inspected_intervals([SQ], SENSOR, [path])["s"]
    ring = shape_of(SQ).exterior
    s_corner = ring.project(shapely.Point(10.0, 10.0))
    assert any(a < s_corner - 9.9 and b > s_corner + 9.9 for a, b in iv)
    rep = coverage([SQ], SENSOR, [path])
    assert rep.per_object["s"] == pytest.approx(100.0 * 20.0 / 80.0, abs=0.01)


def test_square_one_side_only():
    path = [(-10.0, -10.0 - 2 * R_MIN), (10.0, -10.0 - 2 * R_MIN)]
    rep = coverage([SQ], SENSOR, [path])
    assert rep.per_object["s"] == pytest.approx(25.0, abs=1e-6)
    # the uncovered boundary is the three other sides
    assert sum(math.dist(p, q) for p, q in rep.uncovered["s"]) == pytest.approx(60.0)
    assert all(min(p[1], q[1]) > -10.0 + 1e-9 or max(p[1], q[1]) > -10.0 + 1e-9 for p, q in rep.uncovered["s"])


def test_long_segment_with_two_waypoints_inspects_along_its_length():
    # only two waypoints, both far outside the band: the segment between them counts
    y = -10.0 - (R_MIN + R_MAX) / 2
    rep = coverage([SQ], SENSOR, [[(-500.0, y), (500.0, y)]])
    assert rep.per_object["s"] == pytest.approx(25.0, abs=1e-6)
    # and the waypoints alone (as one-point paths) inspect nothing
    assert coverage([SQ], SENSOR, [[(-500.0, y)], [(500.0, y)]]).overall_pct == 0.0


def test_side_fraction_tracks_the_path_length():
    y = -10.0 - R_MIN * 2
    for x1 in (-5.0, 0.0, 7.5):
        rep = coverage([SQ], SENSOR, [[(-10.0, y), (x1, y)]])
        assert rep.per_object["s"] == pytest.approx(100.0 * (x1 + 10.0) / 80.0, abs=1e-6)


# ---- occlusion ------------------------------------------------------------------


def test_occlusion_by_another_object_blocks_the_sight_line():
    a = square("a", (0.0, 0.0), 20.0)  # right face x = 10, y in [-10, 10]
    b = SiteObject(id="b", polygon=[(20.0, -30.0), (24.0, -30.0), (24.0, 30.0), (20.0, 30.0)])  # a wall
    sensor = Sensor(r_min=R_MIN, r_max=40.0)
    path = [(30.0, -10.0), (30.0, 10.0)]  # 20 from a's right face, behind the wall
    right = [(10.0, y) for y in np.linspace(-9.5, 9.5, 20)]
    blocked = coverage([a, b], sensor, [path])
    assert blocked.per_object["a"] == 0.0
    assert not inspected_at([a, b], sensor, [path], {"a": right})["a"].any()
    # without the wall the same path sees the whole face
    clear = coverage([a], sensor, [path])
    assert clear.per_object["a"] == pytest.approx(25.0, abs=1e-6)
    assert inspected_at([a], sensor, [path], {"a": right})["a"].all()
    # the path sees the wall's far face, 6 away
    assert blocked.per_object["b"] == pytest.approx(100.0 * 20.0 / 128.0, abs=1e-6)


def test_partial_shadow():
    a = square("a", (0.0, 0.0), 20.0)
    b = square("b", (20.0 + 5.0, 5.0), 10.0)  # x in [20, 30], y in [0, 10]: shades the upper half of a's right face
    sensor = Sensor(r_min=R_MIN, r_max=40.0)
    path = [(35.0, -10.0), (35.0, 10.0)]
    rep = coverage([a, b], sensor, [path])
    assert rep.per_object["a"] == pytest.approx(100.0 * 10.0 / 80.0, abs=0.1)
    mask = inspected_at([a, b], sensor, [path], {"a": [(10.0, -5.0), (10.0, 5.0)]})["a"]
    assert mask.tolist() == [True, False]


def test_sight_line_grazing_an_object_is_not_blocked():
    a = square("a", (0.0, 0.0), 20.0)  # top face y = 10
    b = SiteObject(id="b", polygon=[(10.0, 20.0), (20.0, 20.0), (20.0, 30.0), (10.0, 30.0)])  # corner at (10, 20)
    sensor = Sensor(r_min=R_MIN, r_max=40.0)
    # the sight line from the top face's corner (10, 10) straight up runs along b's left side
    path = [(-10.0, 35.0), (10.0, 35.0)]
    mask = inspected_at([a, b], sensor, [path], {"a": [(10.0 - 1e-9, 10.0), (5.0, 10.0)]})["a"]
    assert mask.tolist() == [True, True]


# ---- intrusions ------------------------------------------------------------------


def test_path_through_an_object_is_an_intrusion():
    path = [(-50.0, 0.0), (-30.0, 0.0), (50.0, 0.0)]
    got = path_intrusions([SQ, CIRC_FAR], [loop(SQ), path])
    assert [(i.path_index, i.object_id) for i in got] == [(1, "s")]
    assert got[0].point == pytest.approx((-10.0, 0.0), abs=1e-4)  # where it enters
    rep = coverage([SQ, CIRC_FAR], SENSOR, [loop(SQ), path])
    assert rep.intrusions == got


CIRC_FAR = circle("far", (200.0, 0.0), 10.0)


def test_consecutive_segments_inside_one_object_are_one_intrusion():
    path = [(-50.0, 0.0), (-5.0, 0.0), (0.0, 1.0), (5.0, 0.0), (50.0, 0.0), (50.0, 50.0), (0.0, 2.0), (-50.0, 50.0)]
    got = path_intrusions([SQ], [path])
    assert [(i.path_index, i.object_id) for i in got] == [(0, "s"), (0, "s")]
    assert got[0].point == pytest.approx((-10.0, 0.0), abs=1e-4)


def test_tangent_or_touching_paths_are_not_intrusions():
    tangent_to_offset = [(-30.0, 15.0), (30.0, 15.0)]
    touching_side = [(-30.0, 10.0), (30.0, 10.0)]  # runs along the top side
    touching_corner = [(0.0, 20.0), (20.0, 0.0)]  # touches the corner (10, 10)
    on_circle = loop(CIRC_FAR, 0.0)  # the 128-gon itself
    got = path_intrusions([SQ, CIRC_FAR], [tangent_to_offset, touching_side, touching_corner, on_circle, loop(CIRC_FAR)])
    assert got == []
    # the 128-gon circumscribes the circle: a line tangent to the true circle cuts its corners
    assert [i.object_id for i in path_intrusions([CIRC], [[(-30.0, 10.0), (30.0, 10.0)]])] == ["c"]


def test_single_waypoint_inside_is_an_intrusion():
    got = path_intrusions([SQ, CIRC_FAR], [[(0.0, 0.0)], [(0.0, 100.0)], []])
    assert [(i.path_index, i.object_id, i.point) for i in got] == [(0, "s", (0.0, 0.0))]


# ---- other shapes, several objects, determinism ------------------------------------


@pytest.mark.parametrize(
    "obj",
    [
        ellipse("e", (0.0, 0.0), (14.0, 4.0), 30.0),
        ellipse("thin", (0.0, 0.0), (20.0, 1.0), -70.0),
        triangle("t", (0.0, 0.0), 12.0),
    ],
)
def test_ellipse_and_triangle_loops(obj):
    assert coverage([obj], SENSOR, [loop(obj)]).overall_pct == 100.0
    assert coverage([obj], SENSOR, [loop(obj, (R_MIN + R_MAX) / 2)]).overall_pct == 100.0
    assert coverage([obj], SENSOR, [loop(obj, 0.9 * R_MIN)]).overall_pct == 0.0
    assert coverage([obj], SENSOR, [loop(obj, 1.1 * R_MAX)]).overall_pct == 0.0


def test_triangle_side_fraction():
    t = triangle("t", (0.0, 0.0), 12.0)
    poly = shape_of(t)
    pts = np.asarray(poly.exterior.coords)[:-1]
    for k in range(3):
        a, b = pts[k], pts[(k + 1) % 3]
        e = (b - a) / np.linalg.norm(b - a)
        n = np.array([e[1], -e[0]])  # outward (counter-clockwise polygon)
        off = n * 10.0
        path = [tuple(a + off - 3 * e), tuple(b + off + 3 * e)]
        rep = coverage([t], SENSOR, [path])
        assert rep.per_object["t"] == pytest.approx(100.0 * np.linalg.norm(b - a) / poly.exterior.length, abs=1e-6)


def test_several_objects_report_per_object_and_overall_by_length():
    a = circle("a", (0.0, 0.0), 10.0)
    b = square("b", (200.0, 0.0), 30.0)
    rep = coverage([a, b], SENSOR, [loop(a)])
    assert rep.per_object == {"a": 100.0, "b": 0.0}
    la, lb = perimeter(a), perimeter(b)
    assert rep.overall_pct == pytest.approx(100.0 * la / (la + lb))
    assert set(rep.uncovered) == {"b"}
    both = coverage([a, b], SENSOR, [loop(b), loop(a)])
    assert both.overall_pct == 100.0


def test_neighbour_loop_also_inspects():
    # b's S_min loop passes 10 from a's facing side: it inspects part of a too
    a = square("a", (0.0, 0.0), 20.0)
    b = square("b", (40.0, 0.0), 20.0)  # gap 20
    rep = coverage([a, b], SENSOR, [loop(b)])
    assert rep.per_object["b"] == 100.0
    assert 20.0 < rep.per_object["a"] <= 25.0 + 1e-9  # a's right face


def test_deterministic_and_independent_of_path_order_and_direction():
    objs = [SQ, circle("c2", (60.0, 0.0), 8.0), ellipse("e2", (0.0, 60.0), (12.0, 5.0), 20.0)]
    paths = [loop(SQ)[:40], arc((60, 0), 20, 0, 4), loop(objs[2])[10:90], [(-40, 30), (40, 30), (40, -30)]]
    r1 = coverage(objs, SENSOR, paths)
    r2 = coverage(objs, SENSOR, paths)
    assert r1 == r2
    r3 = coverage(objs, SENSOR, [list(reversed(p)) for p in reversed(paths)])
    for k in r1.per_object:
        assert r3.per_object[k] == pytest.approx(r1.per_object[k], abs=1e-9)


def test_splitting_a_path_into_pieces_changes_nothing():
    whole = loop(ELL)
    pieces = [whole[i : i + 8] for i in range(0, len(whole) - 1, 7)]
    assert coverage([ELL], SENSOR, pieces).overall_pct == 100.0
    half = arc((0, 0), 20, 0, math.pi)
    split = [half[:100], half[99:400], half[399:]]
    assert coverage([ELL], SENSOR, split).per_object == pytest.approx(coverage([ELL], SENSOR, [half]).per_object)


ELL = ellipse("ell", (0.0, 0.0), (12.0, 6.0), 0.0)


def test_gap_in_a_loop_is_found_and_small_gaps_within_tolerance_are_closed():
    whole = loop(CIRC, 10.0)  # the offset polygon of the 128-gon
    ring = LineString(whole)
    L = ring.length

    def cut(gap):
        # remove an arc of `gap` length of the path: the boundary loses about gap * 10/20
        a, b = 0.3 * L, 0.3 * L + gap
        first = substring(ring, b, L)
        second = substring(ring, 0, a)
        return [list(first.coords) + list(second.coords)[1:]]

    lost = coverage([CIRC], SENSOR, cut(4.0))
    assert 0.0 < 100.0 - lost.per_object["c"] < 100.0 * 4.0 / perimeter(CIRC)
    assert len(lost.uncovered["c"]) >= 1
    tiny = 0.5 * DEFAULT_TOLERANCE * R_MIN  # boundary gap ~ half of that, below the closing threshold
    assert coverage([CIRC], SENSOR, cut(tiny)).overall_pct == 100.0
    assert coverage([CIRC], SENSOR, cut(tiny), tolerance=0.0).overall_pct < 100.0


# ---- masks, fractions, intervals -------------------------------------------------


def test_covered_mask_and_fraction():
    objs = [CIRC, SQ_FAR]
    full = [loop(CIRC), loop(SQ_FAR)]
    half = [arc((0, 0), 15.0, 0, math.pi)]
    samples = boundary_samples(objs, SENSOR)
    m_full = covered_mask(objs, SENSOR, full)
    m_half = covered_mask(objs, SENSOR, half)
    assert [len(m) for m in m_full] == [len(s) for s in samples]
    assert all(m.all() for m in m_full)
    assert not m_half[1].any()
    frac = m_half[0].mean()
    assert frac == pytest.approx(0.5, abs=0.02)
    # the inspected samples are the upper half
    up = samples[0][:, 1] > 0.5
    down = samples[0][:, 1] < -0.5
    assert m_half[0][up].all() and not m_half[0][down].any()
    assert covered_fraction(objs, SENSOR, full, half) == 100.0
    assert covered_fraction(objs, SENSOR, half, full) == pytest.approx(100.0 * 0.5 * perimeter(CIRC) / (perimeter(CIRC) + 80.0), abs=1.0)
    assert covered_fraction(objs, SENSOR, half, [[(500.0, 500.0), (501.0, 500.0)]]) == 100.0


SQ_FAR = square("sq-far", (300.0, 0.0), 20.0)


def test_inspected_intervals_are_sorted_disjoint_and_within_the_perimeter():
    rng = random.Random(5)
    objs = [SQ, CIRC_FAR]
    paths = [[(rng.uniform(-40, 240), rng.uniform(-40, 40)) for _ in range(30)] for _ in range(4)]
    ivs = inspected_intervals(objs, SENSOR, paths)
    for obj in objs:
        L = perimeter(obj)
        iv = ivs[obj.id]
        for (a, b), (c, d) in zip(iv, iv[1:]):
            assert b < c
        assert all(0.0 <= a <= b <= L + 1e-9 for a, b in iv)
        got = coverage(objs, SENSOR, paths).per_object[obj.id]
        assert got == pytest.approx(100.0 * sum(b - a for a, b in iv) / L)


# ---- cross-check against brute-force ray casting ----------------------------------------


def _reference_mask(objects, sensor, paths, spacing=0.7):
    """Independent, slow reference: cast each sample's normal ray, intersect it with the
    paths, and test the sight line to each hit against the (slightly shrunk) objects.

    Samples are edge midpoints (corners have measure zero)."""
    polys = [shape_of(o) for o in objects]
    shrunk = [p.buffer(-1e-6 * max(p.bounds[2] - p.bounds[0], p.bounds[3] - p.bounds[1])) for p in polys]
    lines = shapely.MultiLineString([p for p in paths if len(p) >= 2])
    r_lo = sensor.r_min * (1 - RADIAL_SLACK)
    r_hi = sensor.r_max * (1 + RADIAL_SLACK)
    out = []
    for poly in polys:
        pts = np.asarray(poly.exterior.coords)
        samples, mask = [], []
        for a, b in zip(pts[:-1], pts[1:]):
            e = b - a
            L = np.linalg.norm(e)
            n = np.array([e[1], -e[0]]) / L
            k = max(1, math.ceil(L / spacing))
            for i in range(k):
                p = a + (i + 0.5) / k * e
                ray = LineString([p + r_lo * n, p + r_hi * n])
                hit = ray.intersection(lines)
                ok = False
                for q in shapely.get_coordinates(hit):
                    sight = LineString([p, q])
                    if not any(s.intersects(sight) for s in shrunk):
                        ok = True
                        break
                samples.append(p)
                mask.append(ok)
        out.append((np.asarray(samples), np.asarray(mask)))
    return out


@pytest.mark.parametrize("seed", range(8))
def test_agrees_with_brute_force_ray_casting_on_random_fields(seed):
    rng = random.Random(1000 + seed)
    mission = random_mission(rng, rng.randint(2, 5), tight=seed % 2 == 0, r_max=rng.choice([15.0, 25.0, 40.0]))
    objs, sensor = mission.objects, mission.sensor
    polys = [shape_of(o) for o in objs]
    minx = min(p.bounds[0] for p in polys) - 30
    maxx = max(p.bounds[2] for p in polys) + 30
    miny = min(p.bounds[1] for p in polys) - 30
    maxy = max(p.bounds[3] for p in polys) + 30
    paths = []
    for _ in range(4):  # random walks, which may cross objects and leave the band
        x, y = rng.uniform(minx, maxx), rng.uniform(miny, maxy)
        walk = [(x, y)]
        for _ in range(12):
            x = min(max(x + rng.uniform(-25, 25), minx), maxx)
            y = min(max(y + rng.uniform(-25, 25), miny), maxy)
            walk.append((x, y))
        paths.append(walk)
    k = rng.randrange(len(objs))  # plus part of one S_min loop
    ring = loop(objs[k], sensor.r_min * rng.uniform(1.0, 2.0))
    paths.append(ring[: len(ring) // 2])

    reference = _reference_mask(objs, sensor, paths)
    ivs = inspected_intervals(objs, sensor, paths, tolerance=0.0)
    got = inspected_at(objs, sensor, paths, {o.id: ref[0] for o, ref in zip(objs, reference)}, tolerance=0.0)
    shares = []
    for obj, poly, (pts, ref) in zip(objs, polys, reference):
        mine = got[obj.id]
        disagree = np.nonzero(mine != ref)[0]
        # disagreements only right at the ends of inspected stretches (bisection
        # resolution, a ray that only grazes a path, a sight line along a corner)
        ends = [s for iv in ivs[obj.id] for s in iv]
        for i in disagree:
            s = poly.exterior.project(shapely.Point(pts[i]))
            assert min((abs(s - e) for e in ends), default=math.inf) < 0.05, (obj.id, pts[i], bool(mine[i]))
        # and both measure the same share of the boundary
        assert abs(mine.mean() - ref.mean()) < 0.02
        shares.append(ref.mean())
    # the scenes are not trivial: some boundary seen, some not
    assert 0.0 < sum(shares) / len(shares) < 1.0


# ---- bad input ------------------------------------------------------------------


def test_bad_input_raises_planner_errors_naming_the_culprit():
    with pytest.raises(PlannerError, match="'s' appears twice"):
        coverage([SQ, SQ], SENSOR, [])
    with pytest.raises(PlannerError, match="r_min < r_max"):
        coverage([SQ], Sensor(r_min=5.0, r_max=5.0), [])
    with pytest.raises(PlannerError, match="path 1, waypoint 2"):
        coverage([SQ], SENSOR, [[(0.0, 20.0), (5.0, 20.0)], [(0.0, 30.0), (1.0, 30.0), (math.nan, 3.0)]])
    with pytest.raises(PlannerError, match="path 0"):
        coverage([SQ], SENSOR, [[(1.0, 2.0, 3.0)]])
    with pytest.raises(PlannerError, match="spacing"):
        coverage([SQ], SENSOR, [], spacing=0.0)
    with pytest.raises(PlannerError, match="tolerance"):
        coverage([SQ], SENSOR, [], tolerance=-1.0)
    dart = SiteObject(id="dart", polygon=[(0.0, 0.0), (10.0, 5.0), (0.0, 10.0), (3.0, 5.0)])
    with pytest.raises(PlannerError, match="'dart' is not convex"):
        coverage([dart], SENSOR, [])
    with pytest.raises(PlannerError, match="no object with id 'nope'"):
        inspected_at([SQ], SENSOR, [], {"nope": [(0.0, 0.0)]})


def test_degenerate_inputs_are_values():
    assert coverage([], SENSOR, [loop(SQ)]).overall_pct == 100.0
    rep = coverage([SQ], SENSOR, [])
    assert rep.overall_pct == 0.0 and rep.intrusions == []
    assert coverage([SQ], SENSOR, [[], [(0.0, 30.0)], [(1.0, 30.0), (1.0, 30.0)]]).overall_pct == 0.0


@pytest.mark.parametrize("spacing", [None, 100.0])
def test_a_straight_piece_that_dips_inside_r_min_between_two_good_ends(spacing):
    # a chord past the corner (200, 200) of a big square: its ends are 10 from
    # the sides, its middle 3 from the corner.  Only the parts of it at >= r_min
    # inspect: 5 of each side, and not the corner.  With a coarse spacing the
    # whole chord is one piece with both ends in the band.
    big = square("big", (0.0, 0.0), 400.0)
    c = 400.0 + 3.0 * math.sqrt(2)
    path = [(210.0, c - 210.0), (c - 210.0, 210.0)]
    rep = coverage([big], SENSOR, [path], spacing=spacing)
    assert rep.per_object["big"] == pytest.approx(100.0 * 10.0 / 1600.0, abs=0.005)
    mask = inspected_at([big], SENSOR, [path], {"big": [(200.0, 200.0), (200.0, 196.0), (196.0, 200.0)]}, spacing=spacing)
    assert mask["big"].tolist() == [False, True, True]


@pytest.mark.parametrize("spacing", [None, 100.0])
def test_a_piece_with_both_ends_beyond_r_max_that_passes_through_the_band(spacing):
    # a rod's short end (x = 500, y in [-1, 1]) seen from a segment 20 beyond it
    # whose ends are 35 away: with a coarse spacing it is one piece
    rod = SiteObject(id="rod", polygon=[(-500.0, -1.0), (500.0, -1.0), (500.0, 1.0), (-500.0, 1.0)])
    path = [(520.0, -30.0), (520.0, 30.5)]
    rep = coverage([rod], SENSOR, [path], spacing=spacing)
    assert rep.per_object["rod"] == pytest.approx(100.0 * 2.0 / 2004.0, abs=1e-6)


def test_already_inspected_per_target():
    objs = [CIRC, SQ_FAR]
    executed = [arc((0, 0), 15.0, 0, math.pi)]  # the upper half of the circle
    targets = [
        arc((0, 0), 18.0, 0.2, 1.0),  # within the executed stretch, from further out
        arc((0, 0), 18.0, 2.0, 4.0),  # leaves it
        loop(SQ_FAR)[:20],  # another object entirely
        [(500.0, 500.0), (510.0, 500.0)],  # inspects nothing
        arc((0, 0), 15.0, 0, math.pi),  # the executed path itself
    ]
    assert already_inspected(objs, SENSOR, executed, targets) == [True, False, False, True, True]
    assert already_inspected(objs, SENSOR, [], targets[:1]) == [False]
    for t, done in zip(targets, [True, False, False, True, True]):
        assert (covered_fraction(objs, SENSOR, executed, [t]) == 100.0) == done


def test_interval_shortfall():
    from planner.coverage import interval_shortfall

    # mine = [1, 4] and [8, 9]; have covers [0, 2] and [3, 10] (unsorted): missing [2, 3]
    assert interval_shortfall([(1.0, 4.0), (8.0, 9.0)], [(3.0, 10.0), (0.0, 2.0)], 10.0, 0.0) == pytest.approx((4.0, 1.0))
    # a hole no longer than the gap does not count
    assert interval_shortfall([(1.0, 4.0)], [(0.0, 2.0), (3.0, 10.0)], 10.0, 1.0) == pytest.approx((3.0, 0.0))
    # nothing seen: everything of mine is missing; nothing of mine: nothing needed
    assert interval_shortfall([(0.0, 10.0)], [], 10.0, 0.0) == pytest.approx((10.0, 10.0))
    assert interval_shortfall([], [(0.0, 1.0)], 10.0, 0.0) == (0.0, 0.0)


def test_inspected_intervals_each_is_one_call_per_path_set():
    from planner.coverage import inspected_intervals_each

    m = mission_from(CANONICAL)
    sets = [
        [[(5.0, 5.0), (60.0, 5.0)]],
        [[(55.0, 20.0), (55.0, 95.0)], [(10.0, 60.0), (50.0, 60.0)]],
        [],
        [[(200.0, 200.0), (210.0, 200.0)]],
    ]
    got = inspected_intervals_each(m.objects, m.sensor, sets)
    assert len(got) == len(sets)
    for paths, each in zip(sets, got):
        assert each == inspected_intervals(m.objects, m.sensor, paths)
    assert any(any(iv) for iv in got[1].values()) and not any(any(iv) for iv in got[3].values())


def test_intervals_of_unions_are_those_of_the_pieces_taken_together():
    """planner.cover evaluates the parts of the S_min curves once and takes each cover's pieces
    as unions of parts: a union's intervals must be exactly those of its paths evaluated together,
    including unions that go round a whole loop, share parts, or inspect nothing."""
    from planner.coverage import inspected_intervals_of_unions
    from planner.geometry import offset_ring, ring_slice
    from planner.shapes import shapes_of

    m = random_mission(random.Random(5), 6, tight=True)
    rings = [offset_ring(s, m.sensor.r_min, spacing=m.sensor.r_min / 2.0) for s in shapes_of(list(m.objects))]
    parts, unions, whole = [], [], []
    for ring in rings[:3]:
        cuts = list(range(0, len(ring), max(1, len(ring) // 7)))
        first = len(parts)
        parts += [[ring_slice(ring, a, b)] for a, b in zip(cuts, cuts[1:] + cuts[:1])]
        mine = list(range(first, len(parts)))
        unions += [mine[:2], mine[1:4], mine, mine[-1:] + mine[:1]]  # shared parts, the whole loop, across the cut
        whole.append([ring_slice(ring, cuts[0], cuts[0])])
    parts.append([[(900.0, 900.0), (910.0, 900.0)]])  # far from every object
    unions += [[len(parts) - 1], [0, len(parts) - 1]]
    got = inspected_intervals_of_unions(m.objects, m.sensor, parts, unions)
    assert len(got) == len(unions)
    for union, arcs in zip(unions, got):
        assert arcs == inspected_intervals(m.objects, m.sensor, [p for g in union for p in parts[g]])
    # a whole loop (its parts joined at the cuts) is what the unbroken loop inspects, and that is something
    for ring_no, loop in enumerate(whole):
        assert got[4 * ring_no + 2] == inspected_intervals(m.objects, m.sensor, loop)
        assert any(got[4 * ring_no + 2].values())
    assert not any(got[-2].values())
