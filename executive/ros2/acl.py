"""The router's access-control rules for a mission's ROS 2 namespace (``--secure --ros2``).

Added to :func:`executive.security.acl.access_control` (default deny) for the same
roles: robot ``rN`` publishes only its own ``/bcov/<m>/rN/...`` topics and ``/tf``
and declares graph tokens only for its own node; the supervisor publishes the
mission's topics and answers its services; only the operator may call the services
(and sees everything, as a ROS 2 user would); the recorder only subscribes.  The
domain id is any one chunk (``*``).  ``@``-chunks (``@adv`` of advanced publishers
and subscribers: caches, heartbeats, late-publisher detection) are not matched by
``**``, so every key list carries them explicitly.
"""

from __future__ import annotations

from collections.abc import Iterable

from executive.ros2 import wire

__all__ = ["ros2_rules"]


def _adv(keys: list[str]) -> list[str]:
    return [*keys, *(f"{k}/@adv/**" for k in keys)]


def _rule(rule_id: str, flows: list[str], messages: list[str], keys: list[str]) -> dict:
    return {"id": rule_id, "permission": "allow", "flows": flows, "messages": messages, "key_exprs": keys}


def ros2_rules(mission_slug: str, robots: Iterable[str]) -> dict[str, list[dict]]:
    """Rules per role (``supervisor``, ``operator``, ``recorder``, each robot id)."""
    m = wire.ros_name(mission_slug)
    ns = f"*/bcov/{m}"
    tf = ["*/tf/**"]
    mission_keys = _adv([f"{ns}/**", *tf])

    def tokens(node: str) -> list[str]:
        t = f"@ros2_lv/*/*/*/*/*/%/%bcov%{m}/{node}"
        return [t, f"{t}/**"]

    write = ["put", "delete", "declare_queryable", "reply", "liveliness_token"]
    listeners = _rule("", ["egress"], ["declare_subscriber"], _adv(["*/**"]))
    out: dict[str, list[dict]] = {}
    for robot in robots:
        rr = wire.ros_name(robot)
        own = _adv([f"{ns}/{rr}/**", *tf])
        out[robot] = [
            _rule(f"{robot}-ros2-write", ["ingress"], write, own),
            _rule(f"{robot}-ros2-tokens", ["ingress"], ["liveliness_token"], tokens(rr)),
            _rule(f"{robot}-ros2-asked", ["egress"], ["query"], own),  # late joiners query its cache
            {**listeners, "id": f"{robot}-ros2-listeners"},
        ]
    out["supervisor"] = [
        _rule("supervisor-ros2-write", ["ingress"], write, mission_keys),
        _rule("supervisor-ros2-tokens", ["ingress"], ["liveliness_token"], tokens("supervisor")),
        _rule("supervisor-ros2-asked", ["egress"], ["query"], mission_keys),
        {**listeners, "id": "supervisor-ros2-listeners"},
    ]
    graph = ["@ros2_lv/**"]
    out["operator"] = [
        _rule("operator-ros2-ask", ["ingress"],
              ["declare_subscriber", "query", "declare_liveliness_subscriber", "liveliness_query"], [*mission_keys, *graph]),
        _rule("operator-ros2-tokens", ["ingress"], ["liveliness_token"], [*mission_keys, *graph]),
        _rule("operator-ros2-receive", ["egress"], ["put", "delete", "reply", "liveliness_token"], [*mission_keys, *graph]),
    ]
    out["recorder"] = [
        _rule("recorder-ros2-read", ["ingress"], ["declare_subscriber"], mission_keys),
        _rule("recorder-ros2-receive", ["egress"], ["put", "delete"], mission_keys),
    ]
    return out
