"""Shared helpers of the kRPP tests (Section IV): seeded random networks and an independent CPP optimum."""

from __future__ import annotations

import itertools
import random

import networkx as nx

from planner.network import make_network


def random_network(seed: int, n: int = 12, extra: int = 10, *, p_req: float = 1.0, max_cost: int = 20,
                   depot: int | None = 0):
    """A connected random multigraph: a random spanning tree plus ``extra`` edges (parallels and
    self-loops allowed), each required with probability ``p_req``; ``depot=None`` picks it at random."""
    rng = random.Random(seed)
    edges = [(i, rng.randrange(i), rng.randint(1, max_cost), rng.random() < p_req) for i in range(1, n)]
    edges += [(rng.randrange(n), rng.randrange(n), rng.randint(1, max_cost), rng.random() < p_req) for _ in range(extra)]
    return make_network(n, edges, rng.randrange(n) if depot is None else depot)


def postman_networkx(net, edges) -> float:
    """Edmonds-Johnson length of the connected multiset ``edges`` (ids), computed independently of the
    planner: its edge sum plus networkx's exact minimum-weight matching of its odd vertices, with
    shortest paths through every edge of ``net``."""
    g = nx.MultiGraph()
    for e in net.edges:
        g.add_edge(e.u, e.v, weight=e.cost)
    deg: dict[int, int] = {}
    for eid in edges:
        e = net.edges[eid]
        for x in (e.u, e.v):
            deg[x] = deg.get(x, 0) + 1
    odd = sorted(v for v, d in deg.items() if d % 2)
    dist = dict(nx.all_pairs_dijkstra_path_length(g))
    h = nx.Graph()
    for a, b in itertools.combinations(odd, 2):
        h.add_edge(a, b, weight=dist[a][b])
    return sum(net.edges[e].cost for e in edges) + sum(dist[a][b] for a, b in nx.min_weight_matching(h))


def cpp_networkx(net) -> float:
    """Chinese-postman optimum over every edge of ``net``, computed independently of the planner."""
    return postman_networkx(net, range(len(net.edges)))


def grid_network(side: int, seed: int = 0, p_req: float = 0.5, depot: int = 0):
    """A side x side street grid with random integer costs; each street required with probability p_req
    (CARP-like, for the granular neighbourhoods and the giant-tour split beyond 200 required edges)."""
    rng = random.Random(seed)
    edges = []
    for y in range(side):
        for x in range(side):
            v = y * side + x
            if x + 1 < side:
                edges.append((v, v + 1, rng.randint(1, 9), rng.random() < p_req))
            if y + 1 < side:
                edges.append((v, v + side, rng.randint(1, 9), rng.random() < p_req))
    return make_network(side * side, edges, depot)
