"""Per-mission credentials and their PKI: users, passwords, TLS certificates, manifest.

``generate`` writes, for one mission:

* a user and a random password per role (robots ``r1..rK``, ``supervisor``,
  ``recorder``, ``operator``) and the router's dictionary file;
* one Zenoh JSON5 config per role: the supervisor's is the embedded router's,
  with user/password authentication and an ``access_control`` block
  (:mod:`executive.security.acl`); the others are clients;
* with ``tls=True``, a private CA, a router certificate (SAN localhost,
  127.0.0.1 and any extra names) and one client certificate per role
  (CN = role name), for ``tls/`` endpoints with mutual TLS.  The ACL subject
  of a role then requires both its username and its certificate name.
"""

from __future__ import annotations

import datetime as _dt
import ipaddress
import json
import os
import re
import secrets as _secrets
import shutil
import tempfile
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

from executive.bus import DEFAULT_HOST_PORT, base_config_dict, mission_slug, robot_ids
from executive.security.acl import ROLE_OPERATOR, ROLE_RECORDER, ROLE_SUPERVISOR, ROLES, access_control
from planner.errors import PlannerError

__all__ = [
    "CredentialsError",
    "Credentials",
    "MANIFEST",
    "DICTIONARY",
    "SPARE_ROBOTS",
    "key_prefix",
    "generate",
    "load_manifest",
    "secure_configs",
    "config_path",
    "machine_files",
    "CA_KEY",
    "start_credentials",
    "remove_credentials",
    "secrets_in",
]

MANIFEST = "credentials.json"
DICTIONARY = "users.txt"
CA_CERT = "ca.pem"
CA_KEY = "ca.key"
ROUTER_CERT = "router.pem"
ROUTER_KEY = "router.key"
SPARE_ROBOTS = 8
"""Robot users beyond the team that ``start --secure`` creates, for ``robot add``
(the router's ACL is fixed when it starts)."""

_FILE_MODE = 0o600
_DIR_MODE = 0o700


class CredentialsError(PlannerError):
    """A credentials directory or file is missing, unreadable or inconsistent (exit 2)."""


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


def key_prefix(mission: str) -> str:
    """``bcov/<slug>``: the subtree of every key of the mission."""
    return f"bcov/{mission_slug(mission)}"


def write_private(path: Path, data: str | bytes) -> None:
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


