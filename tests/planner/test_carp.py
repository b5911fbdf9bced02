"""CARPLIB instance parsing (the benchmarks of Section IV's evaluation)."""

from __future__ import annotations

import re

import pytest

from planner.carp import load_carp, parse_carp
from planner.errors import InstanceError
from tests.common import SHARED, needs_shared

CARP = SHARED / "benchmarks" / "carp"

GOOD = """ NOMBRE : tiny
 COMENTARIO : made up
 VERTICES : 3
 ARISTAS_REQ : 2
 ARISTAS_NOREQ : 2
 VEHICULOS : 1
 CAPACIDAD : 5
 TIPO_COSTES_ARISTAS : EXPLICITOS
 COSTE_TOTAL_REQ : 5
 LISTA_ARISTAS_REQ :
 ( 1, 2)  coste 2 demanda 1
 ( 2, 3)  coste 3 demanda 1
 LISTA_ARISTAS_NOREQ :
 ( 1, 3)  coste 4
 ( 1, 3)  coste 1
 DEPOSITO :   2
"""


def test_good_instance_in_file_order():
    inst = parse_carp(GOOD, "tiny.dat")
    net = inst.network
    assert inst.name == "tiny" and inst.n_required == 2
    assert net.n_vertices == 3 and net.depot == 1
    assert [(e.u, e.v, e.cost, e.required) for e in net.edges] == [
        (0, 1, 2.0, True), (1, 2, 3.0, True), (0, 2, 4.0, False), (0, 2, 1.0, False)]


@needs_shared("benchmarks/carp")
def test_every_shipped_instance_parses():
    files = sorted(CARP.glob("*/*.dat"))
    assert len(files) > 50
    for f in files:
        inst = load_carp(f)
        net = inst.network
        assert net.depot == 0
        text = f.read_text("latin-1")
        m = re.search(r"^\s*ARISTAS_REQ\s*:\s*(\d+)", text, re.MULTILINE)
        assert m, f.name
        assert inst.n_required == int(m.group(1)) == sum(1 for e in net.edges if e.required)


@pytest.mark.parametrize(
    "mutate,match",
    [
        (lambda s: s.replace("( 2, 3)  coste 3 demanda 1", "( 2, 3)  cost 3"), r"bad\.dat:12: malformed edge line"),
        (lambda s: s.replace("ARISTAS_REQ : 2", "ARISTAS_REQ : 3"), "ARISTAS_REQ says 3 edges but the list has 2"),
        (lambda s: s.replace("( 1, 3)  coste 4", "( 1, 9)  coste 4"), r"bad\.dat:14: vertex 9 is not in 1\.\.3"),
        (lambda s: s.replace(" DEPOSITO :   2\n", ""), "missing header 'DEPOSITO"),
        (lambda s: s.replace("DEPOSITO :   2", "DEPOSITO :   7"), "depot 7 is not a vertex"),
        (lambda s: s.replace("coste 4", "coste -4"), "must be finite and >= 0"),
        (lambda s: s.replace("VERTICES : 3", "VERTICES : three"), "VERTICES"),
        (lambda s: s.replace("VERTICES : 3", "VERTICES : 1000000000"), r"VERTICES = 1000000000; need 1\.\.10000"),
        (lambda s: "garbage here\n" + s, r"bad\.dat:1: unexpected line"),
    ],
)
def test_malformed_instances_raise(mutate, match):
    with pytest.raises(InstanceError, match=match):
        parse_carp(mutate(GOOD), "bad.dat")


def test_unreadable_file(tmp_path):
    with pytest.raises(InstanceError, match="cannot read"):
        load_carp(tmp_path / "missing.dat")


def test_latin1_file(tmp_path):
    p = tmp_path / "acc.dat"
    p.write_bytes(GOOD.replace("made up", "diseño").encode("latin-1"))
    assert load_carp(p).comment == "diseño"
