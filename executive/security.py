"""Bus security: per-mission credentials, Zenoh access control, TLS, redaction.

The executive of Williams & Burdick (ICRA 2006, Section IV: a supervisor
partitions, every robot plans its own tour; Section V: revision on loss) trusts
what arrives on the bus: a heartbeat keeps a robot alive, a progress report marks
edges inspected, an assignment moves a robot.  This module makes that trust
deserved.  ``generate`` writes, for one mission:

* a user and a random password per role (robots ``r1..rK``, ``supervisor``,
  ``recorder``, ``operator``) and the router's dictionary file;
* one Zenoh JSON5 config per role: the supervisor's is the embedded router's,
  with user/password authentication and an ``access_control`` block (default
  deny) that confines robot ``rN`` to its own subtree ``bcov/M/robot/rN/**``;
  the others are clients;
* with ``tls=True``, a private CA, a router certificate (SAN localhost,
  127.0.0.1 and any extra names) and one client certificate per role
  (CN = role name), for ``tls/`` endpoints with mutual TLS.  The ACL subject
  of a role then requires both its username and its certificate name.

Where the ACL is enforced: the supervisor's session *is* the router, so the
rules sit on the router's faces towards each client.  ``ingress`` filters what
a client sends in (an ``r1`` put on ``bcov/M/robot/r2/...`` is dropped there);
``egress`` filters what the router forwards out (a put reaches a client only if
that client may receive it; a reply reaches a querier only if it may receive
replies on that key).  The router's own in-process session is not filtered.

Everything here is IO at the edge of the system (files, keys, sessions); the
planner never sees it.
"""

from __future__ import annotations

import atexit
import datetime as _dt
import ipaddress
import json
import os
import re
import secrets as _secrets
import socket
import shutil
import tempfile
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from planner.errors import PlannerError

