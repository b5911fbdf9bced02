"""Quality of the kRPP heuristic (Section IV) on the MM k-CPP benchmarks.

For every gdb instance and val6A, val7A, val10A, k = 2..10, both methods:
our max tour, our lower bound, Ahr's tabu search (TInf, else T10m), the best
known upper bound, our gap to it, and the time.  Prints the mean gap (headline)
and the gdb k = 2..9 mean for ``improved``.  Every plan is checked (closed
walks at the depot covering every edge) before it is counted.

    python benchmarks/carp.py [--only gdb1,val6A] [--ks 2-10] [--methods improved,paper] [--csv out.csv]
"""

from __future__ import annotations

import argparse
import csv
import statistics
import sys
import time
from pathlib import Path

from planner.carp import load_carp
from planner.krpp import solve
from planner.network import shortest_paths
from planner.tour import tour_problems

SHARED = Path(__file__).resolve().parents[1] / ".." / "shared" / "benchmarks" / "carp"


def _published() -> dict[tuple[str, int], dict[str, str]]:
    with open(SHARED / "published_bounds.csv", newline="") as f:
        return {(r["instance"], int(r["k"])): r for r in csv.DictReader(f)}


def _num(x: str | None) -> float | None:
    try:
        return float(x) if x not in (None, "") else None
    except ValueError:
        return None


def _check(net, plan, name: str, k: int) -> None:
    """Every tour a closed walk at the depot, every edge driven (the numbers are only worth that)."""
    driven = set()
    for t in plan.tours:
        bad = tour_problems(net, t)
        if bad or t.start != net.depot or t.end != net.depot:
            raise SystemExit(f"{name} k={k}: invalid tour: {bad}")
        driven.update(s.edge for s in t.steps)
    if not set(net.required) <= driven:
        raise SystemExit(f"{name} k={k}: required edges not driven: {sorted(set(net.required) - driven)}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default="", help="comma-separated instance names")
    ap.add_argument("--ks", default="2-10")
    ap.add_argument("--methods", default="improved,paper")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--iterations", type=int, default=None)
    ap.add_argument("--csv", default="")
    args = ap.parse_args(argv)
    lo, _, hi = args.ks.partition("-")
    ks = list(range(int(lo), int(hi or lo) + 1))
    methods = args.methods.split(",")
    pub = _published()
    names = [f"gdb{i}" for i in range(1, 24)] + ["val6A", "val7A", "val10A"]
    if args.only:
        names = args.only.split(",")
    rows = []
    hdr = f"{'instance':8} {'k':>2} {'method':8} {'ours':>6} {'lb':>6} {'ahr':>6} {'best':>6} {'gap%':>6} {'ms':>7}"
    print(hdr)
    print("-" * len(hdr))
    for name in names:
        folder = "gdb" if name.startswith("gdb") else "val"
        inst = load_carp(SHARED / folder / f"{name}.dat")
        net = inst.network
        sp = shortest_paths(net)
        for k in ks:
            ref = pub.get((name, k), {})
            ahr = _num(ref.get("ahr_TInf")) or _num(ref.get("ahr_T10m"))
            best = _num(ref.get("best_known_ub"))
            for method in methods:
                t0 = time.perf_counter()
                plan = solve(net, sp, k, method=method, seed=args.seed, iterations=args.iterations)
                ms = (time.perf_counter() - t0) * 1000
                _check(net, plan, name, k)
                gap = 100.0 * (plan.max_length - best) / best if best else None
                rows.append(dict(instance=name, k=k, method=method, ours=plan.max_length, lb=plan.lower_bound,
                                 ahr=ahr, best=best, gap=gap, ms=ms))
                print(f"{name:8} {k:2d} {method:8} {plan.max_length:6.0f} {plan.lower_bound:6.0f} "
                      f"{(ahr if ahr is not None else float('nan')):6.0f} {(best if best is not None else float('nan')):6.0f} "
                      f"{(gap if gap is not None else float('nan')):6.2f} {ms:7.0f}", flush=True)
    print()
    for method in methods:
        gaps = [r["gap"] for r in rows if r["method"] == method and r["gap"] is not None]
        gdb = [r["gap"] for r in rows if r["method"] == method and r["gap"] is not None
               and r["instance"].startswith("gdb") and 2 <= r["k"] <= 9]
        times = [r["ms"] for r in rows if r["method"] == method]
        if gaps:
            print(f"{method:8}: mean gap to best known {statistics.mean(gaps):6.2f}% over {len(gaps)} runs; "
                  f"gdb k=2..9 {statistics.mean(gdb) if gdb else float('nan'):6.2f}% ({len(gdb)} runs); "
                  f"median time {statistics.median(times):.0f} ms, max {max(times):.0f} ms")
            if method == "improved" and gdb:
                mg = statistics.mean(gdb)
                print(f"{'':8}  target: improved within 5% of best known on gdb k=2..9: {'met' if mg <= 5 else 'NOT met'}")
        lbgap = [100.0 * (r["ours"] - r["lb"]) / r["lb"] for r in rows if r["method"] == method and r["lb"]]
        if lbgap:
            print(f"{'':8}  mean gap to our lower bound {statistics.mean(lbgap):6.2f}%")
    if {"improved", "paper"} <= set(methods):
        by = {(r["instance"], r["k"], r["method"]): r["ours"] for r in rows}
        worse = [(n, k) for (n, k, m) in by if m == "improved" and by[(n, k, m)] > by.get((n, k, "paper"), float("inf")) + 1e-9]
        print(f"improved longer than paper: {len(worse)} of {sum(1 for key in by if key[2] == 'improved')} runs"
              + (f" {worse[:10]}" if worse else ""))
    if args.csv:
        with open(args.csv, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
