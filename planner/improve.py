"""Balance phase of the min-max kRPP heuristic: beyond Section IV-A of the paper.

Farthest-point clustering (Section IV-A.1) balances the groups only by
geography, so the longest tour - the min-max objective - stays far from the
lower bound.  This module improves a plan by local search over *service
sequences*: each robot's tour is the ordered list of its required edges, each
with a driving direction, joined by shortest paths (the deadheading of
Section IV-A.4).  On that representation

* ``polish_seq`` improves one tour: optimal orientations for a fixed order
  (dynamic programming), segment reversal (2-opt) and relocation (or-opt);
* the descent moves a required edge from the longest tour to the tour where it
  is cheapest to insert (zero when that tour already drives through it, so the
  edge is then "served" where a robot passes anyway), or swaps two edges, and
  keeps a change when the longest tour gets shorter (ties: fewer tours at the
  maximum, then a shorter total);
* a seeded ruin-and-recreate loop escapes local optima: it removes a cluster
  of related edges and reinserts them greedily, keeping the best plan seen;
* a second start splits the single-robot postman tour into k pieces optimally
  (route first, cluster second, as Frederickson et al.).

Everything is deterministic given ``seed``; a time budget needs a clock passed
in by the caller (the planner reads no clock itself).
"""

from __future__ import annotations

import random
from collections.abc import Callable, Sequence

import numpy as np

from planner.refine import path_steps
from planner.tour import Step, Tour, tour_from_steps

__all__ = ["polish_tour", "polish_seq", "seq_cost", "seq_tour", "improve_plan", "improve", "split_giant"]

_EPS = 1e-9


class _Ctx:
    """Arrays shared by every move: code 2e+d drives edge e forwards (d=0: u->v) or backwards."""

    def __init__(self, net, sp):
        u, v, c = net._arrays
        self.A = np.empty(2 * len(u), dtype=np.int64)
        self.B = np.empty(2 * len(u), dtype=np.int64)
        self.A[0::2], self.A[1::2] = u, v
        self.B[0::2], self.B[1::2] = v, u
        self.C = np.repeat(c, 2)
        self.D = sp.dist
        self.net = net
        self.sp = sp


def seq_cost(ctx: _Ctx, seq: Sequence[int], s: int, t: int) -> float:
    """Length of the walk s -> serve seq[0] -> ... -> serve seq[-1] -> t."""
    D = ctx.D
    if len(seq) == 0:
        return float(D[s, t])
    a = ctx.A[seq]
    b = ctx.B[seq]
    return float(D[s, a[0]] + ctx.C[seq].sum() + D[b[:-1], a[1:]].sum() + D[b[-1], t])


def _orient(ctx: _Ctx, edges: Sequence[int], s: int, t: int) -> list[int]:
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


def _two_opt(ctx: _Ctx, seq: list[int], s: int, t: int) -> bool:
    """Apply the best segment reversal (which also flips orientations); True if one helped."""
    n = len(seq)
    if n == 0:
        return False
    D, A, B = ctx.D, ctx.A, ctx.B
    a = A[seq]
    b = B[seq]
    P = np.concatenate(([s], b[:-1]))  # end before position i
    Q = np.concatenate((a[1:], [t]))  # start after position j
    delta = D[P[:, None], b[None, :]] + D[a[:, None], Q[None, :]] - D[P, a][:, None] - D[b, Q][None, :]
    delta = np.where(np.triu(np.ones((n, n), dtype=bool)), delta, np.inf)
    flat = int(np.argmin(delta))
    i, j = divmod(flat, n)
    if delta[i, j] < -_EPS:
        seg = [x ^ 1 for x in reversed(seq[i : j + 1])]
        seq[i : j + 1] = seg
        return True
    return False


def _removal_gains(ctx: _Ctx, seq: Sequence[int], s: int, t: int) -> np.ndarray:
    D = ctx.D
    a = ctx.A[seq]
    b = ctx.B[seq]
    P = np.concatenate(([s], b[:-1]))
    Q = np.concatenate((a[1:], [t]))
    return D[P, a] + ctx.C[seq] + D[b, Q] - D[P, Q]