__all__ = [
    "CredentialsError",
    "SessionOpenError",
    "Credentials",
    "ROLE_SUPERVISOR",
    "ROLE_RECORDER",
    "ROLE_OPERATOR",
    "DEFAULT_ENDPOINT",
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

ROLE_SUPERVISOR = "supervisor"
ROLE_RECORDER = "recorder"
ROLE_OPERATOR = "operator"
DEFAULT_ENDPOINT = "127.0.0.1:7447"
MANIFEST = "credentials.json"
DICTIONARY = "users.txt"
CA_CERT = "ca.pem"
CA_KEY = "ca.key"
ROUTER_CERT = "router.pem"
ROUTER_KEY = "router.key"
REDACTED = "***"
SPARE_ROBOTS = 8
"""Robot users beyond the team that ``start --secure`` creates, for ``robot add``
(the router's ACL is fixed when it starts)."""

_FILE_MODE = 0o600
_DIR_MODE = 0o700
_PATH_KEYS = (
    ("transport", "auth", "usrpwd", "dictionary_file"),
    ("transport", "link", "tls", "root_ca_certificate"),
    ("transport", "link", "tls", "listen_certificate"),
    ("transport", "link", "tls", "listen_private_key"),
    ("transport", "link", "tls", "connect_certificate"),
    ("transport", "link", "tls", "connect_private_key"),
)
# Keys whose *values* are secrets wherever they appear (configs, metadata, status).
_SECRET_KEY_RE = re.compile(r"(password|passwd|^pass$|secret|private_key|_pem$)", re.I)
_PEM_PRIVATE_RE = re.compile(
    r"-----BEGIN ([A-Z0-9 ]*)PRIVATE KEY-----.*?-----END \1PRIVATE KEY-----", re.S
)
_TEXT_SECRET_RE = re.compile(
    r"""(?P<key>["']?(?:password|passwd|secret)["']?\s*[:=]\s*)(?P<q>["']?)(?P<val>[^"'\s,}]+)(?P=q)""",
    re.I,
)


class CredentialsError(PlannerError):
    """A credentials directory or file is missing, unreadable or inconsistent (exit 2)."""


class SessionOpenError(RuntimeError):
    """A Zenoh session could not be opened; the message is safe to print (no secrets)."""


@dataclass(frozen=True)
class Credentials:
    """What ``generate`` wrote (paths only; passwords stay in the files)."""

    directory: Path
    mission: str
    prefix: str
    robots: tuple[str, ...]
    tls: bool
    configs: Mapping[str, Path]
    dictionary: Path


# --------------------------------------------------------------------------
# Naming


def robot_ids(k: int, start: int = 1) -> list[str]:
    """The robot ids of a team of ``k``: ``r1 .. rk`` (the bus layout's R)."""
    return [f"r{i}" for i in range(start, start + k)]


def mission_slug(name: str) -> str:
    """The key-expression chunk for a mission name (lowercase, ``[a-z0-9_-]``)."""
    slug = re.sub(r"[^a-z0-9_-]+", "-", name.strip().lower()).strip("-")
    if not slug:
        raise CredentialsError(f"mission name {name!r} gives an empty key-expression chunk")
    return slug


def key_prefix(mission: str) -> str:
    """``bcov/<slug>``: the subtree of every key of the mission."""
    return f"bcov/{mission_slug(mission)}"


# --------------------------------------------------------------------------
# Access control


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
      supervisor's control and status; it may query the graph and its own
      assignment, and watch the supervisor's liveliness (also by the
      cross-mission discovery key ``bcov/*/supervisor/alive``); it answers
      the supervisor's ``PREFIX/robot/*/state`` queries;
    * only the supervisor may publish assignments or supervisor keys, declare
      queryables there and reply (when it is a client of a separate router;
      the embedded router's own session is not filtered);
    * only the operator may query ``PREFIX/supervisor/command``;
    * the recorder reads everything (and may fetch the graph) and writes nothing.
    """
    p = prefix
    everything = [f"{p}/**"]
    discover_alive = "bcov/*/supervisor/alive"
    discover_graph = "bcov/*/supervisor/graph"
    sup_keys = [f"{p}/assign/**", f"{p}/supervisor/**"]
    rules: list[dict] = []
    subjects: list[dict] = []
    policies: list[dict] = []

    def grant(role: str, role_rules: list[dict]) -> None:
        rules.extend(role_rules)
        subjects.append(_subject(role, tls))
        policies.append({"id": f"{role}-policy", "rules": [r["id"] for r in role_rules], "subjects": [role]})

    watch = ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query"]
    receive = ["put", "delete", "liveliness_token", "reply"]
    for robot in robots:
        own = f"{p}/robot/{robot}/**"
        reads = [f"{p}/assign/{robot}", f"{p}/robot/*/pose", f"{p}/supervisor/control", f"{p}/supervisor/status"]
        queries = [f"{p}/supervisor/graph", f"{p}/assign/{robot}"]
        alive = [f"{p}/supervisor/alive", discover_alive]
        grant(
            robot,
            [
                _rule(f"{robot}-write", ["ingress"],
                      ["put", "delete", "liveliness_token", "declare_queryable", "reply"], [own]),
                _rule(f"{robot}-asked", ["egress"], ["query"], [own, f"{p}/robot/*/state"]),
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
            _rule("supervisor-token", ["ingress"], ["liveliness_token"], [f"{p}/supervisor/**"]),
            _rule("supervisor-read", ["ingress"], watch, [*everything, discover_alive]),
            _rule("supervisor-listeners", ["egress"], ["declare_subscriber"], ["bcov/**"]),
            _rule("supervisor-ask", ["ingress"], ["query"], [f"{p}/robot/*/state"]),
            _rule("supervisor-receive", ["egress"], receive, everything),
            _rule("supervisor-asked", ["egress"], ["query"], [*sup_keys, discover_graph]),
        ],
    )
    operator_queries = [f"{p}/supervisor/command", f"{p}/supervisor/graph", discover_graph]
    grant(
        ROLE_OPERATOR,
        [
            _rule("operator-query", ["ingress"], ["query"], operator_queries),
            _rule("operator-read", ["ingress"], watch, [*everything, "bcov/**", discover_alive]),
            _rule("operator-receive", ["egress"], receive, [*everything, discover_graph]),
        ],
    )
    grant(
        ROLE_RECORDER,
        [
            # The recorder subscribes to bcov/**; what reaches it is still only
            # this mission's traffic (egress rule below).
            _rule("recorder-read", ["ingress"], watch, [*everything, "bcov/**", discover_alive]),
            _rule("recorder-query", ["ingress"], ["query"], [f"{p}/supervisor/graph", discover_graph]),
            _rule("recorder-receive", ["egress"], receive, [*everything, discover_graph]),
        ],
    )
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


# --------------------------------------------------------------------------
# Files


def _write_private(path: Path, data: str | bytes) -> None:
    """Write ``data`` to ``path`` with mode 0600 from the first byte on."""
    raw = data.encode() if isinstance(data, str) else data
    if path.exists() or path.is_symlink():
        path.unlink()
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, _FILE_MODE)
    try:
        os.write(fd, raw)
    finally:
        os.close(fd)
    os.chmod(path, _FILE_MODE)


def _endpoint(proto: str, host_port: str) -> str:
    return host_port if "/" in host_port else f"{proto}/{host_port}"


def _base_config(mode: str) -> dict:
    return {
        "mode": mode,
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
    }


def _json5_text(role: str, config: dict) -> str:
    header = (
        f"// Zenoh config for role '{role}' (bcov-mission credentials). SECRET: keep mode 0600.\n"
        "// Endpoints default to loopback; edit listen/connect for real interfaces.\n"
    )
    return header + json.dumps(config, indent=2) + "\n"


def generate(
    mission: str,
    robots: int | Iterable[str],
    out: Path | str,
    *,
    tls: bool = False,
    listen: Iterable[str] | None = None,
    connect: Iterable[str] | None = None,
    hosts: Iterable[str] = (),
    days: int = 365,
    force: bool = False,
) -> Credentials:
    """Write the credentials of ``mission`` for ``robots`` (a count or ids) into ``out``.

    ``listen`` are the router's endpoints and ``connect`` the clients' (default
    ``tcp/127.0.0.1:7447``, or ``tls/...`` with ``tls``).  ``hosts`` are extra
    DNS names or IP addresses for the router certificate.  The directory is
    created 0700 and every file 0600.  An existing credentials directory is
    only overwritten with ``force``.
    """
    out = Path(out).expanduser().resolve()
    ids = robot_ids(robots) if isinstance(robots, int) else list(robots)
    if not ids:
        raise CredentialsError("at least one robot is needed (--robots K with K >= 1)")
    if len(set(ids)) != len(ids) or any(r in (ROLE_SUPERVISOR, ROLE_RECORDER, ROLE_OPERATOR) for r in ids):
        raise CredentialsError(f"robot ids must be unique and not a role name: {ids}")
    for r in ids:
        if not re.fullmatch(r"[A-Za-z0-9_-]+", r):
            raise CredentialsError(f"robot id {r!r} must match [A-Za-z0-9_-]+ (it is a key chunk and a username)")
    prefix = key_prefix(mission)
    if out.exists():
        if not out.is_dir():
            raise CredentialsError(f"{out} exists and is not a directory")
        if (out / MANIFEST).exists() and not force:
            raise CredentialsError(f"{out} already holds credentials; pass --force to overwrite them")
    out.mkdir(parents=True, exist_ok=True)
    os.chmod(out, _DIR_MODE)

    proto = "tls" if tls else "tcp"
    listen_eps = [_endpoint(proto, e) for e in (listen or [DEFAULT_ENDPOINT])]
    connect_eps = [_endpoint(proto, e) for e in (connect or [DEFAULT_ENDPOINT])]
    roles = [ROLE_SUPERVISOR, *ids, ROLE_RECORDER, ROLE_OPERATOR]
    passwords = {role: _secrets.token_urlsafe(24) for role in roles}

    dictionary = out / DICTIONARY
    _write_private(dictionary, "".join(f"{role}:{passwords[role]}\n" for role in roles))

    tls_files: dict[str, tuple[Path, Path]] = {}
    if tls:
        tls_files = _write_pki(out, roles, hosts, days)

    configs: dict[str, Path] = {}
    router = _base_config("router")
    router["listen"] = {"endpoints": listen_eps}
    router["transport"] = {
        "auth": {
            "usrpwd": {
                "user": ROLE_SUPERVISOR,
                "password": passwords[ROLE_SUPERVISOR],
                "dictionary_file": str(dictionary),
            }
        }
    }
    if tls:
        router["transport"]["link"] = {
            "protocols": ["tls"],
            "tls": {
                "root_ca_certificate": str(out / CA_CERT),
                "listen_certificate": str(out / ROUTER_CERT),
                "listen_private_key": str(out / ROUTER_KEY),
                "enable_mtls": True,
                # The supervisor's own client certificate, for when it connects onwards.
                "connect_certificate": str(tls_files[ROLE_SUPERVISOR][0]),
                "connect_private_key": str(tls_files[ROLE_SUPERVISOR][1]),
                "verify_name_on_connect": True,
            },
        }
    router["access_control"] = access_control(prefix, ids, tls=tls)
    configs[ROLE_SUPERVISOR] = out / f"{ROLE_SUPERVISOR}.json5"
    _write_private(configs[ROLE_SUPERVISOR], _json5_text(ROLE_SUPERVISOR, router))

    for role in roles[1:]:
        client = _base_config("client")
        client["connect"] = {"endpoints": connect_eps}
        client["transport"] = {"auth": {"usrpwd": {"user": role, "password": passwords[role]}}}
        if tls:
            cert, key = tls_files[role]
            client["transport"]["link"] = {
                "protocols": ["tls"],
                "tls": {
                    "root_ca_certificate": str(out / CA_CERT),
                    "connect_certificate": str(cert),
                    "connect_private_key": str(key),
                    # Without enable_mtls a client does not present its certificate.
                    "enable_mtls": True,
                    "verify_name_on_connect": True,
                },
            }
        configs[role] = out / f"{role}.json5"
        _write_private(configs[role], _json5_text(role, client))

    manifest = {
        "format": 1,
        "mission": mission,
        "prefix": prefix,
        "robots": ids,
        "tls": tls,
        "listen": listen_eps,
        "connect": connect_eps,
        "configs": {role: path.name for role, path in configs.items()},
        "dictionary": dictionary.name,
        "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
    }
    _write_private(out / MANIFEST, json.dumps(manifest, indent=2) + "\n")
    return Credentials(out, mission, prefix, tuple(ids), tls, configs, dictionary)


def _write_pki(out: Path, roles: list[str], hosts: Iterable[str], days: int) -> dict[str, tuple[Path, Path]]:
    """A private CA, the router's server certificate and one client certificate per role."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

    now = _dt.datetime.now(_dt.timezone.utc)
    not_before, not_after = now - _dt.timedelta(hours=1), now + _dt.timedelta(days=days)

    def key_pem(key) -> bytes:
        return key.private_bytes(
            serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption()
        )

    def name(cn: str) -> x509.Name:
        return x509.Name([x509.NameAttribute(NameOID.ORGANIZATION_NAME, "bcov-mission"),
                          x509.NameAttribute(NameOID.COMMON_NAME, cn)])

    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca_name = name("bcov-mission CA")
    ca_cert = (
        x509.CertificateBuilder()
        .subject_name(ca_name)
        .issuer_name(ca_name)
        .public_key(ca_key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(not_before)
        .not_valid_after(not_after)
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(
            x509.KeyUsage(digital_signature=True, key_cert_sign=True, crl_sign=True, content_commitment=False,
                          key_encipherment=False, data_encipherment=False, key_agreement=False,
                          encipher_only=False, decipher_only=False),
            critical=True,
        )
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(ca_key.public_key()), critical=False)
        .sign(ca_key, hashes.SHA256())
    )
    _write_private(out / CA_CERT, ca_cert.public_bytes(serialization.Encoding.PEM))
    _write_private(out / CA_KEY, key_pem(ca_key))

    def issue(cn: str, sans: list[x509.GeneralName], usage) -> tuple[bytes, bytes]:
        key = ec.generate_private_key(ec.SECP256R1())
        builder = (
            x509.CertificateBuilder()
            .subject_name(name(cn))
            .issuer_name(ca_name)
            .public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(not_before)
            .not_valid_after(not_after)
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(
                x509.KeyUsage(digital_signature=True, key_cert_sign=False, crl_sign=False, content_commitment=False,
                              key_encipherment=False, data_encipherment=False, key_agreement=False,
                              encipher_only=False, decipher_only=False),
                critical=True,
            )
            .add_extension(x509.ExtendedKeyUsage([usage]), critical=False)
            .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_key.public_key()), critical=False)
        )
        if sans:
            builder = builder.add_extension(x509.SubjectAlternativeName(sans), critical=False)
        cert = builder.sign(ca_key, hashes.SHA256())
        return cert.public_bytes(serialization.Encoding.PEM), key_pem(key)

    sans: list[x509.GeneralName] = []
    for host in ["localhost", "127.0.0.1", *hosts]:
        try:
            entry: x509.GeneralName = x509.IPAddress(ipaddress.ip_address(host))
        except ValueError:
            entry = x509.DNSName(host)
        if entry not in sans:
            sans.append(entry)
    cert, key = issue("bcov-mission router", sans, ExtendedKeyUsageOID.SERVER_AUTH)
    _write_private(out / ROUTER_CERT, cert)
    _write_private(out / ROUTER_KEY, key)

    files: dict[str, tuple[Path, Path]] = {}
    for role in roles:
        cert, key = issue(role, [], ExtendedKeyUsageOID.CLIENT_AUTH)
        files[role] = (out / f"{role}.pem", out / f"{role}.key")
        _write_private(files[role][0], cert)
        _write_private(files[role][1], key)
    return files


