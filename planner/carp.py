"""Arc-routing benchmark instances in the CARPLIB format (gdb, val, egl), used
to measure the kRPP heuristic of Section IV against published min-max results.

Header lines are ``KEY : value``; ``LISTA_ARISTAS_REQ :`` is followed by lines
``( u, v) coste C demanda D``, ``LISTA_ARISTAS_NOREQ :`` by ``( u, v) coste C``;
``DEPOSITO : n`` names the depot.  Vertices are numbered from 1; the files are
Latin-1.  Capacities and demands belong to the capacitated problem and are
ignored.  Edge ``i`` of the network is the ``i``-th edge line of the file
(required list first), and vertex ``j`` is the file's vertex ``j + 1``.
"""

from __future__ import annotations

import re
from pathlib import Path

import msgspec

from planner.errors import InstanceError
from planner.network import NetEdge, Network

__all__ = ["CarpInstance", "parse_carp", "load_carp"]

_MAX_VERTICES = 10_000
"""Largest instance read (CARPLIB instances have at most a few hundred vertices)."""


class CarpInstance(msgspec.Struct, frozen=True):
    """A parsed instance; ``network.edges[i]`` is the file's i-th edge."""

    name: str
    network: Network
    n_required: int
    comment: str = ""


_EDGE = re.compile(r"^\(\s*(-?\d+)\s*,\s*(-?\d+)\s*\)\s*coste\s+(\S+)(?:\s+demanda\s+(\S+))?\s*$", re.IGNORECASE)
_HEADER = re.compile(r"^([A-Z_]+)\s*:\s*(.*)$")
_INT_KEYS = ("VERTICES", "ARISTAS_REQ", "ARISTAS_NOREQ")


def parse_carp(text: str, source: str = "<string>") -> CarpInstance:
    """Parse CARPLIB text; ``source`` names the file in error messages.

    Raises
    ------
    InstanceError
        On a malformed line, a missing key, a count that disagrees with the
        edge lists, a vertex out of range or a negative cost.
    """
    header: dict[str, str] = {}
    section = None
    raw: dict[str, list[tuple[int, int, int, float]]] = {"REQ": [], "NOREQ": []}
    depot_line = 0
    for lineno, line in enumerate(text.splitlines(), start=1):
        s = line.strip()
        if not s:
            continue
        if s.upper() == "END":
            break
        m = _HEADER.match(s)
        if m and not s.startswith("("):
            key, value = m.group(1).upper(), m.group(2).strip()
            if key == "LISTA_ARISTAS_REQ":
                section = "REQ"
            elif key == "LISTA_ARISTAS_NOREQ":
                section = "NOREQ"
            else:
                section = None
                header[key] = value
                if key == "DEPOSITO":
                    depot_line = lineno
            continue
        if section is None:
            raise InstanceError(f"{source}:{lineno}: unexpected line {s[:60]!r} (expected 'KEY : value')")
        e = _EDGE.match(s)
        if not e:
            want = "( u, v) coste C demanda D" if section == "REQ" else "( u, v) coste C"
            raise InstanceError(f"{source}:{lineno}: malformed edge line {s[:60]!r} (expected '{want}')")
        try:
            cost = float(e.group(3))
        except ValueError:
            raise InstanceError(f"{source}:{lineno}: edge cost {e.group(3)!r} is not a number") from None
        if not (cost >= 0 and cost != float("inf")):
            raise InstanceError(f"{source}:{lineno}: edge cost {e.group(3)} must be finite and >= 0")
        raw[section].append((lineno, int(e.group(1)), int(e.group(2)), cost))
    for key in ("VERTICES", "DEPOSITO"):
        if key not in header:
            raise InstanceError(f"{source}: missing header '{key} : ...'")
    counts: dict[str, int] = {}
    for key in _INT_KEYS + ("DEPOSITO",):
        if key in header:
            try:
                counts[key] = int(header[key].split()[0])
            except (ValueError, IndexError):
                raise InstanceError(f"{source}: header {key} = {header[key]!r} is not an integer") from None
    n = counts["VERTICES"]
    if not 1 <= n <= _MAX_VERTICES:
        raise InstanceError(f"{source}: VERTICES = {n}; need 1..{_MAX_VERTICES}")
    for key, sec in (("ARISTAS_REQ", "REQ"), ("ARISTAS_NOREQ", "NOREQ")):
        if key in counts and counts[key] != len(raw[sec]):
            raise InstanceError(f"{source}: {key} says {counts[key]} edges but the list has {len(raw[sec])}")
    depot = counts["DEPOSITO"]
    if not 1 <= depot <= n:
        raise InstanceError(f"{source}:{depot_line}: depot {depot} is not a vertex 1..{n}")
    edges = []
    for sec, required in (("REQ", True), ("NOREQ", False)):
        for lineno, u, v, cost in raw[sec]:
            for x in (u, v):
                if not 1 <= x <= n:
                    raise InstanceError(f"{source}:{lineno}: vertex {x} is not in 1..{n}")
            edges.append(NetEdge(len(edges), u - 1, v - 1, cost, required))
    if not edges:
        raise InstanceError(f"{source}: no edges")
    net = Network(n, tuple(edges), depot - 1)
    return CarpInstance(header.get("NOMBRE", Path(source).stem), net, len(raw["REQ"]), header.get("COMENTARIO", ""))


def load_carp(path: str | Path) -> CarpInstance:
    """Read and parse a CARPLIB file (Latin-1).

    Raises
    ------
    InstanceError
        If the file cannot be read or is malformed.
    """
    p = Path(path)
    try:
        text = p.read_bytes().decode("latin-1")
    except OSError as exc:
        raise InstanceError(f"{p}: cannot read instance file: {exc.strerror or exc}") from None
    return parse_carp(text, str(p))
