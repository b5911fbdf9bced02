"""The inspection graph of Section III: vertices, required edges E_R (each
with its waypoint polyline) and connectivity edges E_C.

Waypoints are data on the edge and add no vertices: that is the paper's order
of magnitude reduction in |V| over the subdivision graph of Easton & Burdick.
"""

from __future__ import annotations

from typing import Literal

import msgspec

__all__ = ["EdgeKind", "Vertex", "Edge", "InspectionGraph"]

EdgeKind = Literal["gvg", "direct", "tangent", "boundary", "connect"]


class Vertex(msgspec.Struct, frozen=True):
    id: int
    x: float
    y: float


class Edge(msgspec.Struct, frozen=True):
    """An undirected edge.  ``waypoints`` runs from vertex ``u`` to vertex ``v``;
    ``cost`` is the length of that polyline."""

    id: int
    u: int
    v: int
    required: bool
    kind: EdgeKind
    cost: float
    objects: tuple[str, ...]
    """Ids of the objects this edge inspects (empty for connectivity edges)."""
    waypoints: tuple[tuple[float, float], ...]


class InspectionGraph(msgspec.Struct, frozen=True):
    """Vertex ids are their indices in ``vertices``; edge ids their indices in ``edges``."""

    vertices: tuple[Vertex, ...]
    edges: tuple[Edge, ...]
    depot: int
    inspection_regions: int
    multiview_regions: int