# --------------------------------------------------------------------------
# Loading


def _check_readable(path: Path, what: str) -> None:
    if not path.exists():
        raise CredentialsError(f"{what} {path} does not exist (run `bcov-mission credentials` first)")
    if not os.access(path, os.R_OK):
        raise CredentialsError(f"{what} {path} is not readable by this user")


def load_manifest(directory: Path | str) -> dict:
    """The manifest of a credentials directory (no secrets in it)."""
    directory = Path(directory).expanduser()
    _check_readable(directory, "credentials directory")
    if not directory.is_dir():
        raise CredentialsError(f"credentials directory {directory} is not a directory")
    path = directory / MANIFEST
    _check_readable(path, "credentials manifest")
    try:
        manifest = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise CredentialsError(f"credentials manifest {path} is unreadable: {exc}") from None
    if not isinstance(manifest, dict) or not isinstance(manifest.get("configs"), dict):
        raise CredentialsError(f"credentials manifest {path} has no 'configs' table")
    return manifest


def secure_configs(directory: Path | str) -> dict[str, Path]:
    """Role -> config file path, for every role of a credentials directory."""
    directory = Path(directory).expanduser()
    manifest = load_manifest(directory)
    return {role: directory / name for role, name in manifest["configs"].items()}


def config_path(role: str, directory: Path | str) -> Path:
    """The config file of ``role`` in ``directory``; a clear error if it has none."""
    configs = secure_configs(directory)
    if role not in configs:
        known = ", ".join(sorted(configs))
        raise CredentialsError(f"credentials {directory} have no role {role!r} (known: {known})")
    path = configs[role]
    _check_readable(path, f"config of role {role!r}")
    return path


