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
