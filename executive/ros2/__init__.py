"""ROS 2 users see and command the mission, in the rmw_zenoh wire format, without a ROS 2 install.

:mod:`~executive.ros2.wire` holds the rmw_zenoh rules, :mod:`~executive.ros2.types`
the messages (rosbags), :mod:`~executive.ros2.node` a node over a Zenoh session,
:mod:`~executive.ros2.bridge` what the agent and supervisor show,
:mod:`~executive.ros2.record` the MCAP ``ros2`` channels of the recorder.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

__all__ = ["Ros2Options", "default_domain"]


def default_domain() -> int:
    """``ROS_DOMAIN_ID`` when set (and an integer), else 0."""
    try:
        return int(os.environ.get("ROS_DOMAIN_ID", "0") or 0)
    except ValueError:
        return 0


@dataclass(frozen=True)
class Ros2Options:
    """``--ros-domain`` and ``--ros2-connect`` (None: the ROS 2 side uses the process's mission session)."""

    domain: int = 0
    connect: str | None = None