def _insertion(ctx: _Ctx, seq: Sequence[int], s: int, t: int, edges: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cheapest insertion of each edge (either direction) into seq: (cost, code*(n+1)+pos)."""
    D = ctx.D
    if len(seq):
        P = np.concatenate(([s], ctx.B[seq]))
        Q = np.concatenate((ctx.A[seq], [t]))
    else:
        P = np.array([s])
        Q = np.array([t])
    codes = np.concatenate((2 * edges, 2 * edges + 1))
    base = D[P, Q]
    m = D[P[None, :], ctx.A[codes][:, None]] + ctx.C[codes][:, None] + D[ctx.B[codes][:, None], Q[None, :]] - base[None, :]
    npos = len(P)
    best_pos = np.argmin(m, axis=1)
    best = m[np.arange(len(codes)), best_pos]
    ne = len(edges)
    fw, bw = best[:ne], best[ne:]
    use_bw = bw < fw
    cost = np.where(use_bw, bw, fw)
    code = np.where(use_bw, codes[ne:], codes[:ne])
    pos = np.where(use_bw, best_pos[ne:], best_pos[:ne])
    return cost, code * npos + pos


def _or_opt(ctx: _Ctx, seq: list[int], s: int, t: int) -> bool:
    """Relocate single elements to their best place (either direction); True if any moved."""
    moved = False
    i = 0
    while i < len(seq):
        if len(seq) < 2:
            return moved
        gain = _removal_gains(ctx, seq, s, t)[i]
        rest = seq[:i] + seq[i + 1 :]
        cost, enc = _insertion(ctx, rest, s, t, np.array([seq[i] >> 1]))
        if cost[0] < gain - _EPS:
            code, pos = divmod(int(enc[0]), len(rest) + 1)
            rest.insert(pos, code)
            seq[:] = rest
            moved = True
        i += 1
    return moved


def polish_seq(ctx: _Ctx, seq: Sequence[int], s: int, t: int, *, max_rounds: int = 50) -> list[int]:
    """Local optimum of one tour under orientation DP, 2-opt and or-opt (never longer)."""
    seq = list(seq)
    if not seq:
        return seq
    cur = _orient(ctx, [x >> 1 for x in seq], s, t)
    if seq_cost(ctx, cur, s, t) <= seq_cost(ctx, seq, s, t) + _EPS:
        seq = cur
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


def _codes_of_tour(tour: Tour, group: Sequence[int], net) -> list[int]:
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


def seq_tour(ctx: _Ctx, seq: Sequence[int], s: int, t: int) -> Tour:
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


def polish_tour(net, sp, tour: Tour, group: Sequence[int], start: int, end: int) -> Tour:
    """The shorter of ``tour`` and polished tours from its service order and from ``group``'s order."""
    ctx = _Ctx(net, sp)
    best = tour
    cands = [_codes_of_tour(tour, group, net), _orient(ctx, [int(e) for e in group], start, end)]
    for cand in cands:
        seq = polish_seq(ctx, cand, start, end)
        t = seq_tour(ctx, seq, start, end)
        if t.length < best.length - _EPS:
            best = t
    return best


# --------------------------------------------------------------------------- multi-tour search


class _State:
    def __init__(self, ctx: _Ctx, seqs: list[list[int]], starts: list[int], end: int):
        self.ctx = ctx
        self.seqs = [list(x) for x in seqs]
        self.starts = list(starts)
        self.end = end
        self.L = [seq_cost(ctx, q, s, end) for q, s in zip(self.seqs, self.starts)]

    def key(self) -> tuple[float, float]:
        return (max(self.L), sum(self.L))

    def copy(self) -> "_State":
        st = _State.__new__(_State)
        st.ctx, st.end = self.ctx, self.end
        st.seqs = [list(x) for x in self.seqs]
        st.starts = list(self.starts)
        st.L = list(self.L)
        return st

    def repolish(self, i: int) -> None:
        self.seqs[i] = polish_seq(self.ctx, self.seqs[i], self.starts[i], self.end)
        self.L[i] = seq_cost(self.ctx, self.seqs[i], self.starts[i], self.end)


def _better(a: tuple[float, float], b: tuple[float, float]) -> bool:
    return a[0] < b[0] - _EPS or (a[0] <= b[0] + _EPS and a[1] < b[1] - _EPS)


def _try_relocate(st: _State, m: int) -> bool:
    ctx = st.ctx
    seq = st.seqs[m]
    if not seq:
        return False
    s_m = st.starts[m]
    gains = _removal_gains(ctx, seq, s_m, st.end)
    edges = np.array([x >> 1 for x in seq], dtype=np.int64)
    Lm = st.L[m]
    best = None  # (pair max, total delta, t, i, enc)
    for t in range(len(st.seqs)):
        if t == m:
            continue
        cost, enc = _insertion(ctx, st.seqs[t], st.starts[t], st.end, edges)
        pair = np.maximum(Lm - gains, st.L[t] + cost)
        delta = cost - gains
        order = np.lexsort((delta, pair))
        i = int(order[0])
        cand = (float(pair[i]), float(delta[i]), t, i, int(enc[i]))
        if best is None or cand[:2] < best[:2]:
            best = cand
    if best is None or best[0] >= Lm - _EPS:
        return False
    _, _, t, i, enc = best
    code, pos = divmod(enc, len(st.seqs[t]) + 1)
    st.seqs[t].insert(pos, code)
    del st.seqs[m][i]
    st.repolish(m)
    st.repolish(t)
    return True


def _try_swap(st: _State, m: int, max_pairs: int = 4000) -> bool:
    ctx = st.ctx
    seq_m = st.seqs[m]
    if not seq_m:
        return False
    s_m, end = st.starts[m], st.end
    Lm = st.L[m]
    best = None
    nm = len(seq_m)
    for t in range(len(st.seqs)):
        seq_t = st.seqs[t]
        if t == m or not seq_t or nm * len(seq_t) > max_pairs:
            continue
        s_t = st.starts[t]
        Lt = st.L[t]
        # new length of m when x leaves and y enters: removal exact, insertion into m minus x
        edges_t = np.array([y >> 1 for y in seq_t], dtype=np.int64)
        edges_m = np.array([x >> 1 for x in seq_m], dtype=np.int64)
        new_m = np.empty((nm, len(seq_t)))
        for i in range(nm):
            rest = seq_m[:i] + seq_m[i + 1 :]
            base = seq_cost(ctx, rest, s_m, end)
            cost, _ = _insertion(ctx, rest, s_m, end, edges_t)
            new_m[i, :] = base + cost
        new_t = np.empty((nm, len(seq_t)))
        for j in range(len(seq_t)):
            rest = seq_t[:j] + seq_t[j + 1 :]
            base = seq_cost(ctx, rest, s_t, end)
            cost, _ = _insertion(ctx, rest, s_t, end, edges_m)
            new_t[:, j] = base + cost
        pair = np.maximum(new_m, new_t)
        tot = new_m + new_t - Lm - Lt
        flat = np.lexsort((tot.ravel(), pair.ravel()))[0]
        i, j = divmod(int(flat), len(seq_t))
        cand = (float(pair[i, j]), float(tot[i, j]), t, i, j)
        if best is None or cand[:2] < best[:2]:
            best = cand
    if best is None or best[0] >= Lm - _EPS:
        return False
    _, _, t, i, j = best
    x, y = st.seqs[m][i], st.seqs[t][j]
    for idx, (src, drop, add) in enumerate(((m, i, y), (t, j, x))):
        rest = st.seqs[src][:drop] + st.seqs[src][drop + 1 :]
        _, enc = _insertion(ctx, rest, st.starts[src], end, np.array([add >> 1]))
        code, pos = divmod(int(enc[0]), len(rest) + 1)
        rest.insert(pos, code)
        st.seqs[src] = rest
    st.repolish(m)
    st.repolish(t)
    return True


def _descent(st: _State, max_moves: int = 10_000) -> None:
    for _ in range(max_moves):
        m = int(np.argmax(st.L))
        if _try_relocate(st, m):
            continue
        if _try_swap(st, m):
            continue
        break


def _ruin_recreate(st: _State, rng: random.Random, edist: np.ndarray, epos: dict[int, int], eids: np.ndarray) -> None:
    ctx = st.ctx
    n_req = sum(len(q) for q in st.seqs)
    if n_req < 2:
        return
    r = rng.randint(2, max(2, min(n_req // 2, 4 + n_req // 8)))
    m = int(np.argmax(st.L))
    if st.seqs[m] and rng.random() < 0.7:
        seed_edge = st.seqs[m][rng.randrange(len(st.seqs[m]))] >> 1
    else:
        seed_edge = int(eids[rng.randrange(len(eids))])
    order = np.argsort(edist[epos[seed_edge]], kind="stable")
    removed = {int(eids[i]) for i in order[:r]}
    for i, q in enumerate(st.seqs):
        if any((x >> 1) in removed for x in q):
            st.seqs[i] = [x for x in q if (x >> 1) not in removed]
            st.L[i] = seq_cost(ctx, st.seqs[i], st.starts[i], st.end)
    todo = list(removed)
    rng.shuffle(todo)
    if rng.random() < 0.5:  # far edges first: they are the hardest to place
        todo.sort(key=lambda e: -float(min(ctx.D[st.starts[0], ctx.A[2 * e]], ctx.D[st.starts[0], ctx.B[2 * e]])))
    for e in todo:
        cur_max = max(st.L)
        best = None
        for t in range(len(st.seqs)):
            cost, enc = _insertion(ctx, st.seqs[t], st.starts[t], st.end, np.array([e]))
            cand = (max(cur_max, st.L[t] + float(cost[0])), float(cost[0]) + rng.random() * 1e-6, t, int(enc[0]))
            if best is None or cand[:2] < best[:2]:
                best = cand
        _, _, t, enc = best
        code, pos = divmod(enc, len(st.seqs[t]) + 1)
        st.seqs[t].insert(pos, code)
        st.L[t] = seq_cost(ctx, st.seqs[t], st.starts[t], st.end)
    for i in range(len(st.seqs)):
        st.repolish(i)


def split_giant(ctx: _Ctx, giant: Sequence[int], k: int, s: int, t: int) -> list[list[int]]:
    """Cut a single service sequence into at most k consecutive pieces minimising the longest tour."""
    n = len(giant)
    if n == 0:
        return [[] for _ in range(k)]
    D, A, B, C = ctx.D, ctx.A, ctx.B, ctx.C
    g = np.asarray(giant, dtype=np.int64)
    a, b, c = A[g], B[g], C[g]
    dh = np.concatenate(([0.0], D[b[:-1], a[1:]]))
    W = np.cumsum(c + dh)  # W[j]: serving 0..j from the start of 0
    # cost[i, j] of a tour serving i..j
    Wi = np.concatenate(([0.0], W[:-1]))
    inner = W[None, :] - Wi[:, None] - dh[:, None]
    cost = D[s, a][:, None] + inner + D[b, t][None, :]
    cost = np.where(np.triu(np.ones((n, n), dtype=bool)), cost, np.inf)
    # f[j]: best max over pieces covering 0..j-1
    f = np.full(n + 1, np.inf)
    f[0] = 0.0
    cut = np.zeros((k + 1, n + 1), dtype=np.int64)
    for level in range(1, k + 1):
        nf = np.full(n + 1, np.inf)
        nf[0] = 0.0
        for j in range(1, n + 1):
            vals = np.maximum(f[:j], cost[:j, j - 1])
            i = int(np.argmin(vals))
            nf[j] = vals[i]
            cut[level, j] = i
        f = nf
    pieces = []
    j = n
    for level in range(k, 0, -1):
        if j == 0:
            pieces.append([])
            continue
        i = int(cut[level, j])
        pieces.append(list(giant[i:j]))
        j = i
    pieces.reverse()
    return pieces


def improve_plan(
    net,
    sp,
    groups: Sequence[Sequence[int]],
    tours: Sequence[Tour],
    depot: int,
    *,
    seed: int = 0,
    iterations: int | None = None,
    time_budget: float | None = None,
    clock: Callable[[], float] | None = None,
) -> tuple[list[list[int]], list[Tour]]:
    """Balance a plan whose robots all start and end at ``depot``; never worse than the input.

    Returns the groups in service order and their tours.
    """
    ctx = _Ctx(net, sp)
    k = len(groups)
    starts = [depot] * k
    init = _State(ctx, [_codes_of_tour(tr, g, net) for tr, g in zip(tours, groups)], starts, depot)
    input_key = (max(t.length for t in tours), sum(t.length for t in tours))
    for i in range(k):
        init.repolish(i)
    _descent(init)
    best = init.copy()
    all_req = [e for g in groups for e in g]
    if k > 1 and len(all_req) > 1:
        giant = polish_seq(ctx, _orient(ctx, all_req, depot, depot), depot, depot)
        other = _State(ctx, split_giant(ctx, giant, k, depot, depot), starts, depot)
        for i in range(k):
            other.repolish(i)
        _descent(other)
        if _better(other.key(), best.key()):
            best = other.copy()
    if k > 1 and len(all_req) > 1:
        from planner.partition import edge_distances

        eids = np.array(sorted(all_req), dtype=np.int64)
        edist = edge_distances(net, sp, eids, eids)
        epos = {int(e): i for i, e in enumerate(eids)}
        rng = random.Random(seed)
        n_iter = iterations if iterations is not None else max(100, min(1000, 20 * len(all_req)))
        t_end = (clock() + time_budget) if (clock and time_budget is not None) else None
        cur = best.copy()
        for it in range(n_iter):
            if t_end is not None and clock() > t_end:
                break
            cand = cur.copy()
            _ruin_recreate(cand, rng, edist, epos, eids)
            _descent(cand)
            ck, bk = cand.key(), best.key()
            if _better(ck, bk):
                best = cand.copy()
            if _better(ck, cur.key()) or ck[0] <= bk[0] * 1.02 + _EPS:
                cur = cand
            if it % 50 == 49:
                cur = best.copy()
    out_groups = [[x >> 1 for x in q] for q in best.seqs]
    from planner.krpp import route

    out_tours = [route(net, sp, g, depot, depot) for g in out_groups]
    out_key = (max(t.length for t in out_tours), sum(t.length for t in out_tours))
    if _better(input_key, out_key):  # never worse than the paper plan
        return [list(g) for g in groups], list(tours)
    return out_groups, out_tours


def improve(net, sp, groups: Sequence[Sequence[int]], starts: Sequence[int], end: int, **kwargs) -> list[list[int]]:
    """Balance phase on groups alone (robots may start at different vertices).

    Returns new groups, in service order, whose routed tours have a maximum no
    longer than the input groups' (route() of each returned group reproduces it).
    """
    from planner.krpp import route

    ctx = _Ctx(net, sp)
    tours = [route(net, sp, g, s, end) for g, s in zip(groups, starts)]
    st = _State(ctx, [_codes_of_tour(tr, g, net) for tr, g in zip(tours, groups)], list(starts), end)
    input_key = (max(t.length for t in tours), sum(t.length for t in tours))
    _descent(st)
    out = [[x >> 1 for x in q] for q in st.seqs]
    new_tours = [route(net, sp, g, s, end) for g, s in zip(out, starts)]
    if _better(input_key, (max(t.length for t in new_tours), sum(t.length for t in new_tours))):
        return [_order(tr, g) for tr, g in zip(tours, groups)]
    return out


def _order(tour: Tour, group: Sequence[int]) -> list[int]:
    need = set(group)
    out = []
    for s in tour.steps:
        if s.edge in need:
            need.discard(s.edge)
            out.append(s.edge)
    return out + [e for e in group if e in need]
