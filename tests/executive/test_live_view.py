"""``start``'s live view and the units of the JSON outputs (issue 13, pt 4): mission time and
ETA, a progress bar, a lost robot's row marked and frozen, "left" events, percent in human
output and a fraction in JSON, and a unit named for every field of ``status --json`` and
``log info --json`` in their JSON Schemas (``bcov-mission schema --status`` / ``--log-info``)."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys

import jsonschema
import msgspec
import pytest
from rich.console import Console
from typer.testing import CliRunner

from executive.bus import free_port
from executive.cli import app
from executive.live import LiveState, eta_seconds, event_line, status_table, summary_lines
from executive.messages import MissionEvent, MissionStatus, RobotStatus
from tests.executive.procs import MISSIONS, ROOT, kill_all

_NOT_A_QUANTITY = {"[text]", "[name]", "[enum]", "[id]", "[path]", "[hex]", "[bool]", "[list]"}


def _robot(name: str, state: str = "driving", *, alive: bool = True, remaining: float = 0.0, done: int = 0,
           edge: int = 3) -> RobotStatus:
    return RobotStatus(robot=name, state=state, alive=alive, plan_seq=1, edge=edge, remaining=remaining,
                       assigned=2, done=done, x=1.0, y=2.0)


def _status(robots: list[RobotStatus], inspected: int = 5, required: int = 20, phase: str = "running") -> MissionStatus:
    return MissionStatus(mission="demo", phase=phase, plan_seq=1, required=required, inspected=inspected,
                         coverage=inspected / required, robots=robots, dropped={}, uninspected_objects=[], ignored=[],
                         elapsed=12.5, graph_digest="ab")


def _text(renderable) -> str:
    console = Console(record=True, width=160, color_system=None)
    console.print(renderable)
    return console.export_text()


def test_eta_is_the_longest_remaining_tour_over_the_speed():
    st = _status([_robot("r1", remaining=40.0), _robot("r2", remaining=90.0), _robot("r3", "lost", alive=False, remaining=500.0),
                  _robot("r4", "home", remaining=0.0)])
    assert eta_seconds(st, 2.0 * 10) == pytest.approx(90.0 / 20.0)  # team speed 2 at time scale 10; r3 is lost
    assert eta_seconds(_status(st.robots, phase="paused"), 20.0) is None
    assert eta_seconds(_status([_robot("r1", "home")]), 20.0) is None
    text = _text(status_table(st, speed=20.0))
    assert "ETA 4.5 s" in text and "mission time 12.5 s" in text and "coverage 25.0%" in text


def test_lost_row_is_marked_and_frozen_and_left_events_show():
    view = LiveState(speed=1.0)
    view.update(_status([_robot("r1", remaining=30.0, done=4, edge=7), _robot("r2", remaining=10.0)]))
    # the supervisor's next status: r1 lost, its row reset (no edges assigned, still reporting)
    view.update(_status([_robot("r1", "lost", alive=False, remaining=0.0, done=4, edge=-1), _robot("r2", remaining=8.0)]))
    view.update(_status([_robot("r1", "lost", alive=False, remaining=0.0, done=4, edge=-1), _robot("r2", remaining=6.0)], inspected=10))
    view.events.append(event_line(MissionEvent(kind="left", robot="r2", detail="home with nothing left", stamp=105.0), 100.0))
    text = _text(view.renderable())
    r1 = next(line for line in text.splitlines() if " r1 " in line)
    assert "LOST (frozen)" in r1 and "30.0" in r1 and " 7 " in r1  # its values when it was last with the team
    r2 = next(line for line in text.splitlines() if " r2 " in line and "left" not in line)
    assert "6.0" in r2  # the live rows move on
    assert re.search(r"inspected .*50\.0%\s+\(10/20 required edges\)", text)  # the progress bar, in percent
    assert "left r2: home with nothing left" in text
    # a robot that comes back (robot add reuses no name, but a resumed supervisor may) is live again
    view.update(_status([_robot("r1", remaining=3.0), _robot("r2", remaining=5.0)]))
    assert "frozen" not in _text(view.renderable())


def test_human_output_is_percent_and_json_is_a_fraction():
    st = _status([_robot("r1")], inspected=7, required=8)
    assert "87.5%" in summary_lines(st)[0] and "0.875" not in summary_lines(st)[0]
    assert json.loads(msgspec.json.encode(st))["coverage"] == pytest.approx(0.875)


def _fields(schema: dict):
    for struct_name, struct in schema["$defs"].items():
        for name, prop in struct.get("properties", {}).items():
            yield f"{struct_name}.{name}", prop


def _numeric(prop: dict) -> bool:
    kinds = [prop.get("type")] + [p.get("type") for p in prop.get("anyOf", [])]
    return bool({"number", "integer"} & set(kinds))


@pytest.mark.parametrize("flag, root", [("--status", "MissionStatus"), ("--log-info", "LogInfo")])
def test_every_json_output_field_names_its_unit(flag, root):
    result = CliRunner().invoke(app, ["schema", flag])
    assert result.exit_code == 0, result.output
    schema = json.loads(result.output)
    assert schema["$ref"] == f"#/$defs/{root}"
    fields = dict(_fields(schema))
    assert len(fields) >= 14
    for name, prop in fields.items():
        unit = re.search(r"\[[^\]]+\]$", prop.get("description", ""))
        assert unit, f"{name} names no unit: {prop}"
        if _numeric(prop):
            assert unit.group(0) not in _NOT_A_QUANTITY, name
    coverage = [p["description"] for n, p in fields.items() if "coverage" in n]
    assert coverage and all(d.endswith("[fraction in 0..1]") for d in coverage)


def test_status_json_validates_against_its_schema():
    schema = json.loads(CliRunner().invoke(app, ["schema", "--status"]).output)
    jsonschema.validate(json.loads(msgspec.json.encode(_status([_robot("r1"), _robot("r2", "lost", alive=False)]))), schema)
    bad = json.loads(msgspec.json.encode(_status([_robot("r1")])))
    bad["coverage"] = "25%"
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, schema)


def test_schema_flags_exclude_each_other():
    result = CliRunner().invoke(app, ["schema", "--status", "--log-info"])
    assert result.exit_code == 2 and "exclude each other" in result.output


def test_start_live_view_shows_the_set_up_before_the_first_status(tmp_path):
    """The live view (forced on, stdout not a TTY): the set-up steps come first, then the
    view; the agents' late "left" events are shown after it."""
    code = ("import sys; from executive.start import StartConfig, run_start; "
            f"sys.exit(run_start(StartConfig(mission={str(MISSIONS / 'lone.toml')!r}, time_scale=50, "
            f"listen='tcp/127.0.0.1:{free_port()}', live=True)))")
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT,
                         env={**os.environ, "XDG_RUNTIME_DIR": str(tmp_path), "COLUMNS": "160"}, start_new_session=True)
    try:
        out, _ = p.communicate(timeout=120)
    finally:
        kill_all([p])
    assert p.returncode == 0, out
    steps = ["setting up lone: supervisor (pid", "router up on tcp/127.0.0.1:", "2 agents spawned; waiting", "lone: finished"]
    at = [out.find(s) for s in steps]
    assert -1 not in at and at == sorted(at), out  # each set-up step printed, in order, before the view
    assert re.search(r"inspected .*100\.0%", out) and "mission time" in out
    assert re.search(r"left r\d: mission finished", out[at[-1]:]), out
