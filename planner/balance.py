"""Balance phase of the min-max kRPP heuristic: beyond Section IV-A of the paper.

Farthest-point clustering (Section IV-A.1) balances the groups only by
geography, so the longest tour - the min-max objective - stays far from the
lower bound.  This module improves a plan by local search over the robots'
*service sequences* (:mod:`planner.polish`):

* the descent moves a required edge from the longest tour to the tour where it
  is cheapest to insert (zero when that tour already drives through it, so the
  edge is then "served" where a robot passes anyway), or swaps two edges, and
  keeps a change when the longest tour gets shorter (ties: fewer tours at the
  maximum, then a shorter total);
* a seeded ruin-and-recreate loop escapes local optima: it removes a cluster
  of related edges and reinserts them greedily, keeping the best plan seen;
* a second start splits one giant service sequence over all required edges
  into k consecutive pieces with the least longest piece (route first,
  cluster second, as Frederickson et al.), by bisection.

At site scale (more than FULL_NEAR required edges) every move is granular:
an edge is only offered the places next to its NEAR nearest required edges,
swaps only pair elements that are near the other tour, and ruin removes a
cluster grown along the same lists, so a move costs O(n_m * NEAR) and no
|E_R| x |E_R| matrix is ever built.

Everything is deterministic given ``seed``; a time budget needs a clock passed
in by the caller (the planner reads no clock itself).
"""

from __future__ import annotations

import random
from collections.abc import Callable, Sequence

import numpy as np

from planner.network import Network, ShortestPaths
from planner.polish import (EPS, InsertionTable, LocalDist, SeqContext, codes_of_tour, insertion_costs, nearest_edges, orient_seq, polish_seq,
                            removal_gains, seq_cost, seq_gaps)
from planner.refine import service_order
from planner.route import route
from planner.tour import Tour

__all__ = ["improve_plan", "improve", "improve_routed", "split_giant", "default_iterations", "default_patience"]


NEAR = 16
"""Each required edge's candidate places are next to its this many nearest required edges
(granular neighbourhoods: a move costs O(n_m * NEAR), not O(n_m * |E_R|))."""

FULL_NEAR = 200
"""Up to this many required edges every edge is near every other (the full neighbourhood)."""


class _Near:
    """The NEAR nearest required edges of each required edge (computed once per search)."""

    def __init__(self, ctx: SeqContext, edges: Sequence[int]):
        e = np.asarray(sorted(set(int(x) for x in edges)), dtype=np.int64)
        self.row = np.full(len(ctx.net.edges), -1, dtype=np.int64)
        self.row[e] = np.arange(len(e))
        self.full = len(e) <= FULL_NEAR  # small instances: every edge is near every other
        k = len(e) - 1 if self.full else NEAR
        self.lists = nearest_edges(ctx, e, k) if len(e) > 1 else np.zeros((len(e), 0), dtype=np.int64)

    def cluster(self, seed: int, r: int) -> list[int]:
        """``seed`` and about r-1 edges around it: its near list, nearest first, then breadth-first."""
        out, seen, frontier = [seed], {seed}, [seed]
        while frontier and len(out) < r:
            nxt = []
            for x in frontier:
                for y in self.lists[self.row[x]]:
                    y = int(y)
                    if y not in seen:
                        seen.add(y)
                        out.append(y)
                        nxt.append(y)
                        if len(out) == r:
                            return out
            frontier = nxt
        return out

    def of(self, edges: np.ndarray) -> np.ndarray:
        return self.lists[self.row[edges]]


MEMO_ENTRIES = 4096
"""Distinct service sequences the per-search memo keeps (it is emptied when full)."""

MEMO_TABLES = 64
"""Up to this many required edges the memo keeps whole insertion and swap tables (against every
required edge): numpy's per-call overhead dominates there, so a wider table costs nothing and is
reused; above it the tables are computed for the edges a move asks about only (measured on the
122-edge tank farm: the whole tables were ~1.5x slower)."""


