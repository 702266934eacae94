"""Builds of several commands (gpmpc/ocp/build_cache.py BuildSteps): side by side, then the link; a failure or a time
limit stops every process of the build."""

from __future__ import annotations

import os
import time

import pytest

import gpmpc.ocp.build_cache as build_cache
from gpmpc.errors import SolverError
from gpmpc.ocp.build_cache import BuildSteps, build_library, cache_dir, verified


def _sh(script: str) -> tuple[str, ...]:
    return ("sh", "-c", script)


def _gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


@pytest.fixture
def two_cpus(monkeypatch):
    monkeypatch.setattr(build_cache, "usable_cpus", lambda: 2)


def test_compile_steps_run_side_by_side_then_the_link(tmp_path, two_cpus):
    """Each compile step waits (up to 20 s) for the other's file, so the build finishes only if both run at once."""
    lib = cache_dir(tmp_path / "cg") / "pair.so"

    def command(tmp):
        a, b = tmp / "a.o", tmp / "b.o"
        wait_for = "i=0; while [ ! -e {} ] && [ $i -lt 200 ]; do sleep 0.1; i=$((i+1)); done; test -e {}"
        return BuildSteps(
            compile=(_sh(f"echo A > {a}; " + wait_for.format(b, b)), _sh(f"echo B > {b}; " + wait_for.format(a, a))),
            link=_sh(f"cat {a} {b} > {tmp / 'out.so'}"),
        )

    build_library(lib, command, timeout_s=60, what="pair", fix="-")
    assert verified(lib) and lib.read_text() == "A\nB\n"
    assert not list(lib.parent.glob("build-*"))


def test_a_failing_step_stops_the_build_and_says_why(tmp_path, two_cpus):
    lib = cache_dir(tmp_path / "cg") / "broken.so"
    pid_file = tmp_path / "sleeper.pid"

    def command(tmp):
        return BuildSteps(
            compile=(
                _sh(f"echo $$ > {pid_file}; exec sleep 30"),
                _sh("sleep 0.3; echo 'unit1.c:3: error: boom' >&2; exit 1"),
            ),
            link=_sh(f"touch {tmp / 'out.so'}"),
        )

    with pytest.raises(SolverError, match="boom") as err:
        build_library(lib, command, timeout_s=60, what="broken", fix="check codegen.flags")
    assert "check codegen.flags" in str(err.value)
    assert _gone(int(pid_file.read_text()))  # the other compiler was killed, not left running
    assert not lib.exists() and not list(lib.parent.glob("build-*"))


def test_the_time_limit_bounds_the_whole_build(tmp_path, two_cpus):
    lib = cache_dir(tmp_path / "cg") / "slow.so"
    pid_file = tmp_path / "slow.pid"

    def command(tmp):
        return BuildSteps(compile=(_sh(f"echo $$ > {pid_file}; exec sleep 30"),), link=_sh(f"touch {tmp / 'out.so'}"))

    t0 = time.monotonic()
    with pytest.raises(SolverError, match="exceeded 0.5 s"):
        build_library(lib, command, timeout_s=0.5, what="slow", fix="-")
    assert time.monotonic() - t0 < 20.0  # stopped at the limit, not after the 30 s sleep
    assert _gone(int(pid_file.read_text())) and not lib.exists()


def test_a_single_command_line_is_still_one_build(tmp_path):
    lib = cache_dir(tmp_path / "cg") / "one.so"
    build_library(lib, lambda tmp: ["sh", "-c", f"echo one > {tmp / 'out.so'}"], timeout_s=30, what="one", fix="-")
    assert verified(lib) and lib.read_text() == "one\n"


def test_a_killed_build_with_several_compilers_is_cleaned_by_the_next(tmp_path):
    import subprocess

    cache = cache_dir(tmp_path / "cg")
    dead = subprocess.Popen(["true"])
    dead.wait()
    orphans = [subprocess.Popen(["sleep", "30"], start_new_session=True) for _ in range(2)]
    stale = cache / f"build-{dead.pid}-two"
    stale.mkdir()
    (stale / "pgid").write_text("".join(f"{p.pid}\n" for p in orphans))
    build_cache.remove_stale_builds(cache)
    assert not stale.exists()
    assert all(p.wait(timeout=5) != 0 for p in orphans)


def test_a_compiler_that_succeeds_without_writing_the_library_is_an_error(tmp_path):
    """e.g. -fsyntax-only: reported as such, not as a file-system fault on a missing out.so."""
    lib = cache_dir(tmp_path / "cg") / "none.so"
    with pytest.raises(SolverError) as err:
        build_library(lib, lambda tmp: _sh("true"), timeout_s=30.0, what="nothing", fix="drop the flag")
    assert "wrote no library for nothing" in str(err.value) and "drop the flag" in str(err.value)
    assert not lib.exists()


def test_a_build_lock_held_by_another_process_is_waited_for_then_named(tmp_path, caplog):
    """The wait is said (with the holder's pid) and bounded by the build's time limit."""
    import subprocess
    import sys

    lib = cache_dir(tmp_path / "cg") / "held.so"
    lock = lib.with_name(lib.name + ".lock")
    holder = subprocess.Popen(
        [sys.executable, "-c", "import fcntl, os, sys, time; fd = os.open(sys.argv[1], os.O_RDWR | os.O_CREAT, 0o600);"
         " fcntl.flock(fd, fcntl.LOCK_EX); os.write(fd, f'{os.getpid()}\\n'.encode()); print('held', flush=True);"
         " time.sleep(60)", str(lock)],
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert holder.stdout.readline().strip() == "held"
        with caplog.at_level("WARNING", logger="gpmpc.ocp.build_cache"), pytest.raises(SolverError) as err:
            build_cache.build_once(lib, lambda tmp: _sh("true"), timeout_s=0.25, what="held", fix="-")
        assert f"process {holder.pid} has held the build lock" in str(err.value)
        assert any(f"waiting for process {holder.pid}" in r.getMessage() for r in caplog.records)
    finally:
        holder.kill()
        holder.wait()
    # the lock went with the holder: the next build runs
    assert build_cache.build_once(lib, lambda tmp: _sh(f"echo ok > {tmp / 'out.so'}"), timeout_s=30, what="x", fix="-")
