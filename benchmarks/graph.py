"""Inspection graph (Section III) versus the Easton & Burdick (2005) subdivision graph.

For every shipped mission: |V|, |E|, |E_R| and the median construction time
of ``planner.graph.build_graph``, the subdivision graph's |V| and |E| (step 5,
weeding distance 50 unless given), and the |V| ratio.  Also the median time of
each construction step.  Target: the sparse mission builds in <= 100 ms.

    python benchmarks/graph.py [--runs 7] [--step 5] [--weed 50] [MISSION ...]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

from planner.graph import build_graph, build_graph_timed
from planner.mission import load, mission_files
from planner.subdivision import subdivision_graph

ROOT = Path(__file__).resolve().parent.parent
TARGET_SPARSE_S = 0.100


def _median_time(fn, runs: int) -> float:
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("missions", nargs="*", type=Path)
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--step", type=float, default=5.0)
    ap.add_argument("--weed", type=float, default=50.0)
    args = ap.parse_args(argv)
    paths = args.missions or mission_files(ROOT / "missions")
    head = (
        f"{'mission':<12} {'objs':>4} {'|V|':>5} {'|E|':>7} {'|E_R|':>5} {'ms(med)':>8} "
        f"{'EB |V|':>7} {'EB |E|':>7} {'EB |E_R|':>8} {'EB ms':>7} {'|V| ratio':>9}"
    )
    print(head)
    print("-" * len(head))
    steps: dict[str, dict[str, float]] = {}
    medians: dict[str, float] = {}
    for path in paths:
        m = load(path)
        runs = args.runs if len(m.objects) < 60 else max(3, args.runs // 2)
        g = build_graph(m)
        t = _median_time(lambda: build_graph(m), runs)
        medians[path.stem] = t
        per: dict[str, list[float]] = {}
        for _ in range(runs):
            _, tm = build_graph_timed(m, time.perf_counter)
            for k, v in tm.items():
                per.setdefault(k, []).append(v)
        steps[path.stem] = {k: statistics.median(v) for k, v in per.items()}
        eb = subdivision_graph(m, step=args.step, weed=args.weed)
        t_eb = _median_time(lambda: subdivision_graph(m, step=args.step, weed=args.weed), max(3, runs // 2))
        req = sum(e.required for e in g.edges)
        eb_req = sum(e.required for e in eb.edges)
        print(
            f"{path.stem:<12} {len(m.objects):>4} {len(g.vertices):>5} {len(g.edges):>7} {req:>5} "
            f"{t * 1e3:>8.1f} {len(eb.vertices):>7} {len(eb.edges):>7} {eb_req:>8} {t_eb * 1e3:>7.1f} "
            f"{len(eb.vertices) / len(g.vertices):>9.1f}"
        )
    if "sparse" in medians:
        ok = medians["sparse"] <= TARGET_SPARSE_S
        print(f"\ntarget: sparse builds in <= {TARGET_SPARSE_S * 1e3:.0f} ms median: "
              f"{'PASS' if ok else 'FAIL'} ({medians['sparse'] * 1e3:.1f} ms)")
    print()
    print("median step times (ms):")
    for name, tm in steps.items():
        print(f"  {name:<12} " + ", ".join(f"{k} {v * 1e3:.1f}" for k, v in tm.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