class _Memo:
    """Per-search cache of what a move needs to know about one service sequence.

    Small instances (the full neighbourhood) evaluate every move against every
    tour, but a round changes only two or three of the k sequences: the costs
    of the unchanged ones (length, removal gains, insertion of *every* required
    edge at every gap, the swap table) are looked up instead of recomputed.
    Pure: a hit returns exactly what the computation would.
    """

    def __init__(self, ctx: SeqContext, edges: Sequence[int], terminals: Sequence[int]):
        self.ctx = ctx
        self.edges = np.asarray(sorted(set(int(x) for x in edges)), dtype=np.int64)
        self.row = np.full(len(ctx.net.edges), -1, dtype=np.int64)
        self.row[self.edges] = np.arange(len(self.edges))
        self.tables = len(self.edges) <= MEMO_TABLES
        self._seq: dict[tuple, dict] = {}
        self._polish: dict[tuple, list[int]] = {}
        # plain-Python distances among the required edges' ends and the robots' terminals
        self.local = LocalDist(ctx, self.edges.tolist(), terminals) if self.tables else None
        self.table = InsertionTable(ctx, self.edges) if self.tables else None  # every required edge at given gaps

    def _entry(self, seq: Sequence[int], s: int, t: int) -> dict:
        key = (tuple(seq), s, t)
        got = self._seq.get(key)
        if got is None:
            if len(self._seq) >= MEMO_ENTRIES:
                self._seq.clear()
            got = self._seq[key] = {}
        return got

    def cost(self, seq: Sequence[int], s: int, t: int) -> float:
        e = self._entry(seq, s, t)
        if "L" not in e:
            e["L"] = self.local.cost(seq, s, t) if self.local is not None else seq_cost(self.ctx, seq, s, t)
        return e["L"]

    def gains(self, seq: Sequence[int], s: int, t: int) -> np.ndarray:
        e = self._entry(seq, s, t)
        if "gains" not in e:
            e["gains"] = removal_gains(self.ctx, seq, s, t)
        return e["gains"]

    def insertion(self, seq: Sequence[int], s: int, t: int, edges: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Insertion cost and code of each of ``edges`` (rows) at every gap of seq (columns)."""
        if not self.tables:
            P, Q = seq_gaps(self.ctx, seq, s, t)
            return insertion_costs(self.ctx, P, Q, edges)
        e = self._entry(seq, s, t)
        if "ins" not in e:
            P, Q = seq_gaps(self.ctx, seq, s, t)
            e["ins"] = self.table(P, Q)
        rows = self.row[edges]
        return e["ins"][0][rows], e["ins"][1][rows]

    def swap(self, seq: Sequence[int], s: int, t: int, incoming: np.ndarray) -> tuple[np.ndarray, Callable[[int, int], int]]:
        """:func:`_swap_side` of seq against ``incoming`` (columns)."""
        if not self.tables:
            return _swap_side(self.ctx, seq, s, t, self.cost(seq, s, t), incoming)
        e = self._entry(seq, s, t)
        if "swap" not in e:
            e["swap"] = _swap_side(self.ctx, seq, s, t, self.cost(seq, s, t), self.edges, self.table)
        cols = self.row[incoming]
        enc = e["swap"][1]
        return e["swap"][0][:, cols], lambda i, j: enc(i, int(cols[j]))

    def polish(self, seq: Sequence[int], s: int, t: int, orient: bool, near: "_Near | None") -> list[int]:
        key = (tuple(seq), s, t, orient, near is not None)
        got = self._polish.get(key)
        if got is None:
            if len(self._polish) >= MEMO_ENTRIES:
                self._polish.clear()
            got = self._polish[key] = polish_seq(self.ctx, seq, s, t, orient=orient,
                                                 near=None if near is None else near.of, local=self.local)
        return list(got)


class _State:
    """k service sequences, their lengths, and where each edge is (tour, position, neighbours' vertices)."""

    def __init__(self, ctx: SeqContext, seqs: list[list[int]], starts: list[int], end: int, memo: _Memo,
                 offsets: Sequence[float] | None = None):
        self.ctx = ctx
        self.memo = memo
        self.seqs = [list(x) for x in seqs]
        self.starts = list(starts)
        self.end = end
        # a robot's length = its sequence's + a fixed offset (the rest of the edge it is finishing)
        self.off = [0.0] * len(self.seqs) if offsets is None else [float(x) for x in offsets]
        self.L = [memo.cost(q, s, end) + o for q, s, o in zip(self.seqs, self.starts, self.off)]
        # indexed by the memo's row of an edge (the search's edges only: a copy costs O(|E_R|), not O(|E|))
        self.row = memo.row
        m = len(memo.edges)
        self.tour_of = np.full(m, -1, dtype=np.int64)
        self.pos_of = np.zeros(m, dtype=np.int64)
        self.code_of = np.zeros(m, dtype=np.int64)
        self.prev_b = np.zeros(m, dtype=np.int64)  # vertex the robot comes from before serving the edge
        self.next_a = np.zeros(m, dtype=np.int64)  # vertex it goes to next
        self.dirty = set(range(len(self.seqs)))

    def locate(self) -> None:
        """Bring the edge locations up to date (they are refreshed lazily, only when a move needs them)."""
        for i in sorted(self.dirty):
            self._index(i)
        self.dirty.clear()

    def _index(self, i: int) -> None:
        q = np.asarray(self.seqs[i], dtype=np.int64)
        if not len(q):
            return
        e = self.row[q >> 1]
        P, Q = seq_gaps(self.ctx, self.seqs[i], self.starts[i], self.end)
        self.tour_of[e] = i
        self.pos_of[e] = np.arange(len(q))
        self.code_of[e] = q
        self.prev_b[e] = P[:-1]
        self.next_a[e] = Q[1:]

    def set(self, i: int, seq: list[int], length: float | None = None) -> None:
        self.seqs[i] = seq
        self.L[i] = self.memo.cost(seq, self.starts[i], self.end) + self.off[i] if length is None else length
        self.dirty.add(i)

    def key(self) -> tuple[float, float]:
        return (max(self.L), sum(self.L))

    def copy(self) -> "_State":
        st = _State.__new__(_State)
        st.ctx, st.end, st.memo, st.row = self.ctx, self.end, self.memo, self.row
        st.seqs = [list(x) for x in self.seqs]
        st.starts = list(self.starts)
        st.L = list(self.L)
        st.off = self.off
        st.dirty = set(self.dirty)
        for name in ("tour_of", "pos_of", "code_of", "prev_b", "next_a"):
            setattr(st, name, getattr(self, name).copy())
        return st

    def repolish(self, i: int, orient: bool = False, near: "_Near | None" = None) -> None:
        self.set(i, self.memo.polish(self.seqs[i], self.starts[i], self.end, orient, near))


def _first_min(primary: np.ndarray, secondary: np.ndarray) -> int:
    """``int(np.lexsort((secondary.ravel(), primary.ravel()))[0])`` without the sort: the flat index
    of the least primary, ties to the least secondary, then to the lowest index (a move's choice)."""
    p, q = primary.ravel(), secondary.ravel()
    at = np.flatnonzero(p == p.min())
    if len(at) == 1:
        return int(at[0])
    if len(at):
        sub = q[at]
        k = np.flatnonzero(sub == sub.min())
        if len(k):
            return int(at[k[0]])
    return int(np.lexsort((q, p))[0])  # NaN somewhere: lexsort's order (NaN last)


def _better(a: tuple[float, float], b: tuple[float, float]) -> bool:
    return a[0] < b[0] - EPS or (a[0] <= b[0] + EPS and a[1] < b[1] - EPS)


def _relocate_dense(st: _State, m: int) -> bool:
    """Small instances: every gap of every other tour is a candidate (the full neighbourhood)."""
    seq = st.seqs[m]
    if not seq:
        return False
    memo = st.memo
    gains = memo.gains(seq, st.starts[m], st.end)
    edges = np.asarray(seq) >> 1
    Lm = st.L[m]
    others = [t for t in range(len(st.seqs)) if t != m]
    if not others:
        return False
    ins = [memo.insertion(st.seqs[t], st.starts[t], st.end, edges) for t in others]
    sizes = [c.shape[1] for c, _ in ins]
    cost = np.concatenate([c for c, _ in ins], axis=1)  # (n_m, all gaps of the other tours)
    code = np.concatenate([x for _, x in ins], axis=1)
    owner = np.repeat(others, sizes)
    first = {t: int(o) for t, o in zip(others, np.cumsum([0] + sizes)[:-1])}
    n_gaps = cost.shape[1]
    Lt = np.asarray(st.L)[owner]
    pair = np.maximum((Lm - gains)[:, None], Lt[None, :] + cost)
    delta = cost - gains[:, None]
    flat = _first_min(pair, delta)
    i, g = divmod(flat, n_gaps)
    if pair[i, g] >= Lm - EPS:
        return False
    t = int(owner[g])
    saved = (list(st.seqs[m]), list(st.seqs[t]), st.L[m], st.L[t])
    new_t = list(st.seqs[t])
    new_t.insert(g - first[t], int(code[i, g]))
    new_m = list(seq)
    del new_m[i]
    st.set(t, new_t)
    st.set(m, new_m)
    st.repolish(m)
    st.repolish(t)
    return _keep_or_revert(st, m, t, Lm, saved)


def _try_relocate(st: _State, m: int, near: _Near) -> bool:
    """Move one edge of the longest tour m next to one of its near edges in another tour (or into an idle tour)."""
    if near.full:
        return _relocate_dense(st, m)
    ctx = st.ctx
    seq = st.seqs[m]
    if not seq or len(st.seqs) < 2:
        return False
    st.locate()
    gains = removal_gains(ctx, seq, st.starts[m], st.end)
    edges = np.asarray(seq, dtype=np.int64) >> 1
    Lm = st.L[m]
    nb = st.row[near.of(edges)]  # (n_m, NEAR), as rows of the location arrays
    # candidate gaps: before and after each near edge, in its own tour
    tt = np.concatenate((st.tour_of[nb], st.tour_of[nb]), axis=1)
    gg = np.concatenate((st.pos_of[nb], st.pos_of[nb] + 1), axis=1)
    nc = st.code_of[nb]
    P = np.concatenate((st.prev_b[nb], ctx.B[nc]), axis=1)
    Q = np.concatenate((ctx.A[nc], st.next_a[nb]), axis=1)
    idle = [t for t in range(len(st.seqs)) if not st.seqs[t] and t != m]
    if idle:  # one idle robot is as good as any other (same start): offer the first
        t0 = idle[0]
        n_m = len(edges)
        tt = np.concatenate((tt, np.full((n_m, 1), t0)), axis=1)
        gg = np.concatenate((gg, np.zeros((n_m, 1), dtype=np.int64)), axis=1)
        P = np.concatenate((P, np.full((n_m, 1), st.starts[t0])), axis=1)
        Q = np.concatenate((Q, np.full((n_m, 1), st.end)), axis=1)
    f, b = 2 * edges[:, None], 2 * edges[:, None] + 1
    D, A, B, C = ctx.D, ctx.A, ctx.B, ctx.C
    base = D[P, Q]
    cf = D[P, A[f]] + C[f] + D[B[f], Q] - base
    cb = D[P, A[b]] + C[b] + D[B[b], Q] - base
    use_b = cb < cf
    cost = np.where(use_b, cb, cf)
    cost = np.where((tt == m) | (tt < 0), np.inf, cost)
    Lt = np.asarray(st.L)[np.where(tt < 0, 0, tt)]
    pair = np.maximum((Lm - gains)[:, None], Lt + cost)
    delta = cost - gains[:, None]
    flat = _first_min(pair, delta)
    i, c = divmod(flat, pair.shape[1])
    if not pair[i, c] < Lm - EPS:
        return False
    t = int(tt[i, c])
    code = int(b[i, 0] if use_b[i, c] else f[i, 0])
    saved = (list(st.seqs[m]), list(st.seqs[t]), st.L[m], st.L[t])
    new_t = list(st.seqs[t])
    new_t.insert(int(gg[i, c]), code)
    new_m = list(seq)
    del new_m[i]
    st.set(t, new_t)
    st.set(m, new_m)
    st.repolish(m, near=near)
    st.repolish(t, near=near)
    return _keep_or_revert(st, m, t, Lm, saved)


class _SwapSide:
    """Where the incoming edge goes in :func:`_swap_side`, worked out for the one swap chosen.

    ``enc(i, col)`` is code * (n + 1) + gap in the original sequence for element
    i leaving and ``incoming[col]`` entering; gap == n + 1 + i would be
    ambiguous, so the merged gap of i is encoded as gap i.  Ties go to the gaps
    before i (the last of them), then the gaps after i + 1 (the first), then the
    merged gap, as the minimum in :func:`_swap_side`'s table breaks them.
    """

    def __init__(self, n: int, cost: np.ndarray, mc: np.ndarray, code: np.ndarray):
        self.n, self.cost, self.mc, self.code = n, cost, mc, code

    def enc(self, i: int, col: int) -> int:
        n, ng = self.n, self.n + 1
        row = self.cost[col]
        gidx = np.arange(ng)
        pre_s, pre_a = np.inf, 0
        if i > 0:
            pre = np.minimum.accumulate(row[:i])
            pre_s, pre_a = pre[-1], int(np.max(np.where(row[:i] <= pre, gidx[:i], 0)))
        suf_s, suf_a = np.inf, 0
        if i + 2 <= n:
            rc = row[i + 2 :][::-1]
            suf = np.minimum.accumulate(rc)
            suf_s, suf_a = suf[-1], n - int(np.max(np.where(rc <= suf, gidx[: len(rc)], 0)))
        mc = self.mc[col, i]
        if pre_s <= suf_s and pre_s <= mc:
            gap = pre_a
        elif suf_s <= mc:
            gap = suf_a
        else:
            return int(self.code[col, ng + i]) * ng + i
        return int(self.code[col, gap]) * ng + gap


def _swap_side(ctx: SeqContext, seq: list[int], s: int, t: int, L: float, incoming: np.ndarray,
               table: InsertionTable | None = None) -> tuple[np.ndarray, Callable[[int, int], int]]:
    """New length of seq when element i leaves and edge j enters (best place): (len (n, ne), enc).

    ``enc(i, j)``: where edge j goes, :meth:`_SwapSide.enc` (asked for the chosen swap only).
    ``table``: the :class:`InsertionTable` of ``incoming``, if the caller has one.
    """
    n = len(seq)
    ne = len(incoming)
    side = _SwapSide(n, np.zeros((ne, n + 1)), np.zeros((ne, n)), np.zeros((ne, 2 * n + 1), dtype=np.int64))
    if n == 0:
        return np.zeros((0, ne)), side.enc
    gain = removal_gains(ctx, seq, s, t)
    P, Q = seq_gaps(ctx, seq, s, t)
    ng = n + 1
    # one call for every gap of seq and, after them, the merged gap of each element i
    # (from the end before i to the start after i)
    P2, Q2 = np.concatenate((P, P[:n])), np.concatenate((Q, Q[1:]))
    both, both_code = insertion_costs(ctx, P2, Q2, incoming) if table is None else table(P2, Q2)
    cost, mc = both[:, :ng], both[:, ng:]
    # min over gaps excluding i and i+1: prefix min over [0, i-1], suffix min over [i+2, n]
    pre = np.minimum.accumulate(cost, axis=1)
    suf = np.minimum.accumulate(cost[:, ::-1], axis=1)  # reversed: suf[:, r] is the min over gaps >= n - r
    best = mc.copy()
    np.minimum(best[:, 1:], pre[:, : n - 1], out=best[:, 1:])  # gaps < i
    np.minimum(best[:, : n - 1], suf[:, n - 2 :: -1] if n > 1 else suf[:, :0], out=best[:, : n - 1])  # gaps > i + 1
    new_len = (L - gain)[:, None] + best.T  # (n, ne)
    side.cost, side.mc, side.code = cost, mc, both_code
    return new_len, side.enc


def _apply_swap_side(seq: list[int], i: int, enc: int) -> list[int]:
    n = len(seq)
    code, gap = divmod(enc, n + 1)
    out = list(seq)
    if gap == i:  # merged gap (or the gap before i): insert where i was
        out[i] = code
        return out
    del out[i]
    out.insert(gap if gap < i else gap - 1, code)
    return out


SWAP_TOURS = 8
"""A swap from the longest tour is tried with the tours holding most of its edges' near edges."""


def _best_swap_near(st: _State, m: int, cands: list) -> tuple | None:
    """Best swap of m with one of the candidate tours: (max, total change, t, i, j, enc in m, enc in t)."""
    ctx, end, Lm = st.ctx, st.end, st.L[m]
    seq_m = st.seqs[m]
    edges_m = np.asarray(seq_m) >> 1
    # m's side for every candidate tour at once: m without element i, with the incoming edge
    new_m_all, enc_m_all = _swap_side(ctx, seq_m, st.starts[m], end, Lm, np.concatenate([c[1][c[3]] for c in cands]))
    best = None
    off = 0
    for t, edges_t, pos_m, pos_t in cands:
        cols = slice(off, off + len(pos_t))
        off += len(pos_t)
        new_t, enc_t = _swap_side(ctx, st.seqs[t], st.starts[t], end, st.L[t], edges_m[pos_m])  # (nt, |pos_m|)
        a_m = new_m_all[pos_m, cols]  # m without its element pos_m[a], with t's element pos_t[b]
        a_t = new_t[pos_t, :].T  # t without pos_t[b], with m's pos_m[a]
        pair = np.maximum(a_m, a_t)
        tot = a_m + a_t
        flat = _first_min(pair, tot)
        a, b = divmod(flat, len(pos_t))
        i, j = int(pos_m[a]), int(pos_t[b])
        cand = (float(pair[a, b]), float(tot[a, b] - Lm - st.L[t]), t, i, j, enc_m_all, (i, cols.start + b), enc_t, (j, a))
        if best is None or cand[:2] < best[:2]:
            best = cand
    return None if best is None else (*best[:5], best[5](*best[6]), best[7](*best[8]))


def _best_swap_full(st: _State, m: int, cands: list) -> tuple | None:
    """:func:`_best_swap_near` on every pair of elements (small instances: from the memo's swap tables)."""
    memo, end, Lm = st.memo, st.end, st.L[m]
    edges_m = np.asarray(st.seqs[m]) >> 1
    # m's side for every candidate tour at once: m without element i, with the incoming edge
    new_m_all, enc_m_all = memo.swap(st.seqs[m], st.starts[m], end, np.concatenate([c[1] for c in cands]))
    best = None
    off = 0
    for t, edges_t, _, _ in cands:
        cols = slice(off, off + len(edges_t))
        off += len(edges_t)
        a_m = new_m_all[:, cols]  # m without element i, with t's j
        new_t, enc_t = memo.swap(st.seqs[t], st.starts[t], end, edges_m)  # t without j, with m's i
        a_t = new_t.T
        pair = np.maximum(a_m, a_t)
        tot = a_m + a_t
        flat = _first_min(pair, tot)
        i, j = divmod(flat, len(edges_t))
        cand = (float(pair[i, j]), float(tot[i, j] - Lm - st.L[t]), t, i, j, enc_m_all, (i, cols.start + j), enc_t, (j, i))
        if best is None or cand[:2] < best[:2]:
            best = cand
    return None if best is None else (*best[:5], best[5](*best[6]), best[7](*best[8]))


def _try_swap(st: _State, m: int, near: _Near) -> bool:
    seq_m = st.seqs[m]
    if not seq_m:
        return False
    Lm = st.L[m]
    edges_m = np.asarray(seq_m) >> 1
    if len(st.seqs) <= 2 * SWAP_TOURS:  # few robots: try them all
        tours = [t for t in range(len(st.seqs)) if t != m]
    else:
        st.locate()
        owners = st.tour_of[st.row[near.of(edges_m)]].ravel()
        owners = owners[(owners != m) & (owners >= 0)]
        counts = np.bincount(owners, minlength=len(st.seqs))
        tours = [int(t) for t in np.argsort(-counts, kind="stable")[:SWAP_TOURS] if counts[t] > 0]
    if not near.full:
        st.locate()
        own_m = st.tour_of[st.row[near.of(edges_m)]]  # (n_m, NEAR): tours of each edge's near edges
    cands = []  # (t, edges_t, positions in m near t, positions in t near m)
    for t in tours:
        seq_t = st.seqs[t]
        if not seq_t:
            continue
        edges_t = np.asarray(seq_t) >> 1
        if near.full:  # every pair of elements
            pos_m, pos_t = np.arange(len(seq_m)), np.arange(len(seq_t))
        else:  # granular: only the elements near the other tour
            pos_m = np.flatnonzero((own_m == t).any(axis=1))
            pos_t = np.flatnonzero((st.tour_of[st.row[near.of(edges_t)]] == m).any(axis=1))
            if not len(pos_m) or not len(pos_t):
                continue
        cands.append((t, edges_t, pos_m, pos_t))
    if not cands:
        return False
    best = _best_swap_full(st, m, cands) if near.full else _best_swap_near(st, m, cands)
    if best is None or best[0] >= Lm - EPS:
        return False
    _, _, t, i, j, em, et = best
    saved = (st.seqs[m], st.seqs[t], st.L[m], st.L[t])
    st.set(m, _apply_swap_side(st.seqs[m], i, em))
    st.set(t, _apply_swap_side(st.seqs[t], j, et))
    st.repolish(m, near=near)
    st.repolish(t, near=near)
    return _keep_or_revert(st, m, t, Lm, saved)


def _keep_or_revert(st: _State, m: int, t: int, Lm: float, saved) -> bool:
    """Keep a move only if both changed tours are now shorter than the old maximum."""
    if max(st.L[m], st.L[t]) < Lm - EPS:
        return True
    st.set(m, saved[0], saved[2])
    st.set(t, saved[1], saved[3])
    return False


def _descent(st: _State, near: _Near, expired: Callable[[], bool], max_moves: int = 10_000) -> bool:
    """Relocations and swaps from the longest tour until none helps; True if it got there (a local optimum)."""
    for _ in range(max_moves):
        if expired():
            return False
        m = int(np.argmax(st.L))
        if _try_relocate(st, m, near):
            continue
        if _try_swap(st, m, near):
            continue
        return True
    return False


class _Descents:
    """Where the descent leads from each plan seen in a search (small instances only).

    A ruin-and-recreate round often rebuilds a plan it has built before (on
    ``sparse``, k = 5, a third of the rounds rebuild the very plan they started
    from), and the descent is a pure function of the sequences, so its end is
    looked up instead of searched again.
    """

    def __init__(self, enabled: bool):
        self.enabled = enabled
        self._to: dict[tuple, tuple] = {}

    def descend(self, st: _State, near: _Near, expired: Callable[[], bool]) -> None:
        if not self.enabled:
            _descent(st, near, expired)
            return
        key = tuple(map(tuple, st.seqs))
        hit = self._to.get(key)
        if hit is not None:
            for i, (q, length) in enumerate(zip(*hit)):
                if st.seqs[i] != list(q):
                    st.set(i, list(q), length)
            return
        if _descent(st, near, expired):
            if len(self._to) >= MEMO_ENTRIES:
                self._to.clear()
            end = tuple(map(tuple, st.seqs))
            self._to[key] = self._to[end] = (end, tuple(st.L))


def _place_arrays(st: _State, e: int, rng: random.Random, gaps: list) -> tuple[int, int, int]:
    """Where the recreate step inserts edge e: (tour, gap, code), the gap that least raises the
    longest tour, then the cheapest (ties broken by seeded noise, one draw per gap)."""
    cur_max = max(st.L)
    P = np.concatenate([g[0] for g in gaps])
    Q = np.concatenate([g[1] for g in gaps])
    cost, code = insertion_costs(st.ctx, P, Q, np.array([e]))  # one call over every tour's gaps
    cost, code = cost[0], code[0]
    sizes = [len(g[0]) for g in gaps]
    owner = np.repeat(np.arange(len(sizes)), sizes)
    start_of = np.concatenate(([0], np.cumsum(sizes)[:-1]))
    L = np.asarray(st.L)[owner]
    noise = np.array([rng.random() for _ in range(len(cost))]) * 1e-6
    key_max = np.maximum(cur_max, L + cost)
    g = _first_min(key_max, cost + noise)
    t = int(owner[g])
    return t, g - int(start_of[t]), int(code[g])


def _plain_gaps(st: _State, t: int) -> list[tuple[list[float], int, float]]:
    """Gaps of tour t for :func:`_place_plain`: (distances from the end before it, local start after it, their distance)."""
    local = st.memo.local
    D, Al, q = local.D, local.A, st.seqs[t]
    P = [local.loc[st.starts[t]]] + [Al[x ^ 1] for x in q]
    Q = [Al[x] for x in q] + [local.loc[st.end]]
    return [(D[p], nxt, D[p][nxt]) for p, nxt in zip(P, Q)]


def _placer(st: _State) -> tuple[Callable, Callable[[int], list]]:
    """The insertion chooser for ``st`` and the per-tour gaps it reads: plain Python on the memo's
    distance tables (small instances) or numpy over the network's (same choice either way)."""
    if st.memo.tables:
        return _place_plain, lambda i: _plain_gaps(st, i)
    ctx, end = st.ctx, st.end
    return _place_arrays, lambda i: seq_gaps(ctx, st.seqs[i], st.starts[i], end)


def _place_plain(st: _State, e: int, rng: random.Random, gaps: list) -> tuple[int, int, int]:
    """:func:`_place_arrays` in plain Python on the memo's distances (small instances; same choice).
    ``gaps[t]`` is :func:`_plain_gaps` of tour t."""
    local = st.memo.local
    D, Al, c = local.D, local.A, local.C[e]
    f, b = 2 * e, 2 * e + 1
    fa, ba = Al[f], Al[b]
    Dfb, Dbb = D[Al[b]], D[Al[f]]
    cur_max = max(st.L)
    rand = rng.random
    b0 = b1 = float("inf")  # the best key (max tour after, cost + noise), compared as a tuple
    out = None
    for t, tour_gaps in enumerate(gaps):
        Lt = st.L[t]
        for p, (Dp, nxt, base) in enumerate(tour_gaps):
            cf = Dp[fa] + c + Dfb[nxt] - base
            cb = Dp[ba] + c + Dbb[nxt] - base
            cost = cb if cb < cf else cf
            k0 = Lt + cost
            if k0 < cur_max:
                k0 = cur_max
            k1 = cost + rand() * 1e-6
            if out is None or k0 < b0 or (k0 == b0 and k1 < b1):
                b0, b1 = k0, k1
                out = (t, p, b if cb < cf else f)
    assert out is not None  # every tour has a gap
    return out


def _ruin_recreate(st: _State, rng: random.Random, near: _Near, eids: np.ndarray) -> None:
    ctx = st.ctx
    n_req = sum(len(q) for q in st.seqs)
    if n_req < 2:
        return
    r = rng.randint(2, max(2, min(n_req // 2, 4 + n_req // 8, 30)))
    m = int(np.argmax(st.L))
    if st.seqs[m] and rng.random() < 0.7:
        seed_edge = st.seqs[m][rng.randrange(len(st.seqs[m]))] >> 1
    else:
        seed_edge = int(eids[rng.randrange(len(eids))])
    removed = set(near.cluster(int(seed_edge), r))
    memo, end = st.memo, st.end
    if near.full:  # few edges: a scan is cheaper than refreshing the locations
        holders = {i for i, q in enumerate(st.seqs) if any((x >> 1) in removed for x in q)}
    else:
        st.locate()
        holders = {int(st.tour_of[st.row[e]]) for e in removed}
    changed = set()
    for i in sorted(holders):
        changed.add(i)
        st.seqs[i] = [x for x in st.seqs[i] if (x >> 1) not in removed]
        st.L[i] = memo.cost(st.seqs[i], st.starts[i], end) + st.off[i]
    todo = list(removed)
    rng.shuffle(todo)
    if rng.random() < 0.5:  # far edges first: they are the hardest to place
        todo.sort(key=lambda e: -float(min(ctx.D[st.starts[0], ctx.A[2 * e]], ctx.D[st.starts[0], ctx.B[2 * e]])))
    changed |= _insert(st, todo, rng)
    for i in sorted(changed):
        st.repolish(i, near=near)


def split_giant(ctx: SeqContext, giant: Sequence[int], k: int, s: int, t: int) -> list[list[int]]:
    """Cut a single service sequence into at most k consecutive pieces minimising the longest tour.

    The cost of a piece i..j grows with j (triangle inequality), so for a
    threshold L the greedy cut (each piece as long as it stays <= L) uses the
    fewest pieces; bisection on L finds the smallest feasible threshold.
    O(k log n) per test instead of the O(k n^2) dynamic program.
    """
    n = len(giant)
    if n == 0:
        return [[] for _ in range(k)]
    D, A, B, C = ctx.D, ctx.A, ctx.B, ctx.C
    g = np.asarray(giant, dtype=np.int64)
    a, b, c = A[g], B[g], C[g]
    dh = np.concatenate(([0.0], D[b[:-1], a[1:]]))
    W = np.cumsum(c + dh)  # W[j]: serving 0..j from the start of 0
    Wi = np.concatenate(([0.0], W[:-1]))
    head = D[s, a] - Wi - dh  # cost(i, j) = head[i] + tail[j]
    tail = np.maximum.accumulate(W + D[b, t])  # monotone (it is, up to rounding)

    def cuts(L: float) -> list[int] | None:
        out, i = [], 0
        while i < n:
            if len(out) == k:
                return None
            j = int(np.searchsorted(tail, L - head[i], side="right")) - 1
            j = max(j, i)  # a single edge always forms a piece
            out.append(j + 1)
            i = j + 1
        return out

    lo = float(np.max(head + tail))  # every piece holds at least one edge
    hi = float(head[0] + tail[-1])
    best = cuts(hi)
    for _ in range(60):
        if hi - lo <= EPS * max(1.0, hi):
            break
        mid = 0.5 * (lo + hi)
        got = cuts(mid)
        if got is None:
            lo = mid
        else:
            hi, best = mid, got
    assert best is not None
    pieces, i = [], 0
    for j in best:
        pieces.append(list(giant[i:j]))
        i = j
    return pieces + [[] for _ in range(k - len(pieces))]


ROUND_WORK = 48_000
"""Required edges x rounds the default search may spend (see :func:`default_iterations`)."""

PATIENCE_WORK = 12_000
"""Required edges x rounds the default search waits for a shorter longest tour (see :func:`default_patience`)."""


def default_iterations(n_required: int) -> int:
    """Ruin-and-recreate rounds when the caller gives no budget: ROUND_WORK / |E_R|, 10..300.

    A round costs roughly in proportion to the number of required edges (measured,
    one core: 1.8 ms at 49 edges, 3.8 ms at 81, 35-44 ms at 490, 67 ms at 1,319), so
    the default keeps the total work about constant: 300 rounds for small
    instances, fewer for large ones, at least 10.  The search also stops after
    :func:`default_patience` rounds without a shorter longest tour, so on small
    instances the cap is rarely reached (``sparse``, k = 5: 141 rounds of 300).
    """
    return _rounds(ROUND_WORK, n_required)


def default_patience(n_required: int) -> int:
    """Rounds the default search waits for a shorter longest tour: half of PATIENCE_WORK / |E_R|
    (itself 10..300), at least 50.

    The work allowed (ROUND_WORK) is four times the patience's so that a search still
    improving goes on, while one that has stalled stops as soon as it did with
    ROUND_WORK = PATIENCE_WORK: the rounds are the same seeded sequence either way,
    so the plan is never worse than with the smaller budget.  Measured against it
    (benchmarks/baselines.py, benchmarks/carp.py, one core): ``field-120`` from
    24 to 97 rounds, longest tour 2624.0 -> 2495.8 at k = 6 (kRPP 2.5 -> 6.5 s CPU)
    and 1886.1 -> 1809.5 at k = 10; one of the 20 dense fields 694.8 -> 669.9;
    every CARP instance, ``sparse`` and the other shipped missions and fields
    unchanged (they stop by patience, or reach 300 rounds either way).
    """
    return _patience_of(_rounds(PATIENCE_WORK, n_required))


def _rounds(work: int, n_required: int) -> int:
    """``work`` required-edge rounds as rounds of ``n_required`` edges, 10..300."""
    return max(10, min(300, work // max(1, n_required)))


def _patience_of(n_iter: int) -> int:
    """Rounds waited for a shorter longest tour in a search of ``n_iter`` rounds: half, at least 50."""
    return max(50, n_iter // 2)


def _search(
    ctx: SeqContext,
    starts_states: Sequence[_State],
    *,
    seed: int,
    iterations: int | None,
    time_budget: float | None,
    clock: Callable[[], float] | None,
    target: float | None,
    patience: int | None = None,
) -> _State:
    """Descent from every start state, then seeded ruin-and-recreate; the best state seen.

    Anytime: with ``clock`` and ``time_budget`` every phase stops once the
    budget is spent, and the best state found so far is returned.
    """
    t_end = (clock() + time_budget) if (clock is not None and time_budget is not None) else None
    expired = (lambda: clock() > t_end) if t_end is not None else (lambda: False)  # noqa: E731
    all_req = [x >> 1 for q in starts_states[0].seqs for x in q]
    near = _Near(ctx, all_req)
    best = None
    for st in starts_states:  # polish every start, descend from the best one only
        for i in range(len(st.seqs)):
            st.repolish(i, orient=True, near=near)
        if best is None or _better(st.key(), best.key()):
            best = st
    assert best is not None
    _descent(best, near, expired)
    best = best.copy()
    k = len(best.seqs)
    done = lambda: target is not None and best.key()[0] <= target + EPS  # noqa: E731
    if k < 2 or len(all_req) < 2 or done() or expired():
        return best
    eids = np.array(sorted(all_req), dtype=np.int64)
    rng = random.Random(seed)
    if iterations is None and t_end is not None:  # a time budget alone: search until it is spent
        n_iter, patience = 10**9, (patience if patience is not None else 10**9)
    elif iterations is not None:
        n_iter = iterations
        patience = patience if patience is not None else _patience_of(n_iter)
    else:
        n_iter = default_iterations(len(all_req))
        patience = patience if patience is not None else default_patience(len(all_req))
    cur = best.copy()
    since_best = 0
    descents = _Descents(near.full)
    for it in range(n_iter):
        if expired():
            break
        cand = cur.copy()
        _ruin_recreate(cand, rng, near, eids)
        descents.descend(cand, near, expired)
        ck, bk = cand.key(), best.key()
        since_best += 1
        if _better(ck, bk):
            # patience counts rounds since the longest tour last got shorter: a shorter
            # total alone (the tie-break) keeps the best plan but does not extend the search
            if ck[0] < bk[0] - EPS:
                since_best = 0
            best = cand.copy()
            if done():
                break
        if _better(ck, cur.key()) or ck[0] <= bk[0] * 1.02 + EPS:
            cur = cand
        if it % 50 == 49:
            cur = best.copy()
        if since_best >= patience:
            break
    return best


def improve_plan(
    net: Network,
    sp: ShortestPaths,
    groups: Sequence[Sequence[int]],
    tours: Sequence[Tour],
    depot: int,
    *,
    seed: int = 0,
    iterations: int | None = None,
    time_budget: float | None = None,
    clock: Callable[[], float] | None = None,
    target: float | None = None,
) -> tuple[list[list[int]], list[Tour]]:
    """Balance a plan whose robots all start and end at ``depot``; never worse than the input.

    Parameters
    ----------
    groups, tours : the input plan (e.g. the paper heuristic's).
    seed : seed of the perturbations (deterministic given it, unless a time budget cuts the search).
    iterations : ruin-and-recreate rounds (default :func:`default_iterations`).
    time_budget, clock : stop after ``time_budget`` seconds of ``clock``.
    target : stop as soon as the longest tour reaches it (a lower bound).

    Returns
    -------
    The groups and their tours: ``route(net, sp, group, depot, depot)`` of each.
    ``groups`` should be in the service order of ``tours`` (``tours[i]`` then
    bounds ``route`` of ``groups[i]``, so the result is never worse).
    """
    ctx = SeqContext(net, sp)
    k = len(groups)
    starts = [depot] * k
    all_req = [e for g in groups for e in g]
    memo = _Memo(ctx, all_req, [depot])
    states = [_State(ctx, [codes_of_tour(tr, g, net) for tr, g in zip(tours, groups)], starts, depot, memo)]
    input_key = (max(t.length for t in tours), sum(t.length for t in tours))
    if k > 1 and len(all_req) > 1:
        giant = polish_seq(ctx, orient_seq(ctx, all_req, depot, depot), depot, depot)
        states.append(_State(ctx, split_giant(ctx, giant, k, depot, depot), starts, depot, memo))
    best = _search(ctx, states, seed=seed, iterations=iterations, time_budget=time_budget, clock=clock, target=target)
    out_groups = [[x >> 1 for x in q] for q in best.seqs]
    out_tours = [route(net, sp, g, depot, depot) for g in out_groups]
    out_key = (max(t.length for t in out_tours), sum(t.length for t in out_tours))
    if _better(input_key, out_key):  # never worse than the input plan
        # route() of a group in its service order is never longer than the input tour
        # (the polished service sequence is one of its candidates)
        fb_groups = [list(g) for g in groups]
        fb_tours = [route(net, sp, g, depot, depot) for g in fb_groups]
        return fb_groups, fb_tours
    return out_groups, out_tours


def improve_routed(
    net: Network,
    sp: ShortestPaths,
    groups: Sequence[Sequence[int]],
    starts: Sequence[int],
    end: int,
    *,
    tours: Sequence[Tour] | None = None,
    extra: Sequence[int] = (),
    offsets: Sequence[float] | None = None,
    reuse: bool = False,
    seed: int = 0,
    iterations: int | None = None,
    time_budget: float | None = None,
    clock: Callable[[], float] | None = None,
    target: float | None = None,
) -> tuple[list[list[int]], list[Tour]]:
    """Balance phase on groups; robot i starts at ``starts[i]``, all end at ``end``.

    Returns new groups, in service order, and their tours, each exactly
    ``route(net, sp, group, starts[i], end)`` (what an agent reproduces), so a
    caller need not route them again.  Their maximum is no longer than the
    input's: ``tours`` (walks serving ``groups[i]`` from ``starts[i]`` to
    ``end``, e.g. kept remainders) or, without them, the routed input groups.

    ``extra`` are required edges in no group (a lost robot's, in a local
    repair of Section V's revision): each is first inserted where it least
    raises the longest tour (the recreate step's rule), and the maximum is
    then no longer than that of those service sequences.

    ``offsets[i]`` is added to robot i's length in the min-max objective (the
    distance it drives before ``starts[i]``, e.g. the rest of its current edge).

    ``reuse``: a group the search leaves with the same edges keeps its input
    tour (``tours[i]``, returned as is, not routed again: a kept remainder).
    """
    ctx = SeqContext(net, sp)
    if not groups:
        return [], []
    if tours is None:
        tours = [route(net, sp, g, s, end) for g, s in zip(groups, starts)]
    off = [0.0] * len(groups) if offsets is None else [float(x) for x in offsets]

    def key(ts: Sequence[Tour]) -> tuple[float, float]:
        return (max(t.length + o for t, o in zip(ts, off)), sum(t.length + o for t, o in zip(ts, off)))

    input_key = key(tours)
    extra = [int(e) for e in extra]
    st = _State(ctx, [codes_of_tour(tr, g, net) for tr, g in zip(tours, groups)], list(starts), end,
                _Memo(ctx, [e for g in groups for e in g] + extra, [*starts, end]), off)
    # route() of a group in a service order is never longer than that sequence (or that tour)
    fallback = [service_order(tr, g) for tr, g in zip(tours, groups)]
    states = [st]
    if extra:
        idle = [i for i, g in enumerate(groups) if not g]
        if idle and len(extra) > 1:
            # a second start: the extra edges' best sequence cut among the robots without work that
            # start where most of them do (the giant-tour start of improve_plan)
            s0 = max(sorted({starts[i] for i in idle}), key=lambda v: sum(starts[i] == v for i in idle))
            free = [i for i in idle if starts[i] == s0]
            giant = polish_seq(ctx, orient_seq(ctx, extra, s0, end), s0, end)
            split = st.copy()
            for i, q in zip(free, split_giant(ctx, giant, len(free), s0, end)):
                split.set(i, list(q))
            states.append(split)
        st.dirty |= _insert(st, extra, random.Random(seed))
        if len(states) > 1 and _better(states[1].key(), st.key()):
            states.reverse()
        input_key = states[0].key()
        fallback = [[x >> 1 for x in q] for q in states[0].seqs]
    best = _search(ctx, states, seed=seed, iterations=iterations, time_budget=time_budget, clock=clock, target=target)
    out = [[x >> 1 for x in q] for q in best.seqs]
    same = [reuse and set(g) == set(g0) for g, g0 in zip(out, groups)]
    new_tours = [tr if k else route(net, sp, g, s, end) for g, s, tr, k in zip(out, starts, tours, same)]
    if _better(input_key, key(new_tours)):
        return fallback, [route(net, sp, g, s, end) for g, s in zip(fallback, starts)]
    return out, new_tours


def _insert(st: _State, edges: Sequence[int], rng: random.Random) -> set[int]:
    """Insert ``edges`` one by one, in order, where each least raises the longest tour (the
    recreate step's rule, and a local repair's extra edges); returns the tours changed."""
    memo, end = st.memo, st.end
    place, gaps_of = _placer(st)
    gaps = [gaps_of(i) for i in range(len(st.seqs))]
    changed: set[int] = set()
    for e in edges:
        t, p, code = place(st, e, rng, gaps)
        st.seqs[t].insert(p, code)
        st.L[t] = memo.cost(st.seqs[t], st.starts[t], end) + st.off[t]
        gaps[t] = gaps_of(t)
        changed.add(t)
    return changed


def improve(
    net: Network,
    sp: ShortestPaths,
    groups: Sequence[Sequence[int]],
    starts: Sequence[int],
    end: int,
    *,
    seed: int = 0,
    iterations: int | None = None,
    time_budget: float | None = None,
    clock: Callable[[], float] | None = None,
    target: float | None = None,
) -> list[list[int]]:
    """Balance phase on groups alone; robot i starts at ``starts[i]``, all end at ``end``.

    Returns new groups, in service order, whose routed tours (``route(net, sp,
    group, starts[i], end)``) have a maximum no longer than the input groups'.
    Same search as :func:`improve_plan` (without the giant-tour start); the
    groups of :func:`improve_routed`.
    """
    return improve_routed(net, sp, groups, starts, end, seed=seed, iterations=iterations, time_budget=time_budget,
                          clock=clock, target=target)[0]
