"""The planner's error hierarchy: bad input raises one of these, with a message
that names what is wrong (file, object id, field).  Expected operational
outcomes (a robot cannot reach an edge, every robot is lost) are values in the
results instead, never exceptions.
"""

__all__ = ["PlannerError", "MissionError", "InstanceError", "EventError"]


class PlannerError(Exception):
    """Base of every bad-input error the planner raises."""


class MissionError(PlannerError):
    """A mission file (or an object file) is unreadable or invalid."""


class InstanceError(PlannerError):
    """An arc-routing benchmark instance (CARPLIB format) is malformed."""


class EventError(PlannerError):
    """A mission event (failure, new object, ...) is inconsistent with the mission."""
