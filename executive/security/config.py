"""Zenoh config resolution for the CLI and the processes, and opening sessions.

A command's config is the built-in loopback one, a ``--zenoh-config`` file, or
its role's file from ``--credentials DIR`` (endpoint overrides and copied
credentials handled here).  Errors name the file and never echo a secret.
"""

from __future__ import annotations

import atexit
import json
import shutil
import socket
import tempfile
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from executive.bus import DEFAULT_ENDPOINT
from executive.security.credentials import CredentialsError, check_readable, config_path, json5_text, write_private
from executive.security.redact import redact

__all__ = [
    "SessionOpenError",
    "load_config_file",
    "config_dict_for",
    "config_for",
    "role_user",
    "zenoh_config_file",
    "loadable_config_file",
    "resolve_zenoh_config",
    "open_session",
    "explain_open_failure",
]

_PATH_KEYS = (
    ("transport", "auth", "usrpwd", "dictionary_file"),
    ("transport", "link", "tls", "root_ca_certificate"),
    ("transport", "link", "tls", "listen_certificate"),
    ("transport", "link", "tls", "listen_private_key"),
    ("transport", "link", "tls", "connect_certificate"),
    ("transport", "link", "tls", "connect_private_key"),
)


class SessionOpenError(RuntimeError):
    """A Zenoh session could not be opened; the message is safe to print (no secrets)."""


def _parse_config_text(text: str, path: Path) -> dict:
    try:
        import zenoh

        return json.loads(str(zenoh.Config.from_json5(text)))
    except Exception as exc:  # zenoh raises its own error type with a message
        # Never echo the text: it holds the password.
        raise CredentialsError(f"config {path} is not a valid Zenoh JSON5 config: {redact(str(exc))}") from None


def _relocate(config: dict, directory: Path) -> dict:
    """Make the config's file paths absolute: a relative path (what ``generate``
    writes) is relative to ``directory``, the config file's own folder, so a
    copied folder works anywhere; a recorded absolute path that is gone is looked
    for by name in ``directory`` (credentials from before relative paths)."""
    for keys in _PATH_KEYS:
        node: Any = config
        for k in keys[:-1]:
            node = node.get(k) if isinstance(node, dict) else None
        if not isinstance(node, dict) or not isinstance(node.get(keys[-1]), str):
            continue
        recorded = Path(node[keys[-1]]).expanduser()
        if not recorded.is_absolute():
            recorded = directory / recorded
        elif not recorded.exists() and (directory / recorded.name).exists():
            recorded = directory / recorded.name
        node[keys[-1]] = str(recorded.resolve())
        check_readable(Path(node[keys[-1]]), f"file {keys[-1]} of the config")
    return config


def load_config_file(path: Path | str) -> dict:
    """A Zenoh JSON5 config file as a plain dict (full Zenoh schema), with its
    credential file paths relocated next to it if needed.  Clear errors, no secrets."""
    path = Path(path).expanduser()
    check_readable(path, "Zenoh config")
    try:
        text = path.read_text()
    except OSError as exc:
        raise CredentialsError(f"Zenoh config {path} is unreadable: {exc.strerror}") from None
    return _relocate(_parse_config_text(text, path), path.resolve().parent)


def config_dict_for(
    role: str,
    directory: Path | str,
    *,
    listen: Iterable[str] | None = None,
    connect: Iterable[str] | None = None,
) -> dict:
    """The config of ``role`` as a dict, with optional endpoint overrides."""
    config = load_config_file(config_path(role, directory))
    if listen is not None:
        config.setdefault("listen", {})["endpoints"] = list(listen)
    if connect is not None:
        config.setdefault("connect", {})["endpoints"] = list(connect)
    return config


def config_for(
    role: str,
    directory: Path | str,
    *,
    listen: Iterable[str] | None = None,
    connect: Iterable[str] | None = None,
):
    """The ``zenoh.Config`` of ``role`` from a credentials directory (``--credentials DIR``)."""
    import zenoh

    return zenoh.Config.from_json5(json.dumps(config_dict_for(role, directory, listen=listen, connect=connect)))


def role_user(config: Any) -> str | None:
    """The usrpwd user of a config (zenoh.Config or dict), if any."""
    if not isinstance(config, Mapping):
        try:
            config = json.loads(config.get_json("transport/auth/usrpwd"))
            return config.get("user")
        except Exception:
            return None
    return (((config.get("transport") or {}).get("auth") or {}).get("usrpwd") or {}).get("user")


_materialized: list[Path] = []


def _cleanup_materialized() -> None:
    for d in _materialized:
        shutil.rmtree(d, ignore_errors=True)


