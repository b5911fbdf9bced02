"""The ``--ros2``, ``--ros-domain`` and ``--ros2-connect`` options shared by supervisor, agent, start and record."""

from __future__ import annotations

from typing import Optional

import typer

from executive.cli_common import fail
from executive.ros2 import Ros2Options, default_domain

__all__ = ["ROS2", "ROS_DOMAIN", "ROS2_CONNECT", "options", "child_args"]

ROS2 = typer.Option(False, "--ros2", help="Also show the mission as ROS 2 topics and services (rmw_zenoh wire format).")
ROS_DOMAIN = typer.Option(None, "--ros-domain", help="ROS 2 domain id (default: ROS_DOMAIN_ID, else 0).")
ROS2_CONNECT = typer.Option(None, "--ros2-connect", help="Endpoint of a site's rmw_zenohd to put the ROS 2 side on "
                            "(client mode; default: the mission's own router).")


def options(ros2: bool, domain: Optional[int], connect: Optional[str]) -> Optional[Ros2Options]:
    """The Ros2Options of the flags (None without ``--ros2``); a bad domain exits 2."""
    if not ros2:
        if domain is not None or connect is not None:
            fail("--ros-domain and --ros2-connect need --ros2")
        return None
    d = default_domain() if domain is None else domain
    if not 0 <= d <= 232:
        fail(f"--ros-domain must be 0..232 (got {d})")
    return Ros2Options(domain=d, connect=connect)


def child_args(opts: Optional[Ros2Options]) -> list[str]:
    """The flags that give a child process the same ROS 2 options."""
    if opts is None:
        return []
    return ["--ros2", "--ros-domain", str(opts.domain), *(["--ros2-connect", opts.connect] if opts.connect else [])]