def json5_text(role: str, config: dict) -> str:
    header = (
        f"// Zenoh config for role '{role}' (bcov-mission credentials). SECRET: keep mode 0600.\n"
        "// Endpoints default to loopback; edit listen/connect for real interfaces.\n"
        "// File paths are relative to this file's folder (bcov-mission --credentials/--zenoh-config resolve them).\n"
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
    if len(set(ids)) != len(ids) or any(r in ROLES for r in ids):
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
    listen_eps = [_endpoint(proto, e) for e in (listen or [DEFAULT_HOST_PORT])]
    connect_eps = [_endpoint(proto, e) for e in (connect or [DEFAULT_HOST_PORT])]
    roles = [ROLE_SUPERVISOR, *ids, ROLE_RECORDER, ROLE_OPERATOR]
    passwords = {role: _secrets.token_urlsafe(24) for role in roles}

    dictionary = out / DICTIONARY
    write_private(dictionary, "".join(f"{role}:{passwords[role]}\n" for role in roles))

    tls_files: dict[str, tuple[Path, Path]] = {}
    if tls:
        tls_files = _write_pki(out, roles, hosts, days)

    configs: dict[str, Path] = {}
    router = base_config_dict("router")
    router["listen"] = {"endpoints": listen_eps}
    router["transport"] = {
        "auth": {
            "usrpwd": {
                "user": ROLE_SUPERVISOR,
                "password": passwords[ROLE_SUPERVISOR],
                "dictionary_file": dictionary.name,
            }
        }
    }
    if tls:
        router["transport"]["link"] = {
            "protocols": ["tls"],
            "tls": {
                "root_ca_certificate": CA_CERT,
                "listen_certificate": ROUTER_CERT,
                "listen_private_key": ROUTER_KEY,
                "enable_mtls": True,
                # The supervisor's own client certificate, for when it connects onwards.
                "connect_certificate": tls_files[ROLE_SUPERVISOR][0].name,
                "connect_private_key": tls_files[ROLE_SUPERVISOR][1].name,
                "verify_name_on_connect": True,
            },
        }
    router["access_control"] = access_control(prefix, ids, tls=tls)
    configs[ROLE_SUPERVISOR] = out / f"{ROLE_SUPERVISOR}.json5"
    write_private(configs[ROLE_SUPERVISOR], json5_text(ROLE_SUPERVISOR, router))

    for role in roles[1:]:
        client = base_config_dict("client")
        client["connect"] = {"endpoints": connect_eps}
        client["transport"] = {"auth": {"usrpwd": {"user": role, "password": passwords[role]}}}
        if tls:
            cert, key = tls_files[role]
            client["transport"]["link"] = {
                "protocols": ["tls"],
                "tls": {
                    "root_ca_certificate": CA_CERT,
                    "connect_certificate": cert.name,
                    "connect_private_key": key.name,
                    # Without enable_mtls a client does not present its certificate.
                    "enable_mtls": True,
                    "verify_name_on_connect": True,
                },
            }
        configs[role] = out / f"{role}.json5"
        write_private(configs[role], json5_text(role, client))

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
    write_private(out / MANIFEST, json.dumps(manifest, indent=2) + "\n")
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
    write_private(out / CA_CERT, ca_cert.public_bytes(serialization.Encoding.PEM))
    write_private(out / CA_KEY, key_pem(ca_key))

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
    write_private(out / ROUTER_CERT, cert)
    write_private(out / ROUTER_KEY, key)

    files: dict[str, tuple[Path, Path]] = {}
    for role in roles:
        cert, key = issue(role, [], ExtendedKeyUsageOID.CLIENT_AUTH)
        files[role] = (out / f"{role}.pem", out / f"{role}.key")
        write_private(files[role][0], cert)
        write_private(files[role][1], key)
    return files




def check_readable(path: Path, what: str) -> None:
    if not path.exists():
        raise CredentialsError(f"{what} {path} does not exist (run `bcov-mission credentials` first)")
    if not os.access(path, os.R_OK):
        raise CredentialsError(f"{what} {path} is not readable by this user")


def load_manifest(directory: Path | str) -> dict:
    """The manifest of a credentials directory (no secrets in it)."""
    directory = Path(directory).expanduser()
    check_readable(directory, "credentials directory")
    if not directory.is_dir():
        raise CredentialsError(f"credentials directory {directory} is not a directory")
    path = directory / MANIFEST
    check_readable(path, "credentials manifest")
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
    """The config file of ``role`` in ``directory``; a clear error if it has none.

    A full credentials directory names it in its manifest; a machine's copy
    (:func:`machine_files`: a robot gets only its own files, no manifest) has
    it as ``<role>.json5``."""
    directory = Path(directory).expanduser()
    if directory.is_dir() and not (directory / MANIFEST).exists():
        own = directory / f"{role}.json5"
        if not own.exists():
            raise CredentialsError(
                f"credentials {directory} hold neither {own.name} nor the manifest {MANIFEST} "
                "(run `bcov-mission credentials` first, or copy this machine's files there)"
            )
        check_readable(own, f"config of role {role!r}")
        return own
    configs = secure_configs(directory)
    if role not in configs:
        known = ", ".join(sorted(configs))
        raise CredentialsError(f"credentials {directory} have no role {role!r} (known: {known})")
    path = configs[role]
    check_readable(path, f"config of role {role!r}")
    return path


def machine_files(role: str, *, tls: bool) -> list[str]:
    """The files of a credentials directory that the machine running ``role``
    needs, and nothing more (the README's secure section lists the same).

    Every config names its other files relative to its own folder, so a folder
    holding exactly these works anywhere.  The supervisor (the router) needs the
    users' dictionary; nobody else sees a password but their own.  :data:`CA_KEY`
    is needed by no running process: it stays with the operator, in the folder
    ``credentials`` wrote, which the operator keeps whole (its manifest, the
    operator's and recorder's configs)."""
    files = [f"{role}.json5"]
    if role == ROLE_SUPERVISOR:
        files.append(DICTIONARY)
    if tls:
        files += [f"{role}.pem", f"{role}.key", CA_CERT]
        if role == ROLE_SUPERVISOR:
            files += [ROUTER_CERT, ROUTER_KEY]
    return files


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


