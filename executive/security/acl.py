"""The router's access control for one mission (default deny), from the bus contract.

Where it is enforced: the supervisor's session *is* the router, so the rules sit
on the router's faces towards each client.  ``ingress`` filters what a client
sends in (an ``r1`` put on ``bcov/M/robot/r2/...`` is dropped there); ``egress``
filters what the router forwards out (a put reaches a client only if that client
may receive it; a reply reaches a querier only if it may receive replies on that
key).  The router's own in-process session is not filtered.  The key lists come
from :data:`executive.bus.CHANNELS` (:func:`executive.bus.acl_keys`).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from executive.bus import KeySpace, acl_keys
from executive.ros2.acl import ros2_rules

__all__ = ["ROLE_SUPERVISOR", "ROLE_RECORDER", "ROLE_OPERATOR", "ROLES", "access_control"]

ROLE_SUPERVISOR = "supervisor"
ROLE_RECORDER = "recorder"
ROLE_OPERATOR = "operator"
ROLES = (ROLE_SUPERVISOR, ROLE_RECORDER, ROLE_OPERATOR)
"""The non-robot roles (a robot id may not be one of them)."""


def _rule(rule_id: str, flows: list[str], messages: list[str], keys: list[str]) -> dict:
    return {"id": rule_id, "permission": "allow", "flows": flows, "messages": messages, "key_exprs": keys}


def _subject(role: str, tls: bool) -> dict:
    subject: dict[str, Any] = {"id": role, "usernames": [role]}
    if tls:
        # Both must match: the password alone or the certificate alone is not enough.
        subject["cert_common_names"] = [role]
    return subject


def access_control(prefix: str, robots: Iterable[str], *, tls: bool = False) -> dict:
    """The router's ``access_control`` block for one mission (default deny).

    Flows are seen from the router: ``ingress`` is what a client sends in,
    ``egress`` what the router forwards to it (samples, replies, tokens, and
    queries to a client's queryables).  Verified on Zenoh 1.10 (see
    tests/executive/test_security.py):

    * robot ``rN`` may put, delete, declare liveliness tokens and queryables,
      and reply, only under ``PREFIX/robot/rN/**``; it receives its own
      assignment, every robot's pose (proximity, Section IV-B), the
      supervisor's control and status; it may query the graph, its own
      assignment and the status (to confirm a final status with its sender:
      never a command, so a robot cannot pause, replan or abort), and watch the supervisor's liveliness (also by the
      cross-mission discovery key ``bcov/*/supervisor/alive``); it answers
      the supervisor's ``PREFIX/robot/*/state`` queries and a late reader's tour query;
    * only the supervisor may publish assignments or supervisor keys, declare
      queryables there and reply (when it is a client of a separate router;
      the embedded router's own session is not filtered);
    * only the operator may query ``PREFIX/supervisor/command``;
    * the recorder reads everything (and may fetch the graph, every robot's
      assignment and, from the robot, its tour: one started late still logs the
      plan in force) and writes
      nothing; so does the operator role, which the live view uses.
    """
    ks = KeySpace.from_root(prefix)
    shared = acl_keys(ks, "*")
    everything = [ks.all]
    discover_alive = shared["discover_alive"]
    discover_graph = shared["discover_graph"]
    sup_keys = [ks.assign("**"), ks.supervisor("**")]
    rules: list[dict] = []
    subjects: list[dict] = []
    policies: list[dict] = []
    robots = list(robots)
    ros2 = ros2_rules(ks.mission, robots)  # the mission's ROS 2 namespace, for --ros2 (executive/ros2/acl.py)

    def grant(role: str, role_rules: list[dict]) -> None:
        role_rules = [*role_rules, *ros2.get(role, [])]
        rules.extend(role_rules)
        subjects.append(_subject(role, tls))
        policies.append({"id": f"{role}-policy", "rules": [r["id"] for r in role_rules], "subjects": [role]})

    watch = ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query"]
    receive = ["put", "delete", "liveliness_token", "reply"]
    for robot in robots:
        keys = acl_keys(ks, robot)
        own = ks.robot_tree(robot)
        reads = keys["robot_reads"]
        queries = keys["robot_queries"]
        alive = [ks.supervisor_alive, *discover_alive]
        grant(
            robot,
            [
                _rule(f"{robot}-write", ["ingress"],
                      ["put", "delete", "liveliness_token", "declare_queryable", "reply"], [own]),
                _rule(f"{robot}-asked", ["egress"], ["query"], [own, *keys["supervisor_queries"]]),
                # The router tells a client's publisher who listens (write-side
                # filtering); the declarations carry the subscribers' own keys
                # (bcov/M/robot/*/heartbeat, the recorder's bcov/**), which must be
                # *included* in the rule.  Without this a Publisher sends nothing.
                _rule(f"{robot}-listeners", ["egress"], ["declare_subscriber"], ["bcov/**"]),
                _rule(f"{robot}-subscribe", ["ingress"], ["declare_subscriber"], reads),
                _rule(f"{robot}-receive", ["egress"], ["put", "delete"], reads),
                _rule(f"{robot}-query", ["ingress"], ["query"], queries),
                _rule(f"{robot}-replies", ["egress"], ["reply"], queries),
                _rule(f"{robot}-watch-supervisor", ["ingress"],
                      ["declare_liveliness_subscriber", "liveliness_query"], alive),
                _rule(f"{robot}-supervisor-token", ["egress"], ["liveliness_token", "reply"], alive),
            ],
        )
    grant(
        ROLE_SUPERVISOR,
        [
            _rule("supervisor-write", ["ingress"], ["put", "delete", "declare_queryable", "reply"], sup_keys),
            _rule("supervisor-token", ["ingress"], ["liveliness_token"], [ks.supervisor("**")]),
            _rule("supervisor-read", ["ingress"], watch, [*everything, *discover_alive]),
            _rule("supervisor-listeners", ["egress"], ["declare_subscriber"], ["bcov/**"]),
            _rule("supervisor-ask", ["ingress"], ["query"], shared["supervisor_queries"]),
            _rule("supervisor-receive", ["egress"], receive, everything),
            _rule("supervisor-asked", ["egress"], ["query"], [*sup_keys, *discover_graph]),
        ],
    )
    grant(
        ROLE_OPERATOR,
        [
            _rule("operator-query", ["ingress"], ["query"], shared["operator_queries"]),
            _rule("operator-read", ["ingress"], watch, [*everything, "bcov/**", *discover_alive]),
            _rule("operator-receive", ["egress"], receive, [*everything, *discover_graph]),
        ],
    )
    grant(
        ROLE_RECORDER,
        [
            # The recorder subscribes to bcov/**; what reaches it is still only
            # this mission's traffic (egress rule below).
            _rule("recorder-read", ["ingress"], watch, [*everything, "bcov/**", *discover_alive]),
            _rule("recorder-query", ["ingress"], ["query"], shared["recorder_queries"]),
            _rule("recorder-receive", ["egress"], receive, [*everything, *discover_graph]),
        ],
    )
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }
