"""Long work on large sites through the CLI (issue 10): phase progress on stderr,
shown on a terminal, off under --quiet and when stderr is not a terminal; a
site whose shortest-path table would not fit is refused in one line, exit 2."""

from __future__ import annotations

import io

from typer.testing import CliRunner

from executive.cli import app
from executive.cli_graph import timed_graph
from executive.progress import Progress
from planner.graph import GRAPH_STEPS
from planner.mission import load
from tests.common import ROOT

SPARSE = ROOT / "missions" / "sparse.toml"


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_every_graph_step_is_reported_in_order_on_a_terminal():
    out = _Tty()
    with Progress(stream=out) as p:
        assert p.enabled
        _, timings = timed_graph(load(SPARSE), p)
    text = out.getvalue()
    assert list(timings) == list(GRAPH_STEPS)
    at = [text.index(f"graph: {s} ") for s in GRAPH_STEPS]
    assert at == sorted(at), text


def test_quiet_or_not_a_terminal_prints_nothing():
    for stream, quiet in ((_Tty(), True), (io.StringIO(), False)):
        with Progress(quiet, stream=stream) as p:
            assert not p.enabled
            timed_graph(load(SPARSE), p)
        assert stream.getvalue() == ""


def test_cli_stderr_is_clean_when_not_a_terminal():
    runner = CliRunner()
    for args in (["graph", str(SPARSE)], ["plan", str(SPARSE), "-k", "2"], ["plan", str(SPARSE), "-q"]):
        result = runner.invoke(app, args, catch_exceptions=False)
        assert result.exit_code == 0, result.output
        assert result.stderr == "", result.stderr


def test_a_site_whose_table_does_not_fit_is_one_line_and_exit_2(monkeypatch):
    import planner.network

    monkeypatch.setattr(planner.network, "MAX_TABLE_BYTES", 1000)
    result = CliRunner().invoke(app, ["plan", str(SPARSE)], catch_exceptions=False)
    assert result.exit_code == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "all-pairs shortest-path table needs" in lines[0], result.stderr


def test_start_shows_the_supervisors_phase_lines_as_they_are_written(tmp_path):
    """``start`` follows the supervisor's log (``PhaseTail``): whole phase lines only, each once, in order."""
    from executive.progress import PhaseTail, phase_line

    log = tmp_path / "supervisor.log"
    out = _Tty()
    with Progress(stream=out) as p:
        tail = PhaseTail(str(log), p)
        assert tail.poll() == 0  # no file yet
        with open(log, "w") as f:
            f.write("router up\n" + phase_line("graph: shapes", 0.25) + "\n" + phase_line("graph: gvg", 1.5)[:-2])
        assert tail.poll() == 1
        with open(log, "a") as f:
            f.write(" s\n" + phase_line("shortest paths (9 vertices, 20 edges)", 3.0) + "\n")
        assert tail.poll() == 2 and tail.poll() == 0
    text = out.getvalue()
    at = [text.index(s) for s in ("graph: shapes ", "graph: gvg ", "shortest paths (9 vertices, 20 edges) ")]
    assert at == sorted(at) and "router up" not in text, text
    assert all(s in text for s in ("0.25 s", "1.50 s", "3.00 s")) and text.count("graph: gvg") == 1, text


def test_the_supervisor_tells_each_set_up_phase_on_stderr(capfd):
    from executive.progress import PHASE_PREFIX
    from executive.supervisor import Supervisor, SupervisorConfig
    from planner.cover_variants import COVER_VARIANTS

    def phases(**kw):
        Supervisor(SupervisorConfig(mission=str(SPARSE), **kw)).load()
        lines = [x[len(PHASE_PREFIX):] for x in capfd.readouterr().err.splitlines() if x.startswith(PHASE_PREFIX)]
        assert all(x.endswith(" s") for x in lines)
        return [x.rsplit(" ", 2)[0] for x in lines]

    one = phases(cover="standard")
    assert one[:-1] == [f"graph: {s}" for s in GRAPH_STEPS] and one[-1].startswith("shortest paths (")
    # by default a small site's graph and plan on each cover (planner.cover_choice), each phase told;
    # the steps the covers share (planner.graph.MissionGraphs) run once, in the first cover's graph
    seen = phases()
    at = 0
    for i, cover in enumerate(COVER_VARIANTS):
        steps = GRAPH_STEPS if i == 0 else GRAPH_STEPS[GRAPH_STEPS.index("boundary"):]
        assert seen[at:at + len(steps)] == [f"graph ({cover} cover): {s}" for s in steps]
        at += len(steps)
        assert seen[at].startswith("shortest paths (") and seen[at + 1].startswith(f"plan on the {cover} cover: max tour ")
        at += 2
    assert at == len(seen)
