"""Are two checkouts' inspection graphs the same?  ``graph_digest`` of every graph, for each checkout.

A change meant to make the graph construction faster (Section III; ``planner.graph``,
``planner.cover``) must leave every graph as it was, or say which it changed.  This prints
``planner.mission_core.graph_digest`` (the sha256 the agents check) of the shipped missions and
of seeded random fields, for the paper's graph and for each cover of ``COVER_VARIANTS`` built
alone (``build_graph``) and, where the checkout has it, together (``MissionGraphs``, which must
give the same graphs: a mismatch is reported and the exit code is 1).

    python benchmarks/graph_digests.py --out new.json                       # this checkout
    git worktree add /tmp/old REV
    python benchmarks/graph_digests.py --root /tmp/old --out old.json       # another one
    python benchmarks/graph_digests.py --compare old.json new.json          # exit 1 when they differ

``--root`` goes first on ``sys.path``, and every planner module is checked to come from it: with
an editable install, importing a package of the same name from elsewhere first (``tests/planner``
shadowing ``planner``) makes Python take the submodules from the installed checkout instead, and
two runs would compare one checkout with itself.  Each field is made by ``tests.common.
random_mission`` of the checkout measured, from fixed seeds, with 2-30 objects and four sensor
bands, half of them tight (gaps just above 2 r_min).
"""

from __future__ import annotations

import argparse
import json
import random
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]

BANDS = ((5.0, 25.0), (5.0, 8.0), (2.0, 30.0), (5.0, 50.0))
"""(r_min, r_max) of the random fields, in turn."""


def _import_from(root: Path):
    sys.path.insert(0, str(root))
    import planner.cover
    import planner.coverage
    import planner.graph
    import planner.mission
    import planner.mission_core
    import tests.common

    for module in (planner.cover, planner.coverage, planner.graph, planner.mission, planner.mission_core, tests.common):
        if not Path(module.__file__).resolve().is_relative_to(root):
            raise SystemExit(f"error: {module.__name__} was imported from {module.__file__}, not from {root}")
    return planner, tests.common


def digests(root: Path, fields: int) -> tuple[dict[str, str], list[str]]:
    """(case:graph -> digest, mismatches between the covers built alone and together)."""
    planner, common = _import_from(root)
    from planner.cover_variants import COVER_VARIANTS
    from planner.graph import build_graph
    from planner.mission import load, mission_files
    from planner.mission_core import graph_digest

    families = getattr(planner.graph, "MissionGraphs", None)
    cases = [(p.stem, load(p)) for p in mission_files(root / "missions")]
    for seed in range(fields):
        r_min, r_max = BANDS[seed % len(BANDS)]
        m = common.random_mission(random.Random(20261224 + seed), 2 + seed % 29, tight=seed % 2 == 0, r_min=r_min, r_max=r_max)
        cases.append((f"field-{seed}", m))
    out: dict[str, str] = {}
    mismatches: list[str] = []
    for name, m in cases:
        out[f"{name}:paper"] = graph_digest(build_graph(m, graph="paper"))
        for cover in COVER_VARIANTS:
            out[f"{name}:{cover}"] = graph_digest(build_graph(m, cover=cover))
        if families is not None:
            together = families(m, tuple(COVER_VARIANTS))
            for cover in COVER_VARIANTS:
                if graph_digest(together.build(cover)[0]) != out[f"{name}:{cover}"]:
                    mismatches.append(f"{name}:{cover}")
    return out, mismatches


def compare(a: dict[str, str], b: dict[str, str]) -> list[str]:
    """Lines naming every graph that differs or is in one file only."""
    lines = [f"differs: {k}" for k in sorted(a.keys() & b.keys()) if a[k] != b[k]]
    lines += [f"only in the first: {k}" for k in sorted(a.keys() - b.keys())]
    lines += [f"only in the second: {k}" for k in sorted(b.keys() - a.keys())]
    return lines


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--root", type=Path, default=HERE, help="the checkout to measure (default: this one)")
    ap.add_argument("--fields", type=int, default=60, help="seeded random fields besides the shipped missions")
    ap.add_argument("--out", type=Path, help="write the digests here as JSON (default: stdout)")
    ap.add_argument("--compare", nargs=2, type=Path, metavar=("A", "B"), help="compare two files written by --out")
    args = ap.parse_args()
    if args.compare:
        a, b = (json.loads(p.read_text()) for p in args.compare)
        lines = compare(a, b)
        print("\n".join(lines) if lines else f"the same {len(a)} graphs")
        return 1 if lines else 0
    out, mismatches = digests(args.root.resolve(), args.fields)
    text = json.dumps(out, indent=0, sort_keys=True)
    if args.out:
        args.out.write_text(text + "\n")
        print(f"{len(out)} graphs of {args.root} written to {args.out}", file=sys.stderr)
    else:
        print(text)
    for k in mismatches:
        print(f"MissionGraphs differs from build_graph: {k}", file=sys.stderr)
    return 1 if mismatches else 0


if __name__ == "__main__":
    sys.exit(main())
