"""Time the coverage oracle (planner.coverage, Section II) on the shipped missions.

Two inputs per mission: every object's S_min loop (shapely ``buffer(r_min)`` of
its polygon), where each object is inspected by its own loop and by its
neighbours' loops; and the required edges' waypoints of the inspection graph
(``planner.graph.build_graph``), what the tests check.  Prints the median of a
few runs, each cold: the memo of prepared objects is emptied before every run,
so object preparation is in the figure (warm calls, as in plan revision, are
faster).

    python benchmarks/coverage_check.py [--repeat N]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import shapely

import planner.projection
from planner.coverage import coverage, path_intrusions
from planner.mission import load, mission_files
from planner.shapes import shape_of

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    try:
        from planner.graph import build_graph
    except ImportError:  # the graph is another module; the loops alone still measure the oracle
        build_graph = None
    print(f"{'mission':<12} {'paths':<8} {'objects':>7} {'segments':>8} {'coverage %':>10} {'best s':>7} {'median s':>9} {'intrusions s':>12}")
    for path in mission_files(ROOT / "missions"):
        mission = load(path)
        r_min = mission.sensor.r_min
        inputs = {"S_min": [list(shapely.get_coordinates(shape_of(o).buffer(r_min).exterior)) for o in mission.objects]}
        if build_graph is not None:
            graph = build_graph(mission)
            inputs["E_R"] = [list(e.waypoints) for e in graph.edges if e.required]
        for label, paths in inputs.items():
            nseg = sum(len(p) - 1 for p in paths)
            times, itimes = [], []
            report = None
            for _ in range(args.repeat):
                planner.projection.clear_prepared()  # cold: objects prepared inside the timed call
                t0 = time.perf_counter()
                report = coverage(mission.objects, mission.sensor, paths)
                times.append(time.perf_counter() - t0)
                planner.projection.clear_prepared()
                t0 = time.perf_counter()
                path_intrusions(mission.objects, paths)
                itimes.append(time.perf_counter() - t0)
            assert report is not None
            print(
                f"{mission.name:<12} {label:<8} {len(mission.objects):>7} {nseg:>8} {report.overall_pct:>10.4f} "
                f"{min(times):>7.3f} {statistics.median(times):>9.3f} {statistics.median(itimes):>12.3f}"
            )
    sys.stdout.flush()


if __name__ == "__main__":
    main()
