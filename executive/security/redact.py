"""Redaction: the one way secrets are kept out of logs, metadata, status and error lines.

Used by the credentials and config errors, the recorder's ``zenoh_config``
metadata and the processes' ``--zenoh-config`` error messages.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping
from typing import Any

__all__ = ["REDACTED", "redact", "is_secret_key"]

REDACTED = "<redacted>"

_SECRET_WORDS = ("password", "passwd", "secret", "token", "private", "credential")
# A PEM private key, complete or cut short (then up to the end of the text).
_PEM_PRIVATE_RE = re.compile(
    r"-----BEGIN ([A-Z0-9 ]*)PRIVATE KEY-----(?:.*?-----END \1PRIVATE KEY-----|.*\Z)", re.S
)
_TEXT_SECRET_RE = re.compile(
    r"""(?P<key>["']?(?:password|passwd|secret)["']?\s*[:=]\s*)(?P<q>["']?)(?P<val>[^"'\s,}]+)(?P=q)""",
    re.I,
)


def is_secret_key(name: str) -> bool:
    """Whether a config or metadata key names a secret: a password, secret, token,
    credential, private key (path, PEM or base64 text) or a bare ``key``."""
    n = name.lower()
    return (any(w in n for w in _SECRET_WORDS) or n in ("pass", "key") or n.endswith(("_key", "_pem"))
            or "key_base64" in n or n.endswith("_key_file_content"))


def redact(value: Any, secrets: Iterable[str] = ()) -> Any:
    """A copy of ``value`` with secrets replaced by ``<redacted>``.

    Dicts (and lists, tuples) are walked: the non-empty value of any key that
    names a secret (:func:`is_secret_key`) is replaced.  Strings (config text,
    log lines, exception messages) lose PEM private keys, ``password: "..."``
    pairs and every literal in ``secrets``; bytes likewise when they are UTF-8.
    Other values are returned unchanged.  The input is never mutated.
    """
    known = sorted({s for s in secrets if s}, key=len, reverse=True)
    return _redact(value, known)


def _redact(value: Any, known: list[str]) -> Any:
    if isinstance(value, Mapping):
        return {
            k: (REDACTED if isinstance(k, str) and is_secret_key(k) and v not in (None, "", [], {})
                else _redact(v, known))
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
