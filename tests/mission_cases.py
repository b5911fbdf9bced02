"""Bad mission files, one per documented validation rule (issue 2), shared by the
planner tests (``loads``) and the CLI tests (``bcov-mission validate``).

Each case is ``(case_id, text, pattern)``: ``pattern`` is a regex that the one-line
message must contain (after the ``FILE: `` prefix), naming the object or field.
"""

from __future__ import annotations

BASE = """\
name = "base"
[sensor]
r_min = 5.0
r_max = 25.0
[depot]
position = [0.0, 0.0]
[team]
robots = 3
speed = 2.0
[[objects]]
id = "tank-1"
circle = { center = [50.0, 40.0], radius = 8.0 }
[[objects]]
id = "shed"
polygon = [[80.0, 10.0], [100.0, 10.0], [100.0, 25.0], [80.0, 25.0]]
[[objects]]
id = "silo"
ellipse = { center = [30.0, 90.0], axes = [12.0, 6.0], angle = 30.0 }
"""

SHED = "polygon = [[80.0, 10.0], [100.0, 10.0], [100.0, 25.0], [80.0, 25.0]]"
SILO = 'id = "silo"\nellipse = { center = [30.0, 90.0], axes = [12.0, 6.0], angle = 30.0 }'


def _sub(old: str, new: str, text: str = BASE) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


def _shed(points: str) -> str:
    return _sub(SHED, f"polygon = {points}")


def _without(section: str) -> str:
    lines = BASE.splitlines(keepends=True)
    start = lines.index(f"[{section}]\n")
    end = start + 1
    while end < len(lines) and not lines[end].startswith("["):
        end += 1
    return "".join(lines[:start] + lines[end:])


