"""Polish one robot's tour: local search over its service sequence (beyond the
paper; it changes the output of Sections IV-A.3/IV-A.4 for ``improved``).

A tour is represented by its *service sequence*: the ordered required edges,
each with a driving direction (code ``2e+d``: d=0 drives edge e u->v), joined
by shortest paths (the deadheading that Section IV-A.4's refine shortcuts).
On that representation :func:`polish_seq` applies optimal orientations for a
fixed order (dynamic programming), segment reversal (2-opt) and relocation
(or-opt), and never returns a longer sequence.  The balance phase
(:mod:`planner.balance`) moves edges between these sequences.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from planner.network import Network, ShortestPaths
from planner.refine import path_steps
from planner.tour import Step, Tour, tour_from_steps

__all__ = ["SeqContext", "LocalDist", "InsertionTable", "seq_cost", "orient_seq", "polish_seq", "seq_tour", "polish_tour", "codes_of_tour",
           "seq_gaps", "insertion_costs", "removal_gains", "nearest_edges", "EPS", "NEIGHBOURS"]

EPS = 1e-9


class SeqContext:
    """Arrays shared by every move: code 2e+d drives edge e forwards (d=0: u->v) or backwards."""

    def __init__(self, net: Network, sp: ShortestPaths):
        # built once per network: at site scale (50,000 edges) building them took ~1 ms per routed tour
        self.A, self.B, self.C = net._code_arrays
        self.D = sp.dist
        self.net = net
        self.sp = sp


class LocalDist:
    """The distances among the ends of some required edges and a few terminals, as plain Python.

    Short sequences are searched in plain Python (numpy's per-call overhead
    dominates arrays of a few elements): ``D[i][j]`` is ``ctx.D`` between the
    vertices of local indices i and j, ``A[code]`` the local index of the
    vertex where driving ``code`` starts (``A[code ^ 1]`` where it ends),
    ``C[e]`` the cost of edge e, ``loc[v]`` the local index of vertex v.  The
    values are ``ctx.D``'s own floats, so every sum and comparison made on
    them is the one the array code makes.
    """

    def __init__(self, ctx: SeqContext, edges, terminals):
        e = sorted({int(x) for x in edges})
        codes = [2 * x for x in e] + [2 * x + 1 for x in e]
        verts = sorted({int(v) for v in ctx.A[codes]} | {int(v) for v in terminals}) if codes else \
            sorted({int(v) for v in terminals})
        self.loc = {v: i for i, v in enumerate(verts)}
        self.D = ctx.D[np.ix_(verts, verts)].tolist()
        self.A = {c: self.loc[int(ctx.A[c])] for c in codes}
        self.C = {x: float(ctx.C[2 * x]) for x in e}

    def cost(self, seq: Sequence[int], s: int, t: int) -> float:
        """:func:`seq_cost`, bit for bit (its sums added in numpy's order, :func:`_array_sum`)."""
        D, A, loc = self.D, self.A, self.loc
        if not seq:
            return D[loc[s]][loc[t]]
        a = [A[x] for x in seq]
        b = [A[x ^ 1] for x in seq]
        C = self.C
        return (D[loc[s]][a[0]] + _array_sum([C[x >> 1] for x in seq])
                + _array_sum([D[p][q] for p, q in zip(b[:-1], a[1:])]) + D[b[-1]][loc[t]])


def _array_sum(x: list[float]) -> float:
    """``np.sum`` of a float64 array, in plain Python and in the same order (numpy's pairwise
    summation: eight running sums per block of up to 128, blocks halved), so the result is the same float."""
    n = len(x)
    if n < 8:
        out = -0.0
        for v in x:
            out += v
        return out
    if n <= 128:
        r = x[:8]
        i = 8
        stop = n - n % 8
        while i < stop:
            r[0] += x[i]
            r[1] += x[i + 1]
            r[2] += x[i + 2]
            r[3] += x[i + 3]
            r[4] += x[i + 4]
            r[5] += x[i + 5]
            r[6] += x[i + 6]
            r[7] += x[i + 7]
            i += 8
        out = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
        for v in x[i:]:
            out += v
        return out
    half = n // 2
    half -= half % 8
    return _array_sum(x[:half]) + _array_sum(x[half:])


def seq_cost(ctx: SeqContext, seq: Sequence[int], s: int, t: int) -> float:
    """Length of the walk s -> serve seq[0] -> ... -> serve seq[-1] -> t."""
    D = ctx.D
    if len(seq) == 0:
        return float(D[s, t])
    a = ctx.A[seq]
    b = ctx.B[seq]
    return float(D[s, a[0]] + ctx.C[seq].sum() + D[b[:-1], a[1:]].sum() + D[b[-1], t])


def orient_seq(ctx: SeqContext, edges: Sequence[int], s: int, t: int) -> list[int]:
    """Best directions for a fixed edge order (two-state dynamic programming)."""
    if not edges:
        return []
    D, A, B, C = ctx.D, ctx.A, ctx.B, ctx.C
    n = len(edges)
    back = np.zeros((n, 2), dtype=np.int8)
    c0, c1 = 2 * edges[0], 2 * edges[0] + 1
    f = np.array([D[s, A[c0]] + C[c0], D[s, A[c1]] + C[c1]])
    for i in range(1, n):
        p0, p1 = 2 * edges[i - 1], 2 * edges[i - 1] + 1
        q0, q1 = 2 * edges[i], 2 * edges[i] + 1
        g = np.empty(2)
        for d, q in ((0, q0), (1, q1)):
            x0 = f[0] + D[B[p0], A[q]]
            x1 = f[1] + D[B[p1], A[q]]
            back[i, d] = 0 if x0 <= x1 else 1
            g[d] = min(x0, x1) + C[q]
        f = g
    last0, last1 = 2 * edges[-1], 2 * edges[-1] + 1
    d = 0 if f[0] + D[B[last0], t] <= f[1] + D[B[last1], t] else 1
    out = [0] * n
    for i in range(n - 1, -1, -1):
        out[i] = 2 * edges[i] + d
        d = int(back[i, d])
    return out


_WINDOW = 80
"""Sequences longer than this use windowed moves (segments / relocations of at
most this many positions), which keeps a move O(n * window) instead of O(n^2)."""


def _two_opt(ctx: SeqContext, seq: list[int], s: int, t: int) -> bool:
    """Apply the best segment reversal (which also flips orientations); True if one helped."""
    n = len(seq)
    if n == 0:
        return False
    D, A, B = ctx.D, ctx.A, ctx.B
    a = A[seq]
    b = B[seq]
    P = np.concatenate(([s], b[:-1]))  # end before position i
    Q = np.concatenate((a[1:], [t]))  # start after position j
    if n <= _WINDOW:
        delta = D[P[:, None], b[None, :]] + D[a[:, None], Q[None, :]] - D[P, a][:, None] - D[b, Q][None, :]
        delta = np.where(np.triu(np.ones((n, n), dtype=bool)), delta, np.inf)
        flat = int(np.argmin(delta))
        i, j = divmod(flat, n)
        best = delta[i, j]
    else:
        ii = np.arange(n)[:, None]
        jj = ii + np.arange(_WINDOW)[None, :]
        ok = jj < n
        jj = np.where(ok, jj, n - 1)
        delta = D[P[ii], b[jj]] + D[a[ii], Q[jj]] - D[P, a][ii] - D[b, Q][jj]
        delta = np.where(ok, delta, np.inf)
        return _apply_reversals(seq, delta)
    if best < -EPS:
        seg = [x ^ 1 for x in reversed(seq[i : j + 1])]
        seq[i : j + 1] = seg
        return True
    return False


def _apply_reversals(seq: list[int], delta: np.ndarray) -> bool:
    """Apply every improving windowed reversal (best first) whose span, widened by one position
    on each side, meets no reversal applied before: their gains stay exact and add up."""
    w = np.argmin(delta, axis=1)
    gain = delta[np.arange(len(seq)), w]
    cand = np.flatnonzero(gain < -EPS)
    if len(cand) == 0:
        return False
    busy = np.zeros(len(seq) + 2, dtype=bool)  # position p -> busy[p + 1]
    for i in cand[np.argsort(gain[cand], kind="stable")]:
        j = int(i + w[i])
        if busy[i : j + 3].any():
            continue
        busy[i : j + 3] = True
        seq[i : j + 1] = [x ^ 1 for x in reversed(seq[i : j + 1])]
    return True


def removal_gains(ctx: SeqContext, seq: Sequence[int], s: int, t: int) -> np.ndarray:
    D = ctx.D
    a = ctx.A[seq]
    b = ctx.B[seq]
    P = np.concatenate(([s], b[:-1]))
    Q = np.concatenate((a[1:], [t]))
    return D[P, a] + ctx.C[seq] + D[b, Q] - D[P, Q]


def seq_gaps(ctx: SeqContext, seq: Sequence[int], s: int, t: int) -> tuple[np.ndarray, np.ndarray]:
    """Ends before and starts after each of the len(seq)+1 gaps of seq."""
    if len(seq):
        return np.concatenate(([s], ctx.B[seq])), np.concatenate((ctx.A[seq], [t]))
    return np.array([s]), np.array([t])


def insertion_costs(ctx: SeqContext, P: np.ndarray, Q: np.ndarray, edges: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cost of inserting each edge between P[g] and Q[g], best direction: (cost (ne, ng), code (ne, ng))."""
    D = ctx.D
    f, b = 2 * edges, 2 * edges + 1
    base = D[P, Q][None, :]
    cf = D[P[None, :], ctx.A[f][:, None]] + ctx.C[f][:, None] + D[ctx.B[f][:, None], Q[None, :]] - base
    cb = D[P[None, :], ctx.A[b][:, None]] + ctx.C[b][:, None] + D[ctx.B[b][:, None], Q[None, :]] - base
    use_b = cb < cf
    return np.where(use_b, cb, cf), np.where(use_b, b[:, None], f[:, None])


class InsertionTable:
    """:func:`insertion_costs` against one fixed set of edges, its distance columns gathered once.

    A search asks for the insertion costs of every required edge at the gaps
    of many sequences; the columns of D to and from the edges' ends are then
    read by row (``to_f[P]``) instead of by two index arrays.  Same sums in the
    same order: the same floats as :func:`insertion_costs`.
    """

    def __init__(self, ctx: SeqContext, edges: np.ndarray):
        e = np.asarray(edges, dtype=np.int64)
        f, b = 2 * e, 2 * e + 1
        D = ctx.D
        self.D = D
        self.f, self.b = f[:, None], b[:, None]
        self.Cf, self.Cb = ctx.C[f][:, None], ctx.C[b][:, None]
        self.to_f = np.ascontiguousarray(D[:, ctx.A[f]])  # to_f[v, j] = D[v, A[f_j]]
        self.to_b = np.ascontiguousarray(D[:, ctx.A[b]])
        self.from_f = np.ascontiguousarray(D[ctx.B[f], :].T)  # from_f[v, j] = D[B[f_j], v]
        self.from_b = np.ascontiguousarray(D[ctx.B[b], :].T)

    def __call__(self, P: np.ndarray, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        base = self.D[P, Q][None, :]
        cf = self.to_f[P].T + self.Cf + self.from_f[Q].T - base
        cb = self.to_b[P].T + self.Cb + self.from_b[Q].T - base
        use_b = cb < cf
        return np.where(use_b, cb, cf), np.where(use_b, self.b, self.f)


def _or_opt(ctx: SeqContext, seq: list[int], s: int, t: int, max_moves: int | None = None) -> bool:
    """Relocate single elements to their best place (either direction); True if any moved.

    Removing element i only merges gaps i and i+1, so the insertion costs at
    every other gap of the unchanged sequence are exact.
    """
    moved = False
    n = len(seq)
    for _ in range(max_moves if max_moves is not None else 2 * n + 5):
        n = len(seq)
        if n < 2:
            return moved
        gain = removal_gains(ctx, seq, s, t)
        P, Q = seq_gaps(ctx, seq, s, t)
        cost, code = insertion_costs(ctx, P, Q, np.asarray(seq) >> 1)
        idx = np.arange(n)
        cost[idx, idx] = np.inf
        cost[idx, idx + 1] = np.inf
        delta = cost - gain[:, None]
        flat = int(np.argmin(delta))
        i, p = divmod(flat, n + 1)
        if delta[i, p] >= -EPS:
            return moved
        c = int(code[i, p])
        del seq[i]
        seq.insert(p if p < i else p - 1, c)
        moved = True
    return moved


NEIGHBOURS = 12
"""Long sequences relocate an element only next to one of its this many nearest edges."""


def nearest_edges(ctx: SeqContext, edges: Sequence[int], k: int = NEIGHBOURS) -> np.ndarray:
    """``(n, min(k, n-1))`` ids of the edges of ``edges`` nearest each one, nearest first (nearest endpoints, self excluded).

    Computed in row blocks: O(n^2) time, O(n * block) memory.
    """
    e = np.asarray(edges, dtype=np.int64)
    n = len(e)
    k = min(k, n - 1)
    if k <= 0:
        return np.zeros((n, 0), dtype=np.int64)
    u, v = ctx.A[2 * e], ctx.B[2 * e]
    D = ctx.D
    out = np.empty((n, k), dtype=np.int64)
    block = max(1, 2_000_000 // max(1, n))
    for r0 in range(0, n, block):
        r = slice(r0, min(n, r0 + block))
        d = np.minimum(np.minimum(D[np.ix_(u[r], u)], D[np.ix_(u[r], v)]), np.minimum(D[np.ix_(v[r], u)], D[np.ix_(v[r], v)]))
        d[np.arange(d.shape[0]), np.arange(r0, r0 + d.shape[0])] = np.inf
        part = np.argpartition(d, k - 1, axis=1)[:, :k]
        order = np.argsort(np.take_along_axis(d, part, axis=1), axis=1, kind="stable")
        out[r] = e[np.take_along_axis(part, order, axis=1)]
    return out


def _or_opt_near(ctx: SeqContext, seq: list[int], s: int, t: int, near: Callable[[np.ndarray], np.ndarray],
                 max_rounds: int) -> bool:
    """Relocations next to nearby edges, applied in batches.

    Each round evaluates, for every element, the gaps on both sides of its
    nearest edges (``near(edges)``: rows of edge ids) and applies the best moves first, skipping a
    move that touches an element (or a neighbour of one) already moved this
    round, so every applied gain is exact.
    """
    moved = False
    for _ in range(max_rounds):
        n = len(seq)
        if n < 3:
            return moved
        codes = np.asarray(seq, dtype=np.int64)
        edges = codes >> 1
        order = np.argsort(edges, kind="stable")
        sorted_e = edges[order]
        lists = near(edges)  # (n, K) edge ids, some perhaps not in seq
        at = np.searchsorted(sorted_e, lists).clip(max=n - 1)
        nb = np.where(sorted_e[at] == lists, order[at], -1)  # their positions in seq, -1 if absent
        g = np.concatenate((nb, nb + 1), axis=1)  # gaps before / after each near edge
        row = np.repeat(np.arange(n)[:, None], g.shape[1], axis=1)
        bad = np.concatenate((nb < 0, nb < 0), axis=1) | (g == row) | (g == row + 1)
        g = np.where(bad, 0, g)
        P, Q = seq_gaps(ctx, seq, s, t)
        gain = removal_gains(ctx, seq, s, t)
        f, bk = 2 * edges[:, None], 2 * edges[:, None] + 1
        D, A, B, C = ctx.D, ctx.A, ctx.B, ctx.C
        base = D[P[g], Q[g]]
        cf = D[P[g], A[f]] + C[f] + D[B[f], Q[g]] - base
        cb = D[P[g], A[bk]] + C[bk] + D[B[bk], Q[g]] - base
        use_b = cb < cf
        delta = np.where(use_b, cb, cf) - gain[:, None]
        delta = np.where(bad, np.inf, delta)
        col = np.argmin(delta, axis=1)
        best = delta[np.arange(n), col]
        cand = np.flatnonzero(best < -EPS)
        if len(cand) == 0:
            return moved
        busy = np.zeros(n + 2, dtype=bool)  # element p -> busy[p + 1]
        moves = []
        for i in cand[np.argsort(best[cand], kind="stable")]:
            p = int(g[i, col[i]])  # gap p lies between elements p-1 and p
            if busy[i : i + 3].any() or busy[p : p + 2].any():
                continue
            busy[i : i + 3] = True
            busy[p : p + 2] = True
            code = int(bk[i, 0] if use_b[i, col[i]] else f[i, 0])
            right = seq[p] if p < n else None  # insert before this element (None: at the end)
            moves.append((seq[i], code, right))
        for old, code, right in moves:
            seq.remove(old)
            seq.insert(len(seq) if right is None else seq.index(right), code)
        moved = True
    return moved


_SMALL = 24
"""Sequences up to this long are polished in plain Python on the distances among their own
endpoints: numpy's per-call overhead dominates arrays this small (same moves, same result)."""


def _polish_small(ctx: SeqContext, seq: list[int], s: int, t: int, max_rounds: int,
                  local: LocalDist | None = None) -> list[int]:
    """:func:`_two_opt` / :func:`_or_opt` rounds of :func:`polish_seq` for a short sequence, in plain Python.

    Moves are chosen exactly as the array versions choose them (first best in
    row-major order, same arithmetic), on the distances among s, t and the
    sequence's endpoints (``local``, built here when not given).
    """
    if local is None:
        local = LocalDist(ctx, [x >> 1 for x in seq], (s, t))
    D, cost, A = local.D, local.C, local.A
    ls, lt = local.loc[s], local.loc[t]

    def two_opt() -> bool:
        n = len(seq)
        a = [A[x] for x in seq]
        b = [A[x ^ 1] for x in seq]
        P = [ls] + b[:-1]
        Q = a[1:] + [lt]
        tail = [D[y][q] for y, q in zip(b, Q)]  # D[b[j]][Q[j]]
        best, bi, bj = float("inf"), 0, 0
        for i in range(n):
            Pi, ai = P[i], a[i]
            Dp, Da = D[Pi], D[ai]
            base_i = Dp[ai]
            for j in range(i, n):
                d = Dp[b[j]] + Da[Q[j]] - base_i - tail[j]
                if d < best:
                    best, bi, bj = d, i, j
        if best < -EPS:
            seq[bi : bj + 1] = [x ^ 1 for x in reversed(seq[bi : bj + 1])]
            return True
        return False

    def or_opt() -> bool:
        moved = False
        for _ in range(2 * len(seq) + 5):
            n = len(seq)
            if n < 2:
                return moved
            a = [A[x] for x in seq]
            b = [A[x ^ 1] for x in seq]
            P = [ls] + b
            Q = a + [lt]
            rows = [D[x] for x in P]  # D[P[p]]
            bases = [r[q] for r, q in zip(rows, Q)]  # D[P[p]][Q[p]]
            gaps = list(zip(range(n + 1), rows, Q, bases))
            best, bi, bp, bc = float("inf"), 0, 0, 0
            for i in range(n):
                x = seq[i]
                c = cost[x >> 1]
                gain = D[P[i]][a[i]] + c + D[b[i]][Q[i + 1]] - D[P[i]][Q[i + 1]]
                f, bk = x & ~1, x | 1
                af, ab = A[f], A[bk]
                Dbf, Dbb = D[A[f ^ 1]], D[A[bk ^ 1]]
                for part in (gaps[:i], gaps[i + 2 :]):  # every gap but the two next to element i
                    for p, Dp, q, base in part:
                        cf = Dp[af] + c + Dbf[q] - base
                        cb = Dp[ab] + c + Dbb[q] - base
                        d = (cb if cb < cf else cf) - gain
                        if d < best:
                            best, bi, bp, bc = d, i, p, (bk if cb < cf else f)
            if best >= -EPS:
                return moved
            del seq[bi]
            seq.insert(bp if bp < bi else bp - 1, bc)
            moved = True
        return moved

    for _ in range(max_rounds):
        changed = False
        guard = 4 * len(seq) + 10
        while guard > 0 and two_opt():
            changed = True
            guard -= 1
        if or_opt():
            changed = True
        if not changed:
            break
    return seq


def polish_seq(ctx: SeqContext, seq: Sequence[int], s: int, t: int, *, max_rounds: int = 50, orient: bool = True,
               near: Callable[[np.ndarray], np.ndarray] | None = None, local: LocalDist | None = None) -> list[int]:
    """Local optimum of one tour under orientation DP, 2-opt and or-opt (never longer).

    Sequences longer than the window relocate elements only next to near
    edges: ``near(edges)`` gives rows of nearby edge ids (default: the
    NEIGHBOURS nearest within the sequence, computed here).  ``local``:
    distances covering s, t and the sequence's edges, already in plain Python
    (a search polishing many sequences builds them once; same result).
    """
    seq = list(seq)
    if not seq:
        return seq
    if orient:
        cur = orient_seq(ctx, [x >> 1 for x in seq], s, t)
        if seq_cost(ctx, cur, s, t) <= seq_cost(ctx, seq, s, t) + EPS:
            seq = cur
    if len(seq) > _WINDOW:
        if near is None:
            own = np.asarray(seq, dtype=np.int64) >> 1
            table = np.full(int(own.max()) + 1, -1, dtype=np.int64)
            table[own] = np.arange(len(own))
            lists = nearest_edges(ctx, own)
            near = lambda e: lists[table[e]]  # noqa: E731
        before = list(seq)
        for _ in range(8):
            changed = False
            guard = 2 * _WINDOW
            while guard > 0 and _two_opt(ctx, seq, s, t):
                changed = True
                guard -= 1
            if _or_opt_near(ctx, seq, s, t, near, 2 * _WINDOW):
                changed = True
            if not changed:
                break
        # the batched moves' gains are exact; this guard only absorbs rounding
        return seq if seq_cost(ctx, seq, s, t) <= seq_cost(ctx, before, s, t) else before
    if len(seq) <= _SMALL:
        return _polish_small(ctx, seq, s, t, max_rounds, local)
    for _ in range(max_rounds):
        changed = False
        guard = 4 * len(seq) + 10
        while guard > 0 and _two_opt(ctx, seq, s, t):
            changed = True
            guard -= 1
        if _or_opt(ctx, seq, s, t):
            changed = True
        if not changed:
            break
    return seq


def codes_of_tour(tour: Tour, group: Sequence[int], net: Network) -> list[int]:
    """Service sequence of ``tour``: the codes of ``group``'s edges at their first traversal."""
    need = set(group)
    out = []
    for st in tour.steps:
        if st.edge in need:
            need.discard(st.edge)
            e = net.edges[st.edge]
            out.append(2 * st.edge + (0 if st.start == e.u else 1))
    for eid in group:  # not driven by the tour (cannot happen for route output)
        if eid in need:
            out.append(2 * eid)
    return out


def seq_tour(ctx: SeqContext, seq: Sequence[int], s: int, t: int) -> Tour:
    """The Tour serving ``seq`` in order, joined by shortest paths."""
    sp = ctx.sp
    steps: list[Step] = []
    cur = s
    for code in seq:
        a, b = int(ctx.A[code]), int(ctx.B[code])
        steps.extend(path_steps(sp, cur, a))
        steps.append(Step(code >> 1, a, b))
        cur = b
    steps.extend(path_steps(sp, cur, t))
    return tour_from_steps(ctx.net, s, t, steps)


def polish_tour(net: Network, sp: ShortestPaths, tour: Tour, group: Sequence[int], start: int, end: int) -> Tour:
    """The shorter of ``tour`` and polished tours from its service order and from ``group``'s order."""
    ctx = SeqContext(net, sp)
    best = tour
    cands = [codes_of_tour(tour, group, net), orient_seq(ctx, [int(e) for e in group], start, end)]
    for cand in cands:
        seq = polish_seq(ctx, cand, start, end)
        t = seq_tour(ctx, seq, start, end)
        if t.length < best.length - EPS:
            best = t
    return best