def _parse_config_text(text: str, path: Path) -> dict:
    try:
        import zenoh

        return json.loads(str(zenoh.Config.from_json5(text)))
    except Exception as exc:  # zenoh raises its own error type with a message
        # Never echo the text: it holds the password.
        raise CredentialsError(f"config {path} is not a valid Zenoh JSON5 config: {redact(str(exc))}") from None


def _relocate(config: dict, directory: Path) -> dict:
    """Point file paths at ``directory`` when the recorded absolute path is gone
    (the credentials were copied to another machine or path)."""
    for keys in _PATH_KEYS:
        node: Any = config
        for k in keys[:-1]:
            node = node.get(k) if isinstance(node, dict) else None
        if not isinstance(node, dict) or not isinstance(node.get(keys[-1]), str):
            continue
        recorded = Path(node[keys[-1]])
        if not recorded.exists() and (directory / recorded.name).exists():
            node[keys[-1]] = str((directory / recorded.name).resolve())
        _check_readable(Path(node[keys[-1]]), f"file {keys[-1]} of the config")
    return config


def load_config_file(path: Path | str) -> dict:
    """A Zenoh JSON5 config file as a plain dict (full Zenoh schema), with its
    credential file paths relocated next to it if needed.  Clear errors, no secrets."""
    path = Path(path).expanduser()
    _check_readable(path, "Zenoh config")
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
    plumbing (``zenoh.Config.from_file``) can load as is.

    That is the role's own file when it needs no change; with endpoint overrides,
    or when the credentials were copied elsewhere (recorded paths gone), it is a
    private copy (0600 in a 0700 temp directory, removed when the process exits).
    """
    path = config_path(role, directory)
    config = config_dict_for(role, directory, listen=listen, connect=connect)
    import zenoh

    original = json.loads(str(zenoh.Config.from_file(str(path))))
    if config == original:
        return str(path)
    tmp = Path(tempfile.mkdtemp(prefix="bcov-zconf-"))
    if not _materialized:
        atexit.register(_cleanup_materialized)
    _materialized.append(tmp)
    out = tmp / f"{role}.json5"
    _write_private(out, _json5_text(role, config))
    return str(out)


def resolve_zenoh_config(
    role: str,
    credentials: Path | str | None,
    zenoh_config: Path | str | None,
    *,
    listen: Iterable[str] | None = None,
    connect: Iterable[str] | None = None,
    default_endpoints: Iterable[str] = ("tcp/" + DEFAULT_ENDPOINT,),
) -> str | None:
    """The ``zenoh_config`` file a CLI command should use: None (the built-in
    loopback config), the ``--zenoh-config`` file, or ``role``'s config from
    ``--credentials DIR``.  ``listen``/``connect`` are the command's endpoint
    options; they override the credentials' endpoints only when they differ
    from the command's default.  Errors are ``CredentialsError`` (exit 2)."""
    if credentials is None:
        if zenoh_config is None:
            return None
        _check_readable(Path(zenoh_config), "Zenoh config")
        return str(zenoh_config)
    if zenoh_config is not None:
        raise CredentialsError("--credentials and --zenoh-config exclude each other")
    defaults = list(default_endpoints)
    listen = None if listen is None or list(listen) == defaults else list(listen)
    connect = None if connect is None or list(connect) == defaults else list(connect)
    return zenoh_config_file(role, credentials, listen=listen, connect=connect)


