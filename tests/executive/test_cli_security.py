"""`bcov-mission credentials` (CliRunner) and `bcov-mission connect-check` (a real
client process against an in-process secured router on a free loopback port)."""

from __future__ import annotations

import json
import socket
import stat
import subprocess
import sys
from pathlib import Path

import pytest
import zenoh
from typer.testing import CliRunner

from executive import security as sec
from executive.cli import app
from tests.common import SHIPPED_MISSIONS

runner = CliRunner()
ROOT = Path(__file__).resolve().parents[2]


def _invoke(*args: str):
    return runner.invoke(app, list(args), catch_exceptions=False)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_credentials_from_a_mission_file(tmp_path):
    mission = SHIPPED_MISSIONS[0]
    from planner.mission import load

    loaded = load(mission)
    out = tmp_path / "creds"
    result = _invoke("credentials", str(mission), "--out", str(out))
    assert result.exit_code == 0, result.output
    configs = sec.secure_configs(out)
    robots = sec.robot_ids(loaded.team.robots)
    assert set(configs) == {"supervisor", "recorder", "operator", *robots}
    manifest = sec.load_manifest(out)
    assert manifest["prefix"] == sec.key_prefix(loaded.name)
    assert stat.S_IMODE(out.stat().st_mode) == 0o700
    assert all(stat.S_IMODE(f.stat().st_mode) == 0o600 for f in out.iterdir())
    # Nothing secret on the terminal.
    assert not any(s in result.output for s in sec.secrets_in(out))


def test_credentials_tls_with_robot_count_and_hosts(tmp_path):
    out = tmp_path / "creds"
    result = _invoke("credentials", "Harbour Survey", "--robots", "4", "--out", str(out), "--tls",
                     "--host", "survey.example", "--host", "10.1.2.3")
    assert result.exit_code == 0, result.output
    manifest = sec.load_manifest(out)
    assert manifest["robots"] == ["r1", "r2", "r3", "r4"] and manifest["prefix"] == "bcov/harbour-survey"
    # what to copy where: exactly machine_files, one line per machine; ca.key stays
    lines = result.output.splitlines()
    assert f"  supervisor host: {' '.join(sec.machine_files('supervisor', tls=True))}" in lines
    assert all(f"  robot {r}: {' '.join(sec.machine_files(r, tls=True))}" in lines for r in manifest["robots"])
    assert "ca.key stays here with the operator" in result.output
    assert manifest["listen"] == ["tls/127.0.0.1:7447"] and manifest["connect"] == ["tls/127.0.0.1:7447"]
    from cryptography import x509

    router = x509.load_pem_x509_certificate((out / "router.pem").read_bytes())
    san = router.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert {"localhost", "survey.example"} <= set(san.get_values_for_type(x509.DNSName))
    assert {"127.0.0.1", "10.1.2.3"} <= {str(ip) for ip in san.get_values_for_type(x509.IPAddress)}
    ca = x509.load_pem_x509_certificate((out / "ca.pem").read_bytes())
    for role in ("r3", "operator"):
        cert = x509.load_pem_x509_certificate((out / f"{role}.pem").read_bytes())
        assert cert.subject.get_attributes_for_oid(x509.NameOID.COMMON_NAME)[0].value == role
        cert.verify_directly_issued_by(ca)
    assert not any(s in result.output for s in sec.secrets_in(out))


def test_credentials_errors_exit_2(tmp_path):
    out = tmp_path / "creds"
    assert _invoke("credentials", "demo", "--robots", "1", "--out", str(out)).exit_code == 0
    again = _invoke("credentials", "demo", "--robots", "1", "--out", str(out))
    assert again.exit_code == 2 and "--force" in again.stderr and "Traceback" not in again.output
    no_count = _invoke("credentials", "demo", "--out", str(tmp_path / "other"))
    assert no_count.exit_code == 2 and "--robots" in no_count.stderr
    missing = _invoke("credentials", str(tmp_path / "missing.toml"), "--out", str(tmp_path / "x"))
    assert missing.exit_code == 2 and missing.stderr.startswith("error: ")


