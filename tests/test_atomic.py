"""Atomic output writing: rename on success, nothing left on failure, normal permissions."""

import pytest

from gpmpc.atomic import atomic_path, atomic_write_text, current_umask


def test_success_replaces_and_failure_keeps_the_old_file(tmp_path):
    target = tmp_path / "sub" / "table.md"
    atomic_write_text(target, "v1")
    assert target.read_text() == "v1"
    assert oct(target.stat().st_mode & 0o777) == oct(0o666 & ~current_umask())
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("crash")
    assert target.read_text() == "v1"
    assert sorted(p.name for p in target.parent.iterdir()) == ["table.md"]