def start_credentials(
    mission: str,
    robots: int,
    endpoint: str,
    *,
    spare: int = SPARE_ROBOTS,
    tls: bool = False,
) -> Path:
    """Fresh credentials for ``start --secure``: ``robots + spare`` robot users,
    router and clients on ``endpoint``, in a new private temp directory (0700).
    Remove it with ``remove_credentials`` when the mission ends."""
    directory = Path(tempfile.mkdtemp(prefix="bcov-creds-"))
    generate(mission, robots + spare, directory, tls=tls, listen=[endpoint], connect=[endpoint])
    return directory


def remove_credentials(directory: Path | str) -> None:
    """Delete a credentials directory made by ``start_credentials``."""
    shutil.rmtree(directory, ignore_errors=True)


# --------------------------------------------------------------------------
# Sessions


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


# --------------------------------------------------------------------------
# Secrets


def secrets_in(directory: Path | str) -> list[str]:
    """Every secret string of a credentials directory: passwords and private-key PEM
    bodies (for scanning logs and outputs in tests)."""
    directory = Path(directory)
    found: list[str] = []
    dictionary = directory / DICTIONARY
    if dictionary.exists():
        for line in dictionary.read_text().splitlines():
            if ":" in line:
                found.append(line.split(":", 1)[1])
    for key_file in sorted(directory.glob("*.key")):
        body = "".join(line for line in key_file.read_text().splitlines() if not line.startswith("-----"))
        found.append(body[:64])  # a leak of any prefix this long is a leak
    return [s for s in found if s]