def test_connect_check_missing_credentials_exit_2(tmp_path):
    result = _invoke("connect-check", "r1", "--credentials", str(tmp_path / "nowhere"))
    assert result.exit_code == 2
    assert result.stderr.strip() == f"error: credentials directory {tmp_path / 'nowhere'} does not exist (run `bcov-mission credentials` first)"


def _connect_check(creds: Path, role: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", "from executive.cli import main; main()", "connect-check", role,
         "--credentials", str(creds)],
        cwd=ROOT, capture_output=True, text=True, timeout=60,
    )


def test_connect_check_process_accepted_and_rejected(tmp_path):
    port = _free_port()
    creds = tmp_path / "creds"
    sec.generate("demo", 1, creds, listen=[f"127.0.0.1:{port}"], connect=[f"127.0.0.1:{port}"])
    router = zenoh.open(sec.config_for("supervisor", creds))
    try:
        ok = _connect_check(creds, "r1")
        assert ok.returncode == 0, ok.stderr
        assert ok.stdout.startswith("ok: r1 authenticated to router ")
        # Tamper with r1's password: a clear one-line refusal, exit 1, no traceback, no secret.
        path = creds / "r1.json5"
        config = json.loads("".join(l for l in path.read_text().splitlines(True) if not l.startswith("//")))
        real = config["transport"]["auth"]["usrpwd"]["password"]
        config["transport"]["auth"]["usrpwd"]["password"] = "guessed-" + real[:4]
        path.write_text(json.dumps(config))
        bad = _connect_check(creds, "r1")
        assert bad.returncode == 1
        assert bad.stderr == f"error: authentication failed for user r1 at tcp/127.0.0.1:{port}\n"
        assert real not in bad.stdout + bad.stderr
    finally:
        router.close()
    gone = _connect_check(creds, "operator")
    assert gone.returncode == 1 and "cannot reach the router" in gone.stderr


def test_resolve_zenoh_config_for_cli_options(tmp_path):
    creds = tmp_path / "creds"
    sec.generate("demo", 2, creds)
    # No options: the built-in config; --zenoh-config: that file; both: a clear error.
    assert sec.resolve_zenoh_config("r1", None, None) is None
    assert sec.resolve_zenoh_config("r1", None, creds / "r2.json5") == str(creds / "r2.json5")
    with pytest.raises(sec.CredentialsError, match="exclude each other"):
        sec.resolve_zenoh_config("r1", creds, creds / "r2.json5")
    with pytest.raises(sec.CredentialsError, match="does not exist"):
        sec.resolve_zenoh_config("r1", None, tmp_path / "missing.json5")
    # Default endpoints: the role's own file, untouched.
    assert sec.resolve_zenoh_config("r1", creds, None, connect=["tcp/127.0.0.1:7447"]) == str(creds / "r1.json5")
    # Another endpoint: a private copy with it, same credentials.
    path = Path(sec.resolve_zenoh_config("r1", creds, None, connect=["tcp/127.0.0.1:9000"]))
    assert path != creds / "r1.json5"
    assert stat.S_IMODE(path.stat().st_mode) == 0o600 and stat.S_IMODE(path.parent.stat().st_mode) == 0o700
    copy = json.loads(str(zenoh.Config.from_file(str(path))))
    assert copy["connect"]["endpoints"] == ["tcp/127.0.0.1:9000"]
    assert copy["transport"]["auth"]["usrpwd"] == sec.config_dict_for("r1", creds)["transport"]["auth"]["usrpwd"]
    router = Path(sec.resolve_zenoh_config("supervisor", creds, None, listen=["tcp/127.0.0.1:9001"]))
    assert json.loads(str(zenoh.Config.from_file(str(router))))["listen"]["endpoints"] == ["tcp/127.0.0.1:9001"]


def test_start_credentials_are_private_and_removable():
    creds = sec.start_credentials("demo", 2, "tcp/127.0.0.1:7999", spare=3)
    try:
        assert stat.S_IMODE(creds.stat().st_mode) == 0o700
        assert sec.load_manifest(creds)["robots"] == sec.robot_ids(5)
        assert sec.config_dict_for("r5", creds)["connect"]["endpoints"] == ["tcp/127.0.0.1:7999"]
    finally:
        sec.remove_credentials(creds)
    assert not creds.exists()
