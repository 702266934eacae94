"""The seal of cached libraries (gpmpc/ocp/library_seal.py): only a file built for that name in that cache is
loaded; a hand-made sidecar, another key's library with its own sidecar, or a changed secret are refused."""

from __future__ import annotations

import hashlib
import shutil

from gpmpc.ocp.build_cache import build_library, cache_dir, verified
from gpmpc.ocp.library_seal import KEY_NAME, sidecar_of


def _build(lib, text: str) -> None:
    build_library(lib, lambda tmp: ("sh", "-c", f"printf '{text}' > {tmp / 'out.so'}"), timeout_s=30, what="t", fix="-")


def test_a_built_library_is_verified_and_a_changed_one_is_not(tmp_path):
    lib = cache_dir(tmp_path / "cg") / "a.so"
    _build(lib, "A")
    assert verified(lib)
    lib.write_bytes(b"B")
    assert not verified(lib)


def test_a_sidecar_recomputed_by_hand_is_refused(tmp_path):
    lib = cache_dir(tmp_path / "cg") / "a.so"
    _build(lib, "A")
    lib.write_bytes(b"planted")
    sidecar_of(lib).write_text(hashlib.sha256(b"planted").hexdigest() + "\n")  # what `sha256sum` would write
    assert not verified(lib)


def test_another_keys_library_copied_in_with_its_sidecar_is_refused(tmp_path):
    cache = cache_dir(tmp_path / "cg")
    mine, other = cache / "mine.so", cache / "other.so"
    _build(mine, "M")
    _build(other, "O")
    assert verified(mine) and verified(other)
    shutil.copy(other, mine)
    shutil.copy(sidecar_of(other), sidecar_of(mine))
    assert not verified(mine)


def test_a_library_of_another_cache_folder_is_refused(tmp_path):
    a, b = cache_dir(tmp_path / "a") / "x.so", cache_dir(tmp_path / "b") / "x.so"
    _build(a, "X")
    shutil.copy(a, b)
    shutil.copy(sidecar_of(a), sidecar_of(b))
    b.chmod(0o700)
    assert verified(a) and not verified(b)  # each folder has its own secret


def test_a_secret_others_may_read_is_replaced_and_the_library_rebuilt(tmp_path):
    lib = cache_dir(tmp_path / "cg") / "a.so"
    _build(lib, "A")
    (lib.parent / KEY_NAME).chmod(0o644)
    assert not verified(lib)  # a new secret: every library is rebuilt once
    assert (lib.parent / KEY_NAME).stat().st_mode & 0o077 == 0
    _build(lib, "A")
    assert verified(lib)