def redact(value: Any, secrets: Iterable[str] = ()) -> Any:
    """A copy of ``value`` with secrets replaced by ``***``.

    Dicts (and lists, tuples) are walked: the value of any key that names a
    secret (``password``, ``*private_key*``, ``*_pem``, ...) is replaced.
    Strings (config text, log lines, exception messages) lose PEM private keys,
    ``password: "..."`` pairs and every literal in ``secrets``.  Other values
    are returned unchanged.  The input is never mutated.
    """
    known = sorted({s for s in secrets if s}, key=len, reverse=True)
    return _redact(value, known)


def _redact(value: Any, known: list[str]) -> Any:
    if isinstance(value, Mapping):
        return {
            k: (REDACTED if isinstance(k, str) and _SECRET_KEY_RE.search(k) and v is not None else _redact(v, known))
            for k, v in value.items()
        }
    if isinstance(value, list):
        return [_redact(v, known) for v in value]
    if isinstance(value, tuple):
        return tuple(_redact(v, known) for v in value)
    if isinstance(value, bytes):
        try:
            return _redact_text(value.decode(), known).encode()
        except UnicodeDecodeError:
            return value
    if isinstance(value, str):
        return _redact_text(value, known)
    return value


def _redact_text(text: str, known: list[str]) -> str:
    text = _PEM_PRIVATE_RE.sub(f"-----PRIVATE KEY {REDACTED}-----", text)
    text = _TEXT_SECRET_RE.sub(lambda m: f"{m['key']}{m['q']}{REDACTED}{m['q']}", text)
    for secret in known:
        text = text.replace(secret, REDACTED)
    return text
