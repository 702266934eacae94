"""The seal of a cached library: what makes a file in the codegen cache one we built for that name.

At build time the library gets a sidecar ``<lib>.sha256`` holding HMAC-SHA256 over the library's cache name and
its bytes, keyed by a random secret of the cache folder (``.seal-key``, 32 bytes, owner-only, made at first use).
A library is loaded only when its sidecar holds that value, so
- a changed, truncated or planted file is refused (its seal does not match);
- a valid library of another cache key, copied over this one with its sidecar, is refused (the name is sealed);
- a sidecar recomputed by hand (``sha256sum lib > lib.sha256``) is refused (it needs the secret).
What it cannot stop is code running as the same user, which can read the secret (and could change this checkout).
A refused library is rebuilt (gpmpc/ocp/build_cache.py); a new or replaced secret makes every library rebuild once.
"""

from __future__ import annotations

import hashlib
import hmac
import os
import stat
from pathlib import Path

KEY_NAME = ".seal-key"
KEY_BYTES = 32


def owned_private(path: Path, *, readable_by_others: bool = True) -> bool:
    """``path`` is a regular file (not a link) of this user that nobody else may write (nor read, when
    ``readable_by_others`` is False)."""
    try:
        st = path.lstat()
    except FileNotFoundError:
        return False
    barred = 0o022 if readable_by_others else 0o077
    return stat.S_ISREG(st.st_mode) and st.st_uid == os.getuid() and not st.st_mode & barred


def _secret(cache: Path) -> bytes:
    """The cache folder's secret; made (or remade, when it is not a private file of 32 bytes) here."""
    path = cache / KEY_NAME
    if owned_private(path, readable_by_others=False):
        key = path.read_bytes()
        if len(key) == KEY_BYTES:
            return key
    tmp = cache / f"{KEY_NAME}.{os.getpid()}.tmp"
    tmp.unlink(missing_ok=True)
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "wb") as fh:
        fh.write(os.urandom(KEY_BYTES))
    try:
        if owned_private(path, readable_by_others=False) and path.stat().st_size == KEY_BYTES:
            return path.read_bytes()  # another process made it meanwhile
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path.read_bytes()


def seal(lib_bytes_path: Path, name: str, cache: Path) -> str:
    """HMAC-SHA256 (hex) over ``name`` and the bytes of the file ``lib_bytes_path``, keyed by ``cache``'s secret."""
    mac = hmac.new(_secret(cache), name.encode() + b"\0", hashlib.sha256)
    with open(lib_bytes_path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            mac.update(block)
    return mac.hexdigest()


def sidecar_of(lib: Path) -> Path:
    return lib.with_name(lib.name + ".sha256")


def verified(lib: Path) -> bool:
    """True when ``lib`` and its sidecar are this user's, not writable by others, and the sidecar holds the seal of
    ``lib``'s bytes under its own name in its own cache folder."""
    sidecar = sidecar_of(lib)
    if not (owned_private(lib) and owned_private(sidecar)):
        return False
    try:
        return hmac.compare_digest(sidecar.read_text().strip(), seal(lib, lib.name, lib.parent))
    except OSError:
        return False
