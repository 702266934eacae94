"""The processes a sweep started, and stopping them with it.

A process-pool launcher (joblib's loky workers, a local Ray cluster) runs the jobs of ``gpmpc <stage> -m`` in
processes of their own. When the sweep's own process gets SIGINT / SIGTERM it must pass the signal on and wait for
them: otherwise the orphaned workers finish their jobs and replace outputs after the command has already said
"interrupted; earlier outputs are left intact". Each worker's stage unwinds as a single run does
(``pipeline._entry.run_stage``): the outputs it was writing are deleted, earlier ones stay.

Descendants are read from Linux's ``/proc/<pid>/task/<tid>/children``; elsewhere from ``psutil`` when it is
installed (Ray brings it), else none are known and the signal reaches only the sweep's own process.
"""

from __future__ import annotations

import os
import signal
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

_PROC = Path("/proc")


def _children(pid: int) -> list[int]:
    tasks = _PROC / str(pid) / "task"
    if _PROC.is_dir():
        found: list[int] = []
        try:
            for task in tasks.iterdir():
                try:
                    found += [int(c) for c in (task / "children").read_text().split()]
                except OSError:  # the thread ended meanwhile
                    continue
        except OSError:  # the process ended meanwhile
            return []
        return found
    try:
        import psutil
    except ImportError:
        return []
    try:
        return [c.pid for c in psutil.Process(pid).children()]
    except psutil.Error:
        return []


def descendants(pid: int | None = None) -> list[int]:
    """Every live process below ``pid`` (default: this one), parents before their children."""
    out: list[int] = []
    todo = [os.getpid() if pid is None else pid]
    while todo:
        kids = [c for c in _children(todo.pop()) if c not in out]
        out += kids
        todo += kids
    return [p for p in out if _alive(p)]


def _alive(pid: int) -> bool:
    stat = _PROC / str(pid) / "stat"
    try:
        return stat.read_text().rsplit(")", 1)[1].split()[0] != "Z"  # a zombie has ended
    except (OSError, IndexError):
        try:
            os.kill(pid, 0)
        except OSError:
            return False
        return True


def _send(pids: list[int], signum: int) -> None:
    for p in pids:
        try:
            os.kill(p, signum)
        except OSError:  # ended meanwhile
            pass


def stop_descendants(signum: int, grace_s: float) -> list[int]:
    """Pass ``signum`` to every descendant, wait up to ``grace_s`` for them to end, SIGKILL the rest; returns the
    pids that had to be killed."""
    pids = descendants()
    _send(pids, signum)
    deadline = time.monotonic() + grace_s
    while time.monotonic() < deadline:
        pids = [p for p in pids if _alive(p)] + [p for p in descendants() if p not in pids]
        if not pids:
            return []
        time.sleep(0.05)
    _send(pids, signal.SIGKILL)
    deadline = time.monotonic() + 5.0  # SIGKILL cannot be held up: only the kernel's reaping is waited for
    while time.monotonic() < deadline and any(_alive(p) for p in pids):
        time.sleep(0.02)
    return pids


@contextmanager
def workers_stop_with_us(label: str, grace_s: float) -> Iterator[None]:
    """While the block runs, SIGINT / SIGTERM stop this process's descendants first (``stop_descendants`` with
    SIGTERM, which every stage unwinds on; process-pool workers ignore SIGINT, so that Ctrl-C reaches only the
    parent), then this process with 130 / 143 and a message (``label``: who is speaking). The handlers that were set
    before are put back after the block."""

    def handler(signum: int, _frame: Any) -> None:
        name = "interrupted" if signum == signal.SIGINT else "terminated (SIGTERM)"
        print(f"{label}: {name}; stopping the sweep's workers (up to {grace_s:g} s)", file=sys.stderr, flush=True)
        killed = stop_descendants(signal.SIGTERM, grace_s)
        if killed:
            print(f"{label}: killed workers that did not stop in time: {killed}", file=sys.stderr, flush=True)
        print(f"{label}: error: {name}; earlier outputs are left intact", file=sys.stderr, flush=True)
        sys.stdout.flush()
        os._exit(130 if signum == signal.SIGINT else 143)  # the pool's own shutdown would wait on the dead workers

    previous = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in previous.items():
            if h is not None:
                signal.signal(s, h)
