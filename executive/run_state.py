"""The state file of a running ``start``: where its router listens, its pid, its operator credentials.

The operator commands' defaults follow it: ``status`` with no ``--connect`` talks to
the running ``start --listen EP``, and with the credentials of a ``start --secure``
run.  One file per ``start`` process, in a private per-user directory
(``$XDG_RUNTIME_DIR/bcov-mission``, else ``<tmp>/bcov-mission-<uid>``), removed when
``start`` exits; a file whose pid is dead is stale and ignored (and removed).
"""

from __future__ import annotations

import json
import os
import stat
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

__all__ = ["RunState", "state_dir", "new_state", "write", "remove", "running", "connect_endpoint"]


@dataclass(frozen=True)
class RunState:
    endpoint: str
    """The endpoint a client on this machine connects to (``connect_endpoint`` of ``--listen``)."""
    pid: int
    mission: str
    credentials: str | None = None
    """The operator credentials folder of a ``start --secure`` run."""
    started: float = 0.0
    """Unix time (s)."""


def state_dir() -> Path:
    runtime = os.environ.get("XDG_RUNTIME_DIR")
    if runtime and Path(runtime).is_dir():
        return Path(runtime) / "bcov-mission"
    return Path(tempfile.gettempdir()) / f"bcov-mission-{os.getuid()}"


def connect_endpoint(listen: str) -> str:
    """A listen endpoint as a local client connects to it (a wildcard host becomes loopback)."""
    proto, sep, rest = listen.partition("/")
    if not sep:
        return listen
    host, colon, port = rest.rpartition(":")
    if host in ("0.0.0.0", "[::]", "::"):
        host = "127.0.0.1" if host == "0.0.0.0" else "[::1]"
    return f"{proto}/{host}{colon}{port}"


def _private(directory: Path) -> bool:
    """Ours and closed to others (not a symlink): a shared temp dir may hold a planted one."""
    try:
        st = directory.lstat()
    except OSError:
        return False
    return stat.S_ISDIR(st.st_mode) and st.st_uid == os.getuid() and not st.st_mode & 0o077


def write(state: RunState) -> Path | None:
    """Write ``state`` for this process (0600 in a private 0700 directory); returns the file,
    or None when the directory is not private (then the operator defaults do not follow)."""
    directory = state_dir()
    try:
        directory.mkdir(mode=0o700, parents=True, exist_ok=True)
    except OSError:
        return None
    if not _private(directory):
        return None
    path = directory / f"start-{state.pid}.json"
    tmp = directory / f".start-{state.pid}.tmp"
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        json.dump(asdict(state), f)
    os.replace(tmp, path)
    return path


def remove(path: Path | None) -> None:
    if path is not None:
        try:
            path.unlink()
        except FileNotFoundError:
            pass


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:  # a zombie has exited
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return True


def running(mission: str | None = None) -> RunState | None:
    """The newest running ``start`` (of mission ``mission`` when a name is given), or None."""
    from executive.bus import mission_slug

    directory = state_dir()
    found: list[RunState] = []
    for path in directory.glob("start-*.json") if _private(directory) else ():
        try:
            state = RunState(**json.loads(path.read_text()))
        except (OSError, ValueError, TypeError):
            continue
        if not _alive(state.pid):
            remove(path)  # stale: its start died without cleaning up
            continue
        if mission is None or mission_slug(mission) == mission_slug(state.mission):
            found.append(state)
    return max(found, key=lambda s: s.started, default=None)


def new_state(endpoint: str, mission: str, credentials: str | None) -> RunState:
    return RunState(endpoint=connect_endpoint(endpoint), pid=os.getpid(), mission=mission, credentials=credentials, started=time.time())
