"""Interval algebra on a closed boundary: arc-length intervals in ``[0, perimeter]``.

The coverage check of Section II (Williams & Burdick, ICRA 2006) keeps the
inspected part of each object's boundary as sorted, disjoint arc-length
intervals (a stretch across arc position 0 is two intervals); plan revision
(Section V) compares two such sets.  Pure functions on tuples and arrays.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

__all__ = ["merge", "merge_sorted", "covered_length", "complement", "interval_shortfall"]


_SMALL = 32
"""Up to this many intervals :func:`merge` runs in plain Python (numpy's per-call overhead
dominates there; the coverage matrix of the cover graph merges hundreds of small sets)."""


def merge(iv: np.ndarray, L: float, gap: float) -> list[tuple[float, float]]:
    """Union of intervals in [0, L], closing gaps <= gap (cyclically); sorted, disjoint."""
    if not len(iv):
        return []
    if len(iv) <= _SMALL:
        return _merge_small(np.asarray(iv, dtype=float).tolist(), L, gap)
    iv = np.clip(iv, 0.0, L)
    iv = iv[np.lexsort((iv[:, 1], iv[:, 0]))]
    reach = np.maximum.accumulate(iv[:, 1])
    new = np.concatenate([[True], iv[1:, 0] > reach[:-1] + gap])
    first = np.nonzero(new)[0]
    last = np.concatenate([first[1:] - 1, [len(iv) - 1]])
    merged = np.column_stack([iv[first, 0], reach[last]]).tolist()
    return _close_cyclic(merged, L, gap)


def _merge_small(iv: list[list[float]], L: float, gap: float) -> list[tuple[float, float]]:
    """:func:`merge` of a few intervals in plain Python (same comparisons, same result)."""
    return merge_sorted(sorted((min(max(a, 0.0), L), min(max(b, 0.0), L)) for a, b in iv), L, gap)


def merge_sorted(pts: Sequence[Sequence[float]], L: float, gap: float) -> list[tuple[float, float]]:
    """:func:`merge` of intervals already clipped to [0, L] and sorted by (start, end), not empty:
    a caller that clips and sorts many sets in one numpy pass merges each with this."""
    merged = []
    lo, reach = pts[0]
    for a, b in pts[1:]:
        if a > reach + gap:
            merged.append([lo, reach])
            lo, reach = a, b
        elif b > reach:
            reach = b
    merged.append([lo, reach])
    return _close_cyclic(merged, L, gap)


def _close_cyclic(merged: list[list[float]], L: float, gap: float) -> list[tuple[float, float]]:
    """Sorted disjoint ``merged`` intervals of a closed boundary with the gap across arc position 0
    closed when it is <= ``gap`` (the last and the first interval join)."""
    if merged[0][0] + (L - merged[-1][1]) <= gap:
        if len(merged) == 1:
            return [(0.0, L)]
        merged[0][0] = 0.0
        merged[-1][1] = L
    return [(a, b) for a, b in merged]


def covered_length(intervals: list[tuple[float, float]], L: float) -> float:
    """Total length of merged intervals (L exactly when they are the whole boundary)."""
    if len(intervals) == 1 and intervals[0] == (0.0, L):
        return L
    return min(L, float(sum(b - a for a, b in intervals)))


def complement(intervals: list[tuple[float, float]], L: float) -> list[tuple[float, float]]:
    """The gaps of sorted intervals in [0, L]."""
    out = []
    prev = 0.0
    for a, b in intervals:
        if a > prev:
            out.append((prev, a))
        prev = max(prev, b)
    if prev < L:
        out.append((prev, L))
    return out


def interval_shortfall(
    mine: Sequence[tuple[float, float]], have: Sequence[tuple[float, float]], perimeter: float, gap: float
) -> tuple[float, float]:
    """Arc intervals of one boundary: the length of ``mine``, and the part of it
    outside ``have`` (only pieces longer than ``gap`` count).

    Intervals are arc-length ``(start, end)`` pairs in ``[0, perimeter]``, as
    :func:`inspected_intervals` returns them.
    """
    need = float(sum(b - a for a, b in mine))
    missing = 0.0
    if need > 0.0:
        holes = complement(sorted(have), perimeter)
        for a, b in mine:
            for c, d in holes:
                lo, hi = max(a, c), min(b, d)
                if hi - lo > gap:
                    missing += hi - lo
    return need, missing
