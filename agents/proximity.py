"""Proximity policy (Williams & Burdick ICRA 2006, Section IV-B): within the radius, the robot
with the larger remaining distance goes first (ties: the smaller robot id); the others wait,
each wait bounded so that a stuck peer cannot hold a robot for ever."""

from __future__ import annotations

import math

__all__ = ["MOVING", "goes_first", "ProximityPolicy"]

MOVING = ("driving", "returning", "waiting")
"""Robot states in which a robot takes part in proximity decisions."""


def goes_first(rem_a: float, id_a: str, rem_b: float, id_b: str) -> bool:
    """True when robot a (remaining rem_a) has priority over robot b."""
    if abs(rem_a - rem_b) > 1e-6:
        return rem_a > rem_b
    return id_a < id_b


class ProximityPolicy:
    """Whom robot ``robot_id`` waits for, from its peers' poses (``peers[id] = (Pose, time seen)``)."""

    def __init__(self, robot_id: str) -> None:
        self.robot_id = robot_id
        self.peers: dict = {}
        self.yielding_to: str | None = None
        self.yield_since = 0.0
        self.ignored_peer: str | None = None

    def must_yield(self, now: float, radius: float, position: tuple[float, float], mine: float, max_wait: float) -> bool:
        """True: wait (a nearby moving peer goes first).  ``mine`` is this robot's remaining distance,
        ``max_wait`` the longest wait in seconds after which the peer is ignored until it leaves."""
        if radius <= 0 or not self.peers:
            self.yielding_to = None
            return False
        x, y = position
        near = {}
        for rid, (p, t) in list(self.peers.items()):
            if now - t > 0.5 or p.state not in MOVING:
                continue
            if math.hypot(p.x - x, p.y - y) < radius * (1.2 if rid == self.yielding_to else 1.0):
                near[rid] = p
        if self.ignored_peer is not None and self.ignored_peer not in near:
            self.ignored_peer = None
        if self.yielding_to is not None:
            p = near.get(self.yielding_to)
            if p is None or now - self.yield_since > max_wait:
                if p is not None:
                    self.ignored_peer = self.yielding_to  # waited long enough: go (liveness)
                self.yielding_to = None
            elif p.state == "waiting" and not goes_first(p.remaining, p.robot, mine, self.robot_id):
                self.yielding_to = None  # both waiting: the one that goes first goes
            else:
                return True
        for rid, p in sorted(near.items()):
            if rid == self.ignored_peer or p.state == "waiting":
                continue
            if goes_first(p.remaining, p.robot, mine, self.robot_id):
                self.yielding_to = rid
                self.yield_since = now
                return True
        return False
