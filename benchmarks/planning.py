"""Planning time per phase (Sections III-IV) for every shipped mission at k = 1, 3, 5, 10,
side by side with the Easton & Burdick subdivision graph (``planner.subdivision``).

For each mission, k and method: graph build, shortest paths, partition,
connect, postman, refine, improve and lower bound (ms), the max tour and its
gap to the lower bound; then the subdivision graph's ratios: total time, |V|
and max tour (subdivision / ours).  The paper-like sparse mission at k = 5 is
repeated and its median reported against the targets (graph + paper <= 200 ms,
graph + improved <= 200 ms, issue 10; wall and CPU time), and so is the default ``plan`` (the cover
chosen among ``planner.cover_choice``'s, one graph and plan each), and the time of its graphs built
alone and sharing their common steps (``planner.graph.MissionGraphs``); the largest mission at k = 10 is also run in a fresh
child process to measure its peak memory (target <= 30 s and <= 2 GB).

    python benchmarks/planning.py [--missions sparse,dense] [--ks 1,3,5,10] [--repeats 5]

Scale rows (issue 10): generated fields like a port or tank farm (r_min 3,
r_max 15, mixed objects of about 12 m, 1,000 objects on a 2.6 km square, the
side growing with sqrt(objects)), each in a fresh child process: time of
every phase (load, each graph step, shortest paths, each kRPP phase), wall
and CPU, the peak RSS of the whole run, max tour / lower bound, and the
coverage of the tours by ``planner.coverage`` (checked after the timing).
Targets (issue 10): 300 x 20 <= 15 s; 1,000 x 100 <= 60 s and <= 2 GB; 3,000 x 200 <= 5 min.

    python benchmarks/planning.py --scale 300,1000,3000 [--scale-method improved|paper|none]
                                  [--scale-robots 20,100,200] [--scale-timeout 900]
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # this checkout's planner, not an installed copy

from planner.cover_choice import choose_cover, covers_to_try  # noqa: E402
from planner.graph import MissionGraphs, build_graph  # noqa: E402
from planner.krpp import solve  # noqa: E402
from planner.mission import load, mission_files  # noqa: E402
from planner.network import network_from_graph, shortest_paths  # noqa: E402
from planner.subdivision import subdivision_graph  # noqa: E402

MISSIONS = Path(__file__).resolve().parents[1] / "missions"
PHASES = ("partition", "connect", "postman", "refine", "improve", "lower_bound")


def _prepare(builder, mission):
    t0 = time.perf_counter()
    graph = builder(mission)
    t1 = time.perf_counter()
    net = network_from_graph(graph)
    sp = shortest_paths(net)
    t2 = time.perf_counter()
    return graph, net, sp, (t1 - t0) * 1e3, (t2 - t1) * 1e3


def _run(builder, mission, k: int, method: str) -> dict:
    c0 = time.process_time()
    graph, net, sp, g_ms, sp_ms = _prepare(builder, mission)
    t0 = time.perf_counter()
    plan = solve(net, sp, k, method=method, clock=time.perf_counter)
    total = g_ms + sp_ms + (time.perf_counter() - t0) * 1e3
    cpu = (time.process_time() - c0) * 1e3
    return {
        "cpu": cpu,
        "V": len(graph.vertices), "E": len(graph.edges), "ER": len(net.required),
        "graph": g_ms, "sp": sp_ms, **{p: plan.timings_ms.get(p, 0.0) for p in PHASES},
        "total": total, "max": plan.max_length, "lb": plan.lower_bound, "unreachable": len(plan.unreachable),
    }


def _run_choice(mission, k: int) -> dict:
    """What ``bcov-mission plan`` does by default: graph and plan on each cover, the shortest kept
    (``planner.cover_choice``)."""
    c0, t0 = time.process_time(), time.perf_counter()
    choice = choose_cover(mission, covers_to_try(mission, "improved"), lambda net, sp: solve(net, sp, k))
    return {"total": (time.perf_counter() - t0) * 1e3, "cpu": (time.process_time() - c0) * 1e3,
            "max": choice.plan.max_length, "cover": choice.cover, "covers": len(choice.tried)}


def _memory_probe(path: str, k: int) -> None:
    mission = load(path)
    t0 = time.perf_counter()
    r = _run(build_graph, mission, k, "improved")
    wall = time.perf_counter() - t0
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print(json.dumps({"wall_s": wall, "peak_rss_mb": peak_mb, "max": r["max"], "lb": r["lb"]}))


SCALE_SIDE_1000 = 2600.0
"""Site side (m) of the 1,000-object field; other sizes keep its density."""


def _generator():
    spec = importlib.util.spec_from_file_location("generate_field", MISSIONS / "generate_field.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def scale_field(n_objects: int, robots: int, seed: int = 1) -> str:
    """The TOML text of the generated n-object field (``missions/generate_field.py``)."""
    gen = _generator()
    side = SCALE_SIDE_1000 * math.sqrt(n_objects / 1000.0)
    objects = gen.generate(seed, n_objects, 3.0, 15.0, side)
    return gen.to_toml(f"field-{n_objects}", objects, 3.0, 15.0, robots, 2.0, f"scale field, seed {seed}, side {side:.0f} m")


def _cpu() -> float:
    """CPU seconds of this process so far (user + system, all threads): on the shared machine
    the wall clock also counts the time spent waiting for a core."""
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _scale_probe(n_objects: int, robots: int, method: str) -> None:
    from planner.coverage import coverage
    from planner.graph import build_graph_timed
    from planner.mission import loads
    from planner.tour import tour_waypoints

    text = scale_field(n_objects, robots)
    row: dict = {"objects": n_objects, "robots": robots}
    c0, t0 = _cpu(), time.perf_counter()
    mission = loads(text, f"<field-{n_objects}>")
    t1 = time.perf_counter()
    graph, steps = build_graph_timed(mission, time.perf_counter)
    t2, c2 = time.perf_counter(), _cpu()
    net = network_from_graph(graph)
    sp = shortest_paths(net)
    t3, c3 = time.perf_counter(), _cpu()
    row.update(V=len(graph.vertices), E=len(graph.edges), ER=len(net.required), load=t1 - t0, graph=t2 - t1,
               steps=steps, sp=t3 - t2, stretch=sp.stretch, cpu_graph=c2 - c0, cpu_sp=c3 - c2)
    if method != "none":
        plan = solve(net, sp, robots, method=method, clock=time.perf_counter)
        t4, c4 = time.perf_counter(), _cpu()
        row.update(plan=t4 - t3, cpu_plan=c4 - c3, phases={k: v / 1e3 for k, v in plan.timings_ms.items()},
                   max=plan.max_length, lb=plan.lower_bound, unreachable=len(plan.unreachable))
        row["wall"], row["cpu"] = t4 - t0, c4 - c0  # the `plan` figure: load, graph, shortest paths, kRPP
        report = coverage(mission.objects, mission.sensor, [tour_waypoints(graph, t) for t in plan.tours if t.steps])
        row.update(coverage_pct=report.overall_pct, intrusions=len(report.intrusions), check=time.perf_counter() - t4)
    else:
        row["wall"], row["cpu"] = t3 - t0, c3 - c0
    row["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print(json.dumps(row))


def _scale_rows(sizes: list[int], robots: list[int], method: str, timeout: float) -> None:
    print(f"scale rows: generated fields (r_min 3, r_max 15, {SCALE_SIDE_1000:.0f} m square at 1,000 objects), "
          f"method {method}, one fresh process each; times in s (wall; cpu = user + system of the process)")
    for n, k in zip(sizes, robots):
        try:
            out = subprocess.run([sys.executable, __file__, "--scale-probe", str(n), str(k), method],
                                 capture_output=True, text=True, check=True, timeout=timeout)
        except subprocess.TimeoutExpired:
            print(f"{n:5d} objects, k = {k}: not finished within {timeout:.0f} s")
            continue
        except subprocess.CalledProcessError as exc:
            print(f"{n:5d} objects, k = {k}: failed: {(exc.stderr or '').strip().splitlines()[-1:]}")
            continue
        r = json.loads(out.stdout.strip().splitlines()[-1])
        slow = sorted(r["steps"].items(), key=lambda kv: -kv[1])[:4]
        line = (f"{n:5d} objects, k = {k:3d}: |V| {r['V']}, |E| {r['E']}, |E_R| {r['ER']} | load {r['load']:.2f}, "
                f"graph {r['graph']:.2f} (" + ", ".join(f"{name} {t:.2f}" for name, t in slow) + f"; cpu {r['cpu_graph']:.1f}), "
                f"shortest paths {r['sp']:.2f} (cpu {r['cpu_sp']:.1f}, stretch {r['stretch']:g})")
        if "plan" in r:
            gap = 100.0 * (r["max"] - r["lb"]) / r["lb"] if r["lb"] else float("nan")
            line += (f", kRPP {r['plan']:.2f} (" + ", ".join(f"{name} {t:.2f}" for name, t in r["phases"].items())
                     + f"; cpu {r['cpu_plan']:.1f}), max/lb {r['max'] / r['lb'] if r['lb'] else float('nan'):.3f} "
                     f"(gap {gap:.1f}%), coverage {r['coverage_pct']:.3f}% by planner.coverage, "
                     f"{r['intrusions']} intrusions, {r['unreachable']} unreachable")
        line += f" | total wall {r['wall']:.1f}, cpu {r['cpu']:.1f}, peak RSS {r['peak_rss_mb']:.0f} MB"
        print(line, flush=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--missions", default="", help="comma-separated mission names (default: all shipped)")
    ap.add_argument("--ks", default="1,3,5,10")
    ap.add_argument("--repeats", type=int, default=5, help="repeats of sparse k=5 for the medians")
    ap.add_argument("--no-subdivision", action="store_true")
    ap.add_argument("--memory-probe", nargs=2, metavar=("MISSION", "K"), help=argparse.SUPPRESS)
    ap.add_argument("--scale", default="", help="only the scale rows, for these object counts (e.g. 300,1000,3000)")
    ap.add_argument("--scale-robots", default="", help="robots per scale row (default: objects/10, at most 200)")
    ap.add_argument("--scale-method", default="improved", choices=("paper", "improved", "none"))
    ap.add_argument("--scale-timeout", type=float, default=900.0, help="seconds per scale row")
    ap.add_argument("--scale-probe", nargs=3, metavar=("N", "K", "METHOD"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.memory_probe:
        _memory_probe(args.memory_probe[0], int(args.memory_probe[1]))
        return 0
    if args.scale_probe:
        _scale_probe(int(args.scale_probe[0]), int(args.scale_probe[1]), args.scale_probe[2])
        return 0
    if args.scale:
        sizes = [int(x) for x in args.scale.split(",")]
        robots = ([int(x) for x in args.scale_robots.split(",")] if args.scale_robots
                  else [max(1, min(200, n // 10 if n >= 1000 else n // 15)) for n in sizes])
        _scale_rows(sizes, robots, args.scale_method, args.scale_timeout)
        return 0
    ks = [int(x) for x in args.ks.split(",")]
    paths = mission_files(MISSIONS)
    if args.missions:
        paths = [MISSIONS / f"{m}.toml" for m in args.missions.split(",")]
    missions = sorted(((load(p), p) for p in paths), key=lambda mp: len(mp[0].objects))
    cols = ["graph", "sp", *PHASES, "total"]
    hdr = (f"{'mission':10} {'k':>2} {'method':8} {'|V|':>5} {'|E_R|':>5} " + " ".join(f"{c[:8]:>8}" for c in cols)
           + f" {'max':>8} {'gap%':>6} | {'sub t×':>6} {'sub V×':>6} {'sub max×':>8}")
    print("times in ms; 'sub' columns: Easton & Burdick subdivision graph / ours (same k, method)")
    print(hdr)
    print("-" * len(hdr))
    for mission, path in missions:
        for k in ks:
            for method in ("paper", "improved"):
                r = _run(build_graph, mission, k, method)
                sub = "" if args.no_subdivision else _sub_cols(mission, k, method, r)
                gap = 100.0 * (r["max"] - r["lb"]) / r["lb"] if r["lb"] else float("nan")
                print(f"{mission.name:10} {k:2d} {method:8} {r['V']:5d} {r['ER']:5d} "
                      + " ".join(f"{r[c]:8.1f}" for c in cols) + f" {r['max']:8.1f} {gap:6.1f} | {sub}", flush=True)
    print()
    names = {m.name: (m, p) for m, p in missions}
    if "sparse" in names:
        m, _ = names["sparse"]
        for method, target in (("paper", 200.0), ("improved", 200.0)):  # issue 10: improved too
            runs = [_run(build_graph, m, 5, method) for _ in range(args.repeats)]
            totals = [r["total"] for r in runs]
            med, cpu = statistics.median(totals), statistics.median(r["cpu"] for r in runs)
            # CPU time (process_time) as well: on a shared machine the wall clock includes waiting for a core
            print(f"sparse k=5 graph+{method}: median {med:.0f} ms wall over {len(totals)} runs "
                  f"(min {min(totals):.0f}, max {max(totals):.0f}), median {cpu:.0f} ms CPU, max tour "
                  f"{runs[0]['max']:.2f}; target <= {target:.0f} ms: {'met' if med <= target else 'NOT met'}")
        runs = [_run_choice(m, 5) for _ in range(args.repeats)]
        totals = [r["total"] for r in runs]
        med, cpu = statistics.median(totals), statistics.median(r["cpu"] for r in runs)
        print(f"sparse k=5 plan (default: {runs[0]['covers']} covers tried, {runs[0]['cover']} kept): median {med:.0f} ms wall "
              f"(min {min(totals):.0f}, max {max(totals):.0f}), median {cpu:.0f} ms CPU, max tour {runs[0]['max']:.2f}; "
              f"target <= 200 ms: {'met' if med <= 200.0 else 'NOT met'}")
        covers = covers_to_try(m, "improved")
        alone, shared = [], []
        for _ in range(args.repeats):  # the graphs the default plan builds: each alone, or sharing their steps
            t0 = time.perf_counter()
            alone_graphs = [build_graph(m, cover=c) for c in covers]
            t1 = time.perf_counter()
            graphs = MissionGraphs(m, covers)
            same = [graphs.build(c)[0] for c in covers] == alone_graphs
            alone.append((t1 - t0) * 1e3)
            shared.append((time.perf_counter() - t1) * 1e3)
        print(f"sparse: the {len(covers)} cover graphs built alone {statistics.median(alone):.0f} ms, sharing their common "
              f"steps {statistics.median(shared):.0f} ms (median wall; the same graphs: {same})")
    largest, lpath = missions[-1]
    out = subprocess.run([sys.executable, __file__, "--memory-probe", str(lpath), "10"], capture_output=True, text=True, check=True)
    probe = json.loads(out.stdout.strip().splitlines()[-1])
    ok = probe["wall_s"] <= 30 and probe["peak_rss_mb"] <= 2048
    print(f"largest mission {largest.name} ({len(largest.objects)} objects) k=10 improved, fresh process: "
          f"{probe['wall_s']:.1f} s wall (load+graph+plan), peak RSS {probe['peak_rss_mb']:.0f} MB, "
          f"max {probe['max']:.0f} (lb {probe['lb']:.0f}); target <= 30 s and <= 2 GB: {'met' if ok else 'NOT met'}")
    return 0


def _sub_cols(mission, k: int, method: str, ours: dict) -> str:
    """Ratios against the subdivision graph; its weeding distance (default 50) is doubled
    until the depot reaches every required edge (a disconnected baseline plans nothing)."""
    weed = 50.0
    while True:
        try:
            s = _run(lambda m: subdivision_graph(m, weed=weed), mission, k, method)
        except Exception as exc:  # the baseline graph may be unusable (report, don't crash)
            return f"subdivision failed: {type(exc).__name__}: {exc}"[:80]
        if not s["unreachable"] or weed >= 1600:
            break
        weed *= 2
    if s["unreachable"]:
        return f"n/a: {s['unreachable']} of {s['ER']} required edges unreachable from the depot (|V| {s['V']})"
    note = "" if weed == 50.0 else f"  (weed {weed:.0f})"
    return f"{s['total'] / ours['total']:6.2f} {s['V'] / ours['V']:6.2f} {s['max'] / ours['max']:8.3f}{note}"


if __name__ == "__main__":
    sys.exit(main())
