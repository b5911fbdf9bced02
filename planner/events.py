"""Mission events for plan revision (Section V of Williams & Burdick, ICRA 2006):
robots failing or being retasked, robots joining, objects ignored or added.

This module holds the event value and pure parsers for the command-line
spelling (``R@T``, ``ID,ID@T``, ``FILE@T``; T a fraction of the planned
makespan in [0, 1] or absolute seconds with an ``s`` suffix).  Reading object
files is IO and stays in the CLI.
"""

from __future__ import annotations

import math
from typing import Literal

import msgspec

from planner.errors import EventError
from planner.mission import SiteObject

__all__ = ["EventKind", "Event", "parse_time", "split_at", "parse_ids"]

EventKind = Literal["fail", "retask", "add_robot", "ignore", "add_object"]


class Event(msgspec.Struct, frozen=True):
    """One event at absolute time ``t`` (seconds from the mission start).

    ``robot``: the robot failing or retasked (fail, retask).  ``ids``: the
    objects to ignore (ignore).  ``objects``: the objects to add (add_object),
    ``source`` names where they came from in messages.
    """

    t: float
    kind: EventKind
    robot: str | None = None
    ids: tuple[str, ...] = ()
    objects: tuple[SiteObject, ...] = ()
    source: str = ""


def parse_time(text: str, makespan: float, flag: str = "event") -> float:
    """Absolute seconds of an event time: ``0.4`` is 40% of ``makespan``, ``40s`` is 40 seconds.

    Raises
    ------
    EventError
        On a malformed time, a fraction outside [0, 1], or negative seconds.
    """
    raw = text.strip()
    seconds = raw.lower().endswith("s")
    num = raw[:-1] if seconds else raw
    try:
        value = float(num)
    except ValueError:
        raise EventError(f"{flag}: time {text!r} is not a number (use a fraction in [0, 1] or seconds like 40s)") from None
    if not math.isfinite(value):
        raise EventError(f"{flag}: time {text!r} is not finite")
    if seconds:
        if value < 0:
            raise EventError(f"{flag}: time {text!r} is negative")
        return value
    if not 0.0 <= value <= 1.0:
        raise EventError(f"{flag}: time {text!r} is outside [0, 1]; a fraction of the planned makespan, or add 's' for seconds")
    return value * makespan


def split_at(value: str, flag: str) -> tuple[str, str]:
    """Split ``WHAT@T`` at its last ``@``; both parts must be non-empty."""
    what, sep, when = value.rpartition("@")
    if not sep or not what.strip() or not when.strip():
        raise EventError(f"{flag}: {value!r} is malformed; expected WHAT@T, e.g. r2@0.5 or r2@40s")
    return what.strip(), when.strip()


def parse_ids(text: str, flag: str) -> tuple[str, ...]:
    """Comma-separated ids, none empty."""
    ids = tuple(p.strip() for p in text.split(","))
    if not ids or any(not p for p in ids):
        raise EventError(f"{flag}: {text!r} is malformed; expected ID[,ID...]")
    return ids
