"""All-pairs shortest paths at site scale (issue 10): exact against the 1 % spanners.

For each shipped mission and each generated field (``benchmarks/planning.py``'s
scale fields), builds the complete graph of Section III (every free vertex
pair), then times the exact all-pairs shortest paths over it and over the
graph's greedy path spanner (``planner.spanner.path_spanner_edges``, required
edges kept; what ``planner.graph`` keeps from ``CONNECT_SPANNER_MIN`` edges
on), with the older two-hop spanner's size for comparison: wall and CPU
seconds, edges kept, and the largest and mean ratio of spanner to exact
distance over all vertex pairs (the proven bound is the stretch).

    python benchmarks/shortest_paths.py [--missions dense,field-120] [--scale 300,1000]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from planning import MISSIONS, scale_field  # noqa: E402

from planner.graph import build_graph  # noqa: E402
from planner.mission import load, loads  # noqa: E402
from planner.network import SPANNER_STRETCH, network_from_graph, shortest_paths  # noqa: E402
from planner.network import make_network  # noqa: E402
from planner.spanner import path_spanner_edges, spanner_edges  # noqa: E402


def _timed(fn):
    w, c = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - w, time.process_time() - c


def _row(name: str, mission, stretch: float) -> None:
    import planner.graph

    saved = planner.graph.CONNECT_SPANNER_MIN
    planner.graph.CONNECT_SPANNER_MIN = 1 << 62  # the complete free-pair graph
    try:
        graph = build_graph(mission)
    finally:
        planner.graph.CONNECT_SPANNER_MIN = saved
    net = network_from_graph(graph)
    u, v, c = net._arrays
    req = np.array([e.required for e in net.edges])
    xy = np.array([(p.x, p.y) for p in graph.vertices])
    path_spanner_edges(3, np.array([0, 1]), np.array([1, 2]), np.array([1.0, 1.0]), stretch, np.zeros((3, 2)))  # compile
    two_hop = int(spanner_edges(net.n_vertices, u, v, c, stretch).sum())
    keep, _, k_cpu = _timed(lambda: path_spanner_edges(net.n_vertices, u, v, c, stretch, xy, req))
    thin = make_network(net.n_vertices, [(e.u, e.v, e.cost, e.required) for e, k in zip(net.edges, keep) if k], net.depot)
    approx, a_wall, a_cpu = _timed(lambda: shortest_paths(thin, stretch=1.0))
    exact, e_wall, e_cpu = _timed(lambda: shortest_paths(net, stretch=1.0))
    d, a = exact.dist, approx.dist
    fin = np.isfinite(d) & (d > 0)
    ratio = a[fin] / d[fin]
    same_inf = bool(np.array_equal(np.isinf(d), np.isinf(a)))
    print(f"{name:>12}: |V| {net.n_vertices:5d}, |E| {len(u):7d}, path spanner keeps {int(keep.sum()):7d} "
          f"({100 * keep.mean():4.1f} %, {k_cpu:.2f} s cpu; two-hop {two_hop}) | exact {e_wall:6.2f} s ({e_cpu:6.2f} cpu), "
          f"over the spanner {a_wall:6.2f} s ({a_cpu:6.2f} cpu) | ratio max {ratio.max():.6f} mean {ratio.mean():.6f}, "
          f"min {ratio.min():.6f}, same unreachable {same_inf}", flush=True)
    assert ratio.min() >= 1 - 1e-12 and ratio.max() <= stretch * (1 + 1e-12) and same_inf, "bound violated"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--missions", default="dense,field-120")
    ap.add_argument("--scale", default="300,1000", help="generated field sizes (objects); '' for none")
    ap.add_argument("--stretch", type=float, default=SPANNER_STRETCH)
    args = ap.parse_args(argv)
    print(f"all-pairs shortest paths, exact vs spanner (stretch {args.stretch}); wall and cpu seconds")
    for name in filter(None, args.missions.split(",")):
        _row(name, load(MISSIONS / f"{name}.toml"), args.stretch)
    for n in filter(None, args.scale.split(",")):
        _row(f"field-{n}", loads(scale_field(int(n), 10), f"<field-{n}>"), args.stretch)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
