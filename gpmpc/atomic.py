"""Write-to-temporary-then-rename helpers: a crashed stage never leaves a half-written output.

Every output is first written to ``.<name>.<pid>-<random>.tmp<suffix>`` beside it and renamed onto it on success; on an
error (SIGINT and SIGTERM included, see pipeline/_entry.py) the temporary file is deleted. Outputs that belong
together are renamed together at the end of an :func:`output_group`. A process killed outright
(``kill -9``) cannot delete it, so the next write of the same target removes the temporary files of that target whose
writing process no longer exists (:func:`remove_stale_temps`).
"""

from __future__ import annotations

import contextlib
import os
import re
import secrets
import signal
import threading
from collections.abc import Iterator
from contextvars import ContextVar
from pathlib import Path

#: the (temporary, target) renames of the enclosing :func:`output_group`, None outside one
_GROUP: ContextVar[list[tuple[Path, Path]] | None] = ContextVar("gpmpc_output_group", default=None)


def temp_path_for(path: Path) -> Path:
    """A fresh temporary name beside ``path`` that carries this process' id (and ends in the target's suffix, which
    writers such as matplotlib read the format from)."""
    return path.with_name(f".{path.name}.{os.getpid()}-{secrets.token_hex(6)}.tmp{path.suffix}")


def pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # another user's process: not ours to judge
    return True


def remove_stale_temps(path: Path) -> list[Path]:
    """Delete the temporary files of ``path`` left by writers that have died; returns them."""
    pattern = re.compile(rf"^\.{re.escape(path.name)}\.(\d+)-[0-9a-f]+\.tmp{re.escape(path.suffix)}$")
    removed = []
    if not path.parent.is_dir():
        return removed
    for entry in path.parent.iterdir():
        m = pattern.match(entry.name)
        if m and int(m.group(1)) != os.getpid() and not pid_alive(int(m.group(1))):
            entry.unlink(missing_ok=True)
            removed.append(entry)
    return removed


_DEFERRED = (signal.SIGINT, signal.SIGTERM)


@contextlib.contextmanager
def signals_deferred() -> Iterator[None]:
    """Hold SIGINT and SIGTERM back (delivered on exit, to the handlers in place before) while a temporary file is
    created and handed to the code that deletes it on an error: a signal in between would leave it behind.

    Done with Python-level handlers that only record the signal, not with a thread's signal mask: in a process with
    other threads (torch's, a launcher's, pytest-xdist's) the kernel may deliver a signal to any of them, and Python
    then runs the handler on the main thread at once. On other threads, where handlers cannot be set, a no-op; so is
    a signal whose current handler was not set from Python (it cannot be restored)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    held: list[int] = []
    previous = {s: h for s in _DEFERRED if (h := signal.getsignal(s)) is not None}
    for s in previous:
        signal.signal(s, lambda signum, frame: held.append(signum))
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        for s in dict.fromkeys(held):
            signal.raise_signal(s)  # runs the restored handler now (e.g. KeyboardInterrupt from here)


def open_temp(path: Path):
    """(temporary path, binary file opened for exclusive creation) beside ``path``, after removing stale ones; the
    file gets the usual permissions (umask)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_temps(path)
    while True:
        tmp = temp_path_for(path)
        try:
            return tmp, open(tmp, "xb")
        except FileExistsError:
            continue


def commit(tmp: Path, path: Path) -> None:
    """Rename the finished temporary file ``tmp`` onto ``path``: now, or inside an :func:`output_group` when the
    group ends without an error."""
    group = _GROUP.get()
    if group is None:
        os.replace(tmp, path)
    else:
        group.append((tmp, path))


@contextlib.contextmanager
def output_group() -> Iterator[None]:
    """The outputs written inside (:func:`atomic_path`, :func:`atomic_write_text`, LogWriter) replace their targets
    together when the block ends without an error, or none does: for a stage whose outputs belong together (a GP
    artifact and its training log, tables and figures), so an interrupt or a late error never leaves new files
    beside old ones. The renames run with SIGINT and SIGTERM held back; only a ``kill -9`` during those few renames
    can split the set. A group inside a group joins the outer one."""
    if _GROUP.get() is not None:
        yield
        return
    pending: list[tuple[Path, Path]] = []
    token = _GROUP.set(pending)
    try:
        yield
    except BaseException:
        for tmp, _ in pending:
            tmp.unlink(missing_ok=True)
        raise
    finally:
        _GROUP.reset(token)
    with signals_deferred():
        try:
            for tmp, path in pending:
                os.replace(tmp, path)
        finally:
            for tmp, _ in pending:
                tmp.unlink(missing_ok=True)


@contextlib.contextmanager
def outside_group() -> Iterator[None]:
    """Inside, outputs replace their targets at once again, also within an :func:`output_group` (e.g. the list of
    what is missing, written before the error that discards the group's other outputs)."""
    token = _GROUP.set(None)
    try:
        yield
    finally:
        _GROUP.reset(token)


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success rename it onto ``path`` (:func:`commit`), on error delete
    it."""
    path = Path(path)
    with signals_deferred():
        tmp_path, fh = open_temp(path)
        fh.close()
    try:
        yield tmp_path
        commit(tmp_path, path)
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise


def current_umask() -> int:
    current = os.umask(0)
    os.umask(current)
    return current


def atomic_write_text(path: str | Path, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text)
