"""Bus security: per-mission credentials, Zenoh access control, TLS, redaction.

The executive of Williams & Burdick (ICRA 2006, Section IV: a supervisor
partitions, every robot plans its own tour; Section V: revision on loss) trusts
what arrives on the bus: a heartbeat keeps a robot alive, a progress report marks
edges inspected, an assignment moves a robot.  This package makes that trust
deserved, one concern per module:

* :mod:`~executive.security.acl`: the router's access control (default deny),
  derived from the bus contract (:data:`executive.bus.CHANNELS`);
* :mod:`~executive.security.credentials`: users, passwords, the private CA and
  certificates, and the credentials directory (``generate``, manifest);
* :mod:`~executive.security.config`: which Zenoh config a command uses
  (``--credentials`` / ``--zenoh-config``) and opening sessions with clear errors;
* :mod:`~executive.security.redact`: the one ``redact``.

Everything here is IO at the edge of the system (files, keys, sessions); the
planner never sees it.  ``executive.security`` re-exports the public names.
"""

from __future__ import annotations

from executive.bus import mission_slug, robot_ids
from executive.security.acl import ROLE_OPERATOR, ROLE_RECORDER, ROLE_SUPERVISOR, access_control
from executive.security.config import (
    SessionOpenError,
    config_dict_for,
    config_for,
    explain_open_failure,
    load_config_file,
    open_session,
    resolve_zenoh_config,
    role_user,
    zenoh_config_file,
)
from executive.security.credentials import (
    DICTIONARY,
    MANIFEST,
    SPARE_ROBOTS,
    Credentials,
    CredentialsError,
    config_path,
    machine_files,
    CA_KEY,
    generate,
    key_prefix,
    load_manifest,
    remove_credentials,
    secrets_in,
    secure_configs,
    start_credentials,
)
from executive.security.redact import REDACTED, redact

__all__ = [
    "CredentialsError",
    "SessionOpenError",
    "Credentials",
    "ROLE_SUPERVISOR",
    "ROLE_RECORDER",
    "ROLE_OPERATOR",
    "MANIFEST",
    "DICTIONARY",
    "robot_ids",
    "mission_slug",
    "key_prefix",
    "access_control",
    "generate",
    "load_manifest",
    "secure_configs",
    "config_path",
    "machine_files",
    "CA_KEY",
    "config_dict_for",
    "config_for",
    "load_config_file",
    "role_user",
    "zenoh_config_file",
    "resolve_zenoh_config",
    "start_credentials",
    "remove_credentials",
    "SPARE_ROBOTS",
    "open_session",
    "explain_open_failure",
    "secrets_in",
    "redact",
    "REDACTED",
]