def zenoh_config_file(
    role: str,
    directory: Path | str,
    *,
    listen: Iterable[str] | None = None,
    connect: Iterable[str] | None = None,
) -> str:
    """A config file path for ``role`` that the executive's ``--zenoh-config``
    plumbing (``zenoh.Config.from_file``) can load as is: :func:`loadable_config_file`
    of the role's file with the endpoint overrides."""
    path = config_path(role, directory)
    return loadable_config_file(path, config_dict_for(role, directory, listen=listen, connect=connect), role)


def loadable_config_file(path: Path | str, config: dict | None = None, role: str = "zenoh") -> str:
    """``path`` when ``zenoh.Config.from_file`` gives ``config`` from it as is, else a
    private copy holding ``config`` (0600 in a 0700 temp directory, removed when the
    process exits).  Zenoh reads relative file paths from the working directory, so
    a config with paths relative to its folder (``generate``'s) always gets the copy
    with absolute paths.  ``config`` defaults to :func:`load_config_file` of ``path``."""
    import zenoh

    if config is None and Path(path).suffix not in (".json5", ".json"):
        check_readable(Path(path), "Zenoh config")
        return str(path)  # YAML and the like: zenoh reads it as it is
    config = load_config_file(path) if config is None else config
    original = json.loads(str(zenoh.Config.from_file(str(path))))
    if config == original:
        return str(path)
    tmp = Path(tempfile.mkdtemp(prefix="bcov-zconf-"))
    if not _materialized:
        atexit.register(_cleanup_materialized)
    _materialized.append(tmp)
    out = tmp / f"{role}.json5"
    write_private(out, json5_text(role, config))
    return str(out)


def resolve_zenoh_config(
    role: str,
    credentials: Path | str | None,
    zenoh_config: Path | str | None,
    *,
    listen: Iterable[str] | None = None,
    connect: Iterable[str] | None = None,
    default_endpoints: Iterable[str] = (DEFAULT_ENDPOINT,),
) -> str | None:
    """The ``zenoh_config`` file a CLI command should use: None (the built-in
    loopback config), the ``--zenoh-config`` file, or ``role``'s config from
    ``--credentials DIR``.  ``listen``/``connect`` are the command's endpoint
    options; they override the credentials' endpoints only when they differ
    from the command's default.  Errors are ``CredentialsError`` (exit 2)."""
    if credentials is None:
        if zenoh_config is None:
            return None
        return loadable_config_file(zenoh_config)
    if zenoh_config is not None:
        raise CredentialsError("--credentials and --zenoh-config exclude each other")
    defaults = list(default_endpoints)
    listen = None if listen is None or list(listen) == defaults else list(listen)
    connect = None if connect is None or list(connect) == defaults else list(connect)
    return zenoh_config_file(role, credentials, listen=listen, connect=connect)




def _config_json(config: Any, key: str) -> Any:
    try:
        return json.loads(config.get_json(key)) if not isinstance(config, Mapping) else _dig(config, key)
    except Exception:
        return None


def _dig(config: Mapping, key: str) -> Any:
    node: Any = config
    for k in key.split("/"):
        if not isinstance(node, Mapping):
            return None
        node = node.get(k)
    return node


def _reachable(endpoint: str, timeout: float = 1.0) -> bool:
    """Whether something accepts TCP connections at a ``proto/host:port`` endpoint."""
    try:
        address = endpoint.split("/", 1)[1].split("#", 1)[0]
        host, _, port = address.rpartition(":")
        host = host.strip("[]")
        with socket.create_connection((host, int(port)), timeout=timeout):
            return True
    except (OSError, ValueError, IndexError):
        return False


def explain_open_failure(config: Any, exc: BaseException | None = None) -> str:
    """A one-line, secret-free explanation of why ``zenoh.open(config)`` failed."""
    mode = _config_json(config, "mode") or "peer"
    user = role_user(config)
    endpoints = list(_config_json(config, "connect/endpoints") or [])
    if mode == "router" or not endpoints:
        listen = list(_config_json(config, "listen/endpoints") or [])
        detail = f": {redact(str(exc)).splitlines()[0]}" if exc else ""
        return f"cannot open a Zenoh {mode} session listening on {', '.join(listen) or '(none)'}{detail}"
    reachable = [e for e in endpoints if _reachable(e)]
    where = ", ".join(endpoints)
    if not reachable:
        return f"cannot reach the router at {where} (is the supervisor running?)"
    tls = any(e.startswith("tls/") for e in endpoints)
    if user:
        extra = " (or the TLS certificate/CA was refused)" if tls else ""
        return f"authentication failed for user {user} at {where}{extra}"
    if tls:
        return f"TLS connection to {where} refused (check the CA, client certificate and router name)"
    return f"connection to {where} refused (the router may require credentials: use --credentials DIR)"


def open_session(config: Any):
    """``zenoh.open(config)`` with failures turned into ``SessionOpenError`` with a clear message."""
    import zenoh

    try:
        return zenoh.open(config)
    except Exception as exc:
        raise SessionOpenError(explain_open_failure(config, exc)) from None


