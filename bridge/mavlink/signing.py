"""MAVLink 2 signing keys from a file."""

from __future__ import annotations

import hashlib
import re
from pathlib import Path


def load_signing_key(path: str | Path) -> bytes:
    """Read a 32-byte MAVLink 2 signing secret from ``path``.

    Accepted contents: exactly 32 raw bytes; 64 hex digits; or a passphrase line, hashed
    with SHA-256 as MAVProxy's ``signing setup PASSPHRASE`` and QGroundControl do.

    Raises:
        ValueError: naming the file, when it cannot be read or is empty.
    """
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise ValueError(
            f"{p}: expected a readable MAVLink signing key file, found {exc.strerror}"
        ) from None
    try:
        text: str | None = data.decode("utf-8").strip()
    except UnicodeDecodeError:
        text = None
    if text is not None and re.fullmatch(r"[0-9a-fA-F]{64}", text):
        return bytes.fromhex(text)
    if len(data) == 32 and (text is None or not text.isprintable()):
        return data
    if not text:
        raise ValueError(
            f"{p}: expected 32 raw bytes, 64 hex digits or a passphrase, found {len(data)} bytes"
        )
    return hashlib.sha256(text.encode("utf-8")).digest()
