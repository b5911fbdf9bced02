"""Time the coverage oracle (planner.coverage, Section II) on the shipped missions.

Paths are every object's S_min loop (shapely ``buffer(r_min)`` of its polygon):
the worst realistic input, since every object is inspected by its own loop and
by its neighbours' loops.  Prints the median of a few runs per mission.

    python benchmarks/coverage.py [--repeat N]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import shapely

from planner.coverage import coverage, path_intrusions
from planner.mission import load
from planner.shapes import shape_of

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    print(f"{'mission':<12} {'objects':>7} {'segments':>8} {'coverage %':>10} {'median s':>9} {'intrusions s':>12}")
    for path in sorted((ROOT / "missions").glob("*.toml")):
        mission = load(path)
        r_min = mission.sensor.r_min
        loops = [list(shapely.get_coordinates(shape_of(o).buffer(r_min).exterior)) for o in mission.objects]
        nseg = sum(len(p) - 1 for p in loops)
        times, itimes = [], []
        report = None
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            report = coverage(mission.objects, mission.sensor, loops)
            times.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            path_intrusions(mission.objects, loops)
            itimes.append(time.perf_counter() - t0)
        assert report is not None
        print(
            f"{mission.name:<12} {len(mission.objects):>7} {nseg:>8} {report.overall_pct:>10.4f} "
            f"{statistics.median(times):>9.3f} {statistics.median(itimes):>12.3f}"
        )
    sys.stdout.flush()


if __name__ == "__main__":
    main()
