"""A valid lower bound on the longest tour of the min-max kRPP (Section IV).

Three bounds, the largest is returned:

* **Round trip.** The robot serving required edge e = (u, v) drives at least
  d(s, u) + c(e) + d(v, t) (the cheaper orientation), so the maximum tour is at
  least the largest such trip.
* **Total over k.** The k walks together form one connected walk through the
  depot that covers every required edge, so their total length is at least the
  required length plus the cheapest deadheading such a walk needs.  That
  deadheading contains a T-join of the odd vertices (at least the minimum
  matching of the odd vertices on shortest-path distances) and connects the
  components of the required edges and the depot.  For closed walks every cut
  between components is crossed at least twice, so that deadheading is a
  solution of the Held-Karp cut relaxation on the contracted components and
  costs at least its MST (the parsimonious property, Goemans & Bertsimas
  1993); for open walks (start != end, in revision) half the MST.  For the all-required case (k-CPP) this is
  the Chinese-postman length, so the bound is CPP / k.
* **Pairs (pigeonhole).** Of any k + 1 required edges two are served by one
  robot, whose walk then drives both: at least the cheapest start -> one edge
  -> the other -> end trip of that pair.  So the maximum tour is at least the
  smallest such pair trip within the set; the set is chosen greedily among the
  edges of longest round trip (the classic pigeonhole bound of min-max vehicle
  routing; beyond the paper).  Where it reaches the plan's longest tour the
  balance phase stops there (``planner.balance``'s target): on the CARP
  benchmark it proves 7 plans optimal the other two bounds do not (gdb3 k=5, gdb7
  k=7, gdb10 k=10, gdb14 k=7, 8, gdb16 k=9, 10), and lone k=2, 3.

With integral costs the maximum is integral and the bound is rounded up.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from planner.connect import component_distances, components
from planner.network import Network, ShortestPaths
from planner.postman import EXACT_BOUND_LIMIT, matching_lower_bound, min_weight_perfect_matching, odd_vertices

__all__ = ["lower_bound", "pair_bound", "round_trip_bound", "total_bound"]

PAIR_CANDIDATES = 64
"""The pair bound looks at the required edges of longest round trip only: this many, or
2 (k + 1) when more (any set of k + 1 edges gives a valid bound; the far edges give the best)."""

PAIR_STARTS = 20
"""Greedy sets tried by the pair bound, each seeded with one of the farthest edges."""


def _trips(net: Network, sp: ShortestPaths, required: Sequence[int], start: int, end: int):
    """(u, v, cost, trip) of the reachable required edges: trip is the cheaper start -> edge -> end
    drive over the edge (either orientation)."""
    u, v, c = net._arrays
    idx = np.asarray(required, dtype=np.int64)
    eu, ev, ec = u[idx], v[idx], c[idx]
    d = sp.dist
    trip = np.minimum(d[start, eu] + d[ev, end], d[start, ev] + d[eu, end]) + ec
    ok = np.isfinite(trip)
    return eu[ok], ev[ok], ec[ok], trip[ok]


def round_trip_bound(net: Network, sp: ShortestPaths, required: Sequence[int], start: int, end: int) -> float:
    """Largest start -> edge -> end trip over the (reachable) required edges."""
    if not required:
        return 0.0
    trip = _trips(net, sp, required, start, end)[3]
    return float(trip.max()) if len(trip) else 0.0


def pair_bound(net: Network, sp: ShortestPaths, required: Sequence[int], start: int, end: int, k: int) -> float:
    """Pigeonhole bound (module docstring): of k + 1 required edges two share a robot, so the
    maximum is at least the smallest start -> e -> f -> end trip over the pairs of the set."""
    d = sp.dist
    eu, ev, ec, rt = _trips(net, sp, required, start, end)
    if k < 1 or len(rt) < k + 1:
        return 0.0
    far = np.argsort(-rt, kind="stable")[: max(PAIR_CANDIDATES, 2 * (k + 1))]
    eu, ev, ec = eu[far], ev[far], ec[far]
    # w[e, f]: start -> e -> f -> end, both edges in their better orientation
    w = np.full((len(far), len(far)), np.inf)
    for a1, b1 in ((eu, ev), (ev, eu)):
        for a2, b2 in ((eu, ev), (ev, eu)):
            w = np.minimum(w, (d[start, a1] + ec)[:, None] + d[np.ix_(b1, a2)] + (ec + d[b2, end])[None, :])
    pair = np.minimum(w, w.T)
    best = 0.0
    for first in range(min(PAIR_STARTS, len(far))):
        # farthest-point greedy: each added edge's smallest pair trip with the set so far;
        # the set's bound is the smallest of those
        near = pair[first].copy()
        near[first] = -np.inf
        low = np.inf
        for _ in range(k):
            x = int(np.argmax(near))
            low = min(low, float(near[x]))
            if low <= best:
                break
            near = np.minimum(near, pair[x])
            near[x] = -np.inf
        best = max(best, low)
    return best


def _matching_lb(sp: ShortestPaths, odd: list[int]) -> float:
    if not odd:
        return 0.0
    if len(odd) <= EXACT_BOUND_LIMIT:
        return float(sum(sp.dist[a, b] for a, b in min_weight_perfect_matching(sp, odd)))
    return matching_lower_bound(sp, odd)  # half the optimal cycle cover


def _mst_weight(w: np.ndarray) -> float:
    c = len(w)
    if c <= 1:
        return 0.0
    in_tree = np.zeros(c, dtype=bool)
    in_tree[0] = True
    best = w[0].copy()
    total = 0.0
    for _ in range(c - 1):
        cand = np.where(in_tree, np.inf, best)
        j = int(np.argmin(cand))
        total += float(cand[j])
        in_tree[j] = True
        best = np.minimum(best, w[j])
    return total


def _deadhead_terms(net: Network, sp: ShortestPaths, required: Sequence[int], start: int, end: int, k: int):
    """What the total bound is made of: the required length (reachable edges), the odd
    vertices a walk through ``start`` and ``end`` must pair, and the components to connect."""
    req = [e for e in required if np.isfinite(sp.dist[start, net.edges[e].u])]
    if not req:
        return 0.0, [], []
    length = float(sum(net.edges[e].cost for e in req))
    odd = set(odd_vertices(net, req))
    if start != end and k % 2 == 1:
        odd ^= {start, end}
    return length, sorted(odd), components(net, req, extra=[start, end])


def total_bound(net: Network, sp: ShortestPaths, required: Sequence[int], start: int, end: int, k: int) -> float:
    """Lower bound on the total length of the k walks together."""
    length, odd, comps = _deadhead_terms(net, sp, required, start, end, k)
    if not comps:
        return 0.0
    dead_match = _matching_lb(sp, odd)
    if len(comps) > 1:
        mst = _mst_weight(component_distances(sp, comps))
        # closed walks cross every cut between components at least twice: Held-Karp >= MST.
        # Open walks may cross a start-end cut only once: half the MST (Steiner ratio).
        dead_conn = mst if start == end else mst / 2.0
    else:
        dead_conn = 0.0
    return length + max(dead_match, dead_conn)


def _total_bound_above(net: Network, sp: ShortestPaths, required: Sequence[int], start: int, end: int, k: int) -> float:
    """An upper bound on ``total_bound`` without a pass over the whole table: its deadheading terms, the
    odd vertices' matching and the components' MST, are each at most the cost of one
    solution (the odd vertices paired in index order; the MST of one vertex per component,
    whose distances are at least the components').  Where it cannot beat the other two
    bounds, ``lower_bound`` skips the exact terms: on the 3,000-object field their
    component distances and cycle cover cost 21 s of the plan (the bound is the same)."""
    length, odd, comps = _deadhead_terms(net, sp, required, start, end, k)
    if not comps:
        return 0.0
    o = np.array(odd, dtype=np.int64)
    match = float(sp.dist[o[0::2], o[1::2]].sum()) if len(o) else 0.0
    conn = 0.0
    if len(comps) > 1:
        reps = np.array([c[0] for c in comps], dtype=np.int64)
        conn = _mst_weight(sp.dist[np.ix_(reps, reps)])
        conn = conn if start == end else conn / 2.0
    return length + max(match, conn)


def lower_bound(net: Network, sp: ShortestPaths, k: int, required: Sequence[int] | None = None, start: int | None = None, end: int | None = None) -> float:
    """A valid lower bound on the longest of ``k`` tours serving ``required``.

    Parameters
    ----------
    net, sp : Network, ShortestPaths
    k : int
        Number of robots (>= 1).
    required : sequence of int, optional
        Edges to serve (default: all required edges of ``net``).
    start, end : int, optional
        Every robot's start and end vertex (default: the depot).
    """
    req = list(net.required if required is None else required)
    s = net.depot if start is None else start
    t = s if end is None else end
    if not req:
        return 0.0 if s == t else float(sp.dist[s, t])
    lb = max(round_trip_bound(net, sp, req, s, t), pair_bound(net, sp, req, s, t, k))
    if _total_bound_above(net, sp, req, s, t, k) / k > lb:  # else the total bound cannot be the largest
        lb = max(lb, total_bound(net, sp, req, s, t, k) / k)
    if all(float(e.cost).is_integer() for e in net.edges):
        lb = float(math.ceil(lb - 1e-9))
    return lb
