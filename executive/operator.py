"""Operator commands: one Zenoh query to the supervisor's command queryable, one Reply."""

from __future__ import annotations

import os
import time
from pathlib import Path

from executive import bus as busmod
from executive.messages import Reply, decode, encode

__all__ = ["OperatorError", "resolve_mission", "send_command", "supervisor_info"]


class OperatorError(Exception):
    """No supervisor answered, or the bus could not be reached."""


def resolve_mission(session, mission: str | None, timeout: float = 2.0) -> str:
    """Mission slug from ``--mission`` (a name or a mission file) or the supervisor's liveliness token."""
    if mission:
        if mission.endswith(".toml") or os.path.exists(mission):
            import tomllib

            try:
                data = tomllib.loads(Path(mission).read_text())
                return busmod.mission_slug(str(data.get("name", Path(mission).stem)))
            except (OSError, tomllib.TOMLDecodeError) as exc:
                raise OperatorError(f"cannot read mission file {mission}: {exc}") from None
        return busmod.mission_slug(mission)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for reply in session.liveliness().get(busmod.ANY_MISSION.supervisor_alive, timeout=min(1.0, timeout)):
            ok = reply.ok
            parsed = busmod.parse_key(str(ok.key_expr)) if ok is not None else None
            if parsed is not None:
                return parsed[0].mission
    raise OperatorError("no supervisor found (no bcov/*/supervisor/alive token); check --connect or give --mission")


def send_command(cmd, *, connect: list[str], mission: str | None = None, zenoh_config: str | None = None, timeout: float = 5.0) -> Reply:
    """Send ``cmd`` (a messages.Command) and return the supervisor's Reply; OperatorError if none came."""
    import zenoh

    from executive.security import explain_open_failure, redact

    try:
        conf = busmod.make_config(mode="client", endpoints=connect, config_file=zenoh_config)
    except Exception as exc:
        raise OperatorError(f"bad Zenoh config {zenoh_config}: {redact(str(exc))}") from None
    try:
        session = zenoh.open(conf)
    except Exception as exc:
        raise OperatorError(explain_open_failure(conf, exc)) from None
    with session:
        slug = resolve_mission(session, mission)
        ks = busmod.KeySpace(slug)
        replies = [r for r, _ in (decode("reply", p) for p in busmod.query(session, ks.command, encode(cmd), timeout=timeout)) if r is not None]
        if replies:
            return max(replies, key=lambda r: r.epoch)  # only the active answers; a deposed one never outranks it
        raise OperatorError(f"no reply from the supervisor of mission {slug!r} on {ks.command} within {timeout:.0f} s")


def supervisor_info(*, connect: list[str], mission: str | None = None, zenoh_config: str | None = None, timeout: float = 1.0) -> dict:
    """``{"pid", "epoch", "role", "standby_pid"}`` of the mission's supervisors (their ``role`` answers):
    the active one of the highest epoch, and the first standby's pid (None without one)."""
    import zenoh

    conf = busmod.make_config(mode="client", endpoints=connect, config_file=zenoh_config)
    with zenoh.open(conf) as session:
        ks = busmod.KeySpace(resolve_mission(session, mission))
        roles = [m for m, _ in (decode("role", p) for p in busmod.query(session, ks.supervisor("role"), timeout=timeout, every=True)) if m is not None]
    active = max((r for r in roles if r.role == "active"), key=lambda r: r.epoch, default=None)
    standby = sorted(r.pid for r in roles if r.role == "standby")
    out = {"pid": active.pid, "epoch": active.epoch, "role": active.role} if active else {"pid": None, "epoch": None, "role": None}
    out["standby_pid"] = standby[0] if standby else None
    return out