BAD_CASES: list[tuple[str, str, str]] = [
    # unknown fields
    ("unknown-field-in-shape", _sub("radius = 8.0", "radious = 8.0"), r"object 'tank-1': unknown field 'radious' in circle"),
    ("unknown-field-in-object", _sub('id = "silo"', 'id = "silo"\ncolour = "red"'), r"object 'silo': unknown field 'colour'"),
    ("unknown-field-in-section", _sub("speed = 2.0", "speed = 2.0\nsped = 3.0"), r"\[team\]: unknown field 'sped'"),
    ("unknown-top-level-field", _sub('name = "base"', 'name = "base"\nowner = "me"'), r"unknown top-level field 'owner'"),
    ("unknown-section", _sub("[sensor]", "[sensors]"), r"unknown top-level field 'sensors'"),
    # missing sections and fields
    ("missing-sensor", _without("sensor"), r"missing required section \[sensor\]"),
    ("missing-depot", _without("depot"), r"missing required section \[depot\]"),
    ("missing-team", _without("team"), r"missing required section \[team\]"),
    ("missing-r_max", _sub("r_max = 25.0\n", ""), r"\[sensor\]: missing required field 'r_max'"),
    ("missing-name", _sub('name = "base"\n', ""), r"missing required field 'name'"),
    ("missing-radius", _sub(", radius = 8.0", ""), r"object 'tank-1' circle: missing required field 'radius'"),
    ("missing-id", _sub('id = "silo"\n', ""), r"object #3: missing required field 'id'"),
    # wrong types and shapes of values
    ("string-number", _sub("r_min = 5.0", 'r_min = "five"'), r"\[sensor\] r_min: expected a number, got a string 'five'"),
    ("float-robots", _sub("robots = 3", "robots = 2.5"), r"\[team\] robots: expected an integer, got a number 2.5"),
    ("integer-id", _sub('id = "silo"', "id = 7"), r"object #3 id: expected a string"),
    ("point-length", _sub("position = [0.0, 0.0]", "position = [0.0, 0.0, 1.0]"), r"\[depot\] position: expected 2 numbers, got 3"),
    ("shape-not-table", _sub("circle = { center = [50.0, 40.0], radius = 8.0 }", "circle = 8.0"), r"object 'tank-1' circle: expected a table"),
    ("objects-not-array", _sub('name = "base"', 'name = "base"\nobjects = 3').split("[[objects]]")[0], r"objects: expected an array"),
    # NaN, infinity, negative numbers
    ("nan-r_min", _sub("r_min = 5.0", "r_min = nan"), r"\[sensor\] r_min: must be a finite number, got nan"),
    ("inf-radius", _sub("radius = 8.0", "radius = inf"), r"object 'tank-1' circle.radius: must be a finite number, got inf"),
    ("inf-vertex", _shed("[[80.0, 10.0], [-inf, 10.0], [100.0, 25.0]]"), r"object 'shed' polygon\[1\]\[0\]: must be a finite number, got -inf"),
    ("nan-depot", _sub("position = [0.0, 0.0]", "position = [0.0, nan]"), r"\[depot\] position\[1\]: must be a finite number, got nan"),
    ("nan-angle", _sub("angle = 30.0", "angle = nan"), r"object 'silo' ellipse.angle: must be a finite number"),
    ("inf-speed", _sub("speed = 2.0", "speed = inf"), r"\[team\] speed: must be a finite number, got inf"),
    ("negative-r_min", _sub("r_min = 5.0", "r_min = -5.0"), r"\[sensor\] r_min: must be > 0.0, got -5.0"),
    ("zero-r_min", _sub("r_min = 5.0", "r_min = 0.0"), r"\[sensor\] r_min: must be > 0.0, got 0.0"),
    ("negative-radius", _sub("radius = 8.0", "radius = -8.0"), r"object 'tank-1' circle.radius: must be > 0.0, got -8.0"),
    ("negative-axis", _sub("axes = [12.0, 6.0]", "axes = [12.0, -6.0]"), r"object 'silo' ellipse.axes\[1\]: must be > 0.0, got -6.0"),
    ("zero-speed", _sub("speed = 2.0", "speed = 0"), r"\[team\] speed: must be > 0.0, got 0"),
    # numbers too large for the geometry (issue 2 QA: 1e300 used to crash the graph build)
    ("huge-center", _sub("center = [50.0, 40.0]", "center = [1e300, 40.0]"), r"object 'tank-1' circle.center\[0\]: must be at most 1e\+09 in magnitude, got 1e\+300"),
    ("huge-integer-vertex", _shed("[[80, 10], [100000000000000000000000, 10], [100, 25]]"), r"object 'shed' polygon\[1\]\[0\]: must be at most 1e\+09 in magnitude"),
    ("huge-r_max", _sub("r_max = 25.0", "r_max = 1e300"), r"\[sensor\] r_max: must be at most 1e\+09 in magnitude"),
    ("polygon-of-numbers", _shed("[80.0, 10.0, 100.0]"), r"object 'shed' polygon\[0\]: expected an array, got a number 80.0"),
    ("too-many-robots", _sub("robots = 3", "robots = 5000"), r"\[team\] robots: must be <= 1000, got 5000"),
    # sensor band and team
    ("r_min-equal-r_max", _sub("r_max = 25.0", "r_max = 5.0"), r"\[sensor\]: r_min = 5 must be less than r_max = 5"),
    ("r_min-above-r_max", _sub("r_min = 5.0", "r_min = 30.0"), r"\[sensor\]: r_min = 30 must be less than r_max = 25"),
    ("zero-robots", _sub("robots = 3", "robots = 0"), r"\[team\] robots: must be >= 1, got 0"),
    ("negative-robots", _sub("robots = 3", "robots = -2"), r"\[team\] robots: must be >= 1, got -2"),
    # objects
    ("no-objects", BASE.split("[[objects]]")[0], r"no objects"),
    ("empty-objects", "objects = []\n" + BASE.split("[[objects]]")[0], r"no objects"),
    ("duplicate-id", _sub('id = "shed"', 'id = "tank-1"'), r"duplicate object id 'tank-1' \(objects #1 and #2\)"),
    ("empty-id", _sub('id = "silo"', 'id = ""'), r"object #3: id must not be empty"),
    ("no-shape", _sub(SILO, 'id = "silo"'), r"object 'silo': no shape; give exactly one of circle, polygon, ellipse"),
    (
        "two-shapes",
        _sub(SILO, SILO + "\ncircle = { center = [30.0, 90.0], radius = 3.0 }"),
        r"object 'silo': has 2 shapes \(circle, ellipse\); give exactly one",
    ),
    ("polygon-two-vertices", _shed("[[80.0, 10.0], [100.0, 10.0]]"), r"object 'shed': polygon needs at least 3 distinct vertices, got 2"),
    (
        "polygon-repeated-vertices",
        _shed("[[80.0, 10.0], [100.0, 10.0], [80.0, 10.0], [100.0, 10.0]]"),
        r"object 'shed': polygon needs at least 3 distinct vertices, got 2",
    ),
    ("polygon-empty", _shed("[]"), r"object 'shed': polygon needs at least 3 distinct vertices, got 0"),
    ("polygon-collinear", _shed("[[80.0, 10.0], [90.0, 10.0], [100.0, 10.0]]"), r"object 'shed': polygon has zero area"),
    (
        "polygon-self-intersecting",
        _shed("[[80.0, 10.0], [100.0, 10.0], [80.0, 25.0], [100.0, 25.0]]"),
        r"object 'shed': polygon is self-intersecting: edge from vertex 1 \(100, 10\) crosses edge from vertex 3 \(100, 25\)",
    ),
    (
        "polygon-pentagram",
        _shed("[[90.0, 25.0], [84.0, 7.0], [100.0, 18.0], [80.0, 18.0], [96.0, 7.0]]"),
        r"object 'shed': polygon is self-intersecting: edge from vertex 0 \(90, 25\)",
    ),
    (
        "polygon-non-convex",
        _shed("[[80.0, 10.0], [100.0, 10.0], [100.0, 25.0], [90.0, 15.0], [80.0, 25.0]]"),
        r"object 'shed': polygon is not convex at vertex 3 \(90, 15\)",
    ),
    (
        "polygon-non-convex-clockwise",
        _shed("[[80.0, 25.0], [90.0, 15.0], [100.0, 25.0], [100.0, 10.0], [80.0, 10.0]]"),
        r"object 'shed': polygon is not convex at vertex 1 \(90, 15\)",
    ),
    (
        "polygon-spike",
        _shed("[[80.0, 10.0], [100.0, 10.0], [100.0, 25.0], [100.0, 15.0], [80.0, 25.0]]"),
        r"object 'shed': polygon is self-intersecting: edge from vertex 1 \(100, 10\)",
    ),
    # spacing
    ("overlap", _shed("[[55.0, 35.0], [70.0, 35.0], [70.0, 50.0], [55.0, 50.0]]"), r"objects 'tank-1' and 'shed' overlap"),
    (
        "too-close",
        _shed("[[65.2, 30.0], [75.0, 30.0], [75.0, 50.0], [65.2, 50.0]]"),
        r"object 'tank-1' is 7.20 from 'shed'; objects must be at least 2\*r_min = 10.00 apart",
    ),
    (
        "too-close-polygons",
        _sub(
            'id = "silo"\nellipse = { center = [30.0, 90.0], axes = [12.0, 6.0], angle = 30.0 }',
            'id = "silo"\npolygon = [[80.0, 30.0], [100.0, 30.0], [90.0, 45.0]]',
        ),
        r"object 'shed' is 5.00 from 'silo'; objects must be at least 2\*r_min = 10.00 apart",
    ),
    # depot
    ("depot-inside", _sub("position = [0.0, 0.0]", "position = [50.0, 40.0]"), r"\[depot\] position \(50, 40\) is inside object 'tank-1'"),
    ("depot-on-boundary", _sub("position = [0.0, 0.0]", "position = [90.0, 10.0]"), r"\[depot\] position \(90, 10\) is inside object 'shed'"),
    (
        "depot-too-close",
        _sub("position = [0.0, 0.0]", "position = [50.0, 50.0]"),
        r"\[depot\] position \(50, 50\) is 2.00 from object 'tank-1'; the depot must be at least r_min = 5.00",
    ),
    # not TOML
    ("not-toml", _sub("robots = 3", "robots = = 3"), r"not valid TOML: .*\(line 8\)"),
    ("not-toml-unclosed", _sub("angle = 30.0 }", "angle = 30.0"), r"not valid TOML: .*\(line 18\)"),
    ("not-toml-duplicate-key", _sub("r_max = 25.0", "r_max = 25.0\nr_max = 26.0"), r"not valid TOML: .*\(line 5\)"),
    ("not-toml-end", "name = ", r"not valid TOML: .*\(line 1\)"),
]
