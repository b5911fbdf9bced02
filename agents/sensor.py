"""The simulated robot's object sensor (``--world``): each stretch driven is looked at with
``planner.discovery``; an object of the world the agent's graph does not hold becomes a
``Detection``, sent once (beyond the paper: Williams & Burdick ICRA 2006, Section VII)."""

from __future__ import annotations

from collections.abc import Sequence

from executive.messages import Detection
from planner.discovery import outline, sightings
from planner.schema import SiteObject

__all__ = ["WorldSensor"]


class WorldSensor:
    """Ground truth of the simulation: the objects of a world file."""

    def __init__(self, world: Sequence[SiteObject]) -> None:
        self.world = list(world)
        self.reported: set[str] = set()

    def observe(self, robot: str, path: Sequence[tuple[float, float]], known: Sequence[SiteObject], r_max: float) -> list[Detection]:
        """Detections of the world objects first seen from ``path`` (not in ``known``, not reported before)."""
        if r_max <= 0:
            return []
        held = {o.id for o in known}
        unknown = [o for o in self.world if o.id not in held and o.id not in self.reported]
        if not unknown:
            return []
        by_id = {o.id: o for o in unknown}
        # what blocks the view: the objects held, and those reported but not in the graph yet
        others = list(known) + [o for o in self.world if o.id in self.reported and o.id not in held]
        out = []
        for oid, (x, y), _s in sightings(path, unknown, others, r_max):
            self.reported.add(oid)
            out.append(Detection(robot=robot, object_id=oid, outline=outline(by_id[oid]), x=x, y=y))
        return out
