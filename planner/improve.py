"""Balance phase of the kRPP heuristic (beyond Section IV-A of the paper).

(Work in progress: currently returns its input unchanged.)
"""

from __future__ import annotations

__all__ = ["polish_tour", "improve_plan", "improve"]


def polish_tour(net, sp, tour, group, start, end):
    return tour


def improve_plan(net, sp, groups, tours, depot, **kwargs):
    return groups, tours


def improve(net, sp, groups, starts, end, **kwargs):
    return [list(g) for g in groups]
