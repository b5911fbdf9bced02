"""The named candidate sets of the cover graph (issue 10: the routing chooses among alternative covers).

Kept apart from ``planner.cover`` (scipy) and ``planner.graph`` (shapely) so that the
mission core, which records the chosen name, imports none of them.
"""

from __future__ import annotations

from typing import Literal, NamedTuple

__all__ = ["COVER_VARIANTS", "CoverName", "CoverVariant"]

CoverName = Literal["standard", "no-bridges", "fine", "coarse"]
"""A named set of the cover graph's candidates (``COVER_VARIANTS``); ``planner.cover_choice`` plans on each."""


class CoverVariant(NamedTuple):
    """Candidates of the cover graph (``planner.cover.CoverCandidates``): S_min curves cut about every
    ``piece`` r_min of arc length, and the outer common tangents of close pairs if ``bridges``."""

    piece: float
    bridges: bool


COVER_VARIANTS: dict[str, CoverVariant] = {
    "standard": CoverVariant(2.0, True),
    "no-bridges": CoverVariant(2.0, False),
    "fine": CoverVariant(1.0, True),
    "coarse": CoverVariant(3.0, True),
}
"""The alternative covers (issue 10, "let the routing choose among alternative covers"), ``standard``
first: the cover graph's default candidates.  Each is the exact minimum-length cover of its own
candidate set, and none is shorter to route everywhere (benchmarks/baselines.py, the shipped
missions and 20 seeded dense fields at k = 3: each of the other three gives the shortest longest
tour on some of them, by up to 6%), so the routing chooses (``planner.cover_choice``)."""
