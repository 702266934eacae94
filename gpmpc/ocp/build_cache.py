"""The cache of compiled shared libraries (generated OCP functions, the HPIPM C layer): only code we built is loaded.

- Location: ``codegen.cache_dir``; null (the default) is a per-user folder, ``$XDG_CACHE_HOME/gpmpc/codegen`` or
  ``~/.cache/gpmpc/codegen``, never the working directory (a checkout cannot bring libraries along).
- The folder is created owner-only (0700); one owned by another user or writable by group/others is refused.
- A library is loaded only when the seal written beside it at build time (``<lib>.sha256``: HMAC-SHA256 over its
  cache name and bytes with the cache folder's secret, :mod:`gpmpc.ocp.library_seal`) matches and both files are
  the user's and not writable by others; anything else (a planted file, an overwritten library, another key's
  library copied in with its sidecar, a sidecar recomputed by hand, a lost one) is rebuilt, with a warning.
- Compiler and flags are allow-listed: a known C compiler, and flags that only set optimisation, target, warnings
  or macros (nothing like ``-wrapper``, ``-fplugin=``, ``-B``, ``-specs=`` or ``@file`` that runs or reads other
  programs).
- Each compiler runs in its own process group, which is killed when the stage stops (error, Ctrl-C, SIGTERM) and
  dies with the stage on Linux; a build folder left by a killed stage (``build-<pid>-*``) is removed, and what
  still runs in it killed, by the next build in the same cache.
"""

from __future__ import annotations

import contextlib
import ctypes
import fcntl
import functools
import logging
import os
import platform
import re
import shutil
import signal
import stat
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

from gpmpc.atomic import pid_alive
from gpmpc.errors import ConfigError, SolverError
from gpmpc.ocp.library_seal import seal, sidecar_of, verified

log = logging.getLogger(__name__)

_COMPILERS = re.compile(r"^(gcc|cc|clang)(-\d+(\.\d+)*)?$")
_FLAGS = re.compile(
    r"^(-O[0-3sgz]?|-Ofast|-g[0-3]?|-pipe|-march=[\w.+-]+|-mtune=[\w.+-]+|-m[a-z0-9][\w.+-]*"
    r"|-f(no-)?[a-z0-9][a-z0-9-]*|-W[a-z][a-z0-9-]*|-D[A-Za-z_]\w*(=[\w.+-]*)?|-std=[\w+]+)$"
)
_UNSAFE_F = ("-fplugin", "-fprofile", "-fdump", "-fauto-profile", "-fdebug-prefix-map", "-ffile-prefix-map")


def default_cache_dir() -> Path:
    """The per-user cache folder: $XDG_CACHE_HOME/gpmpc/codegen, else ~/.cache/gpmpc/codegen."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "gpmpc" / "codegen"


def cache_dir(setting: str | os.PathLike | None) -> Path:
    """The ``codegen.cache_dir`` setting as a trusted folder (created owner-only; refused when others can write it)."""
    path = default_cache_dir() if setting in (None, "") else Path(str(setting)).expanduser()
    path.mkdir(parents=True, exist_ok=True, mode=0o700)
    st = path.lstat()
    if stat.S_ISLNK(st.st_mode) or not stat.S_ISDIR(st.st_mode):
        raise ConfigError("codegen.cache_dir", f"{path} is not a folder", "give a folder (null = per-user cache)")
    if st.st_uid != os.getuid() or st.st_mode & 0o022:
        raise ConfigError(
            "codegen.cache_dir",
            f"{path} is owned by another user or writable by group/others "
            f"(mode {oct(st.st_mode & 0o777)}): libraries in it cannot be trusted",
            f"chmod 700 {path}, or choose another codegen.cache_dir (null = per-user cache)",
        )
    return path


def check_toolchain(compiler: str, flags: Sequence[str], flags_field: str = "codegen.flags") -> str:
    """The compiler's executable (a known C compiler found on PATH or given by path) after checking the flags (a
    refused one is named as ``flags_field``)."""
    name = Path(str(compiler)).name
    if not _COMPILERS.match(name):
        raise ConfigError(
            "codegen.compiler",
            f"{compiler!r} is not a known C compiler",
            "use gcc, cc or clang (optionally versioned, e.g. gcc-12), by name or path",
        )
    for flag in flags:
        f = str(flag)
        if not _FLAGS.match(f) or f.startswith(_UNSAFE_F):
            raise ConfigError(
                flags_field,
                f"flag {f!r} is not allowed (only optimisation, target, warning and "
                "macro flags: a flag may not run or read other programs or files)",
                f"e.g. {flags_field}=[-O2] or [-O3,-march=native]",
            )
    found = shutil.which(str(compiler))
    return found or ""


def native_target(compiler: str, flags: Sequence[str]) -> str:
    """What ``-march=native`` in ``flags`` means on this machine (part of a cache key, so a cache shared by machines
    never loads a library built for another CPU); empty when the flags do not ask for the native target."""
    return _native_target(compiler) if compiler and "-march=native" in [str(f) for f in flags] else ""


@functools.lru_cache(maxsize=8)
def _native_target(compiler: str) -> str:
    """The compiler's resolved target options (GCC; empty where the compiler cannot print them) and this CPU's model
    and feature flags."""
    try:
        out = subprocess.run(
            [compiler, "-march=native", "-Q", "--help=target"], capture_output=True, text=True, timeout=30.0
        ).stdout
    except (OSError, subprocess.SubprocessError):
        out = ""
    return out + "\n" + _cpu_signature()


def _cpu_signature() -> str:
    """The first CPU's model name and feature flags (Linux /proc/cpuinfo), else the platform's processor string."""
    try:
        lines = Path("/proc/cpuinfo").read_text().splitlines()
    except OSError:
        lines = []
    keep = {}
    for line in lines:
        key = line.split(":", 1)[0].strip()
        if key in ("model name", "flags", "Features", "CPU part") and key not in keep:
            keep[key] = line
    return "\n".join(keep.values()) or f"{platform.machine()} {platform.processor()}"


def _die_with_parent() -> None:  # pragma: no cover - runs in the child between fork and exec
    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
        except OSError:
            pass


def _kill_group(pgid: int) -> None:
    try:
        os.killpg(pgid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass


def remove_stale_builds(cache: Path) -> None:
    """Remove build folders of stages that died (``build-<pid>-*`` with a dead pid), killing their compiler group."""
    for entry in cache.glob("build-*-*"):
        parts = entry.name.split("-")
        if len(parts) < 3 or not parts[1].isdigit() or pid_alive(int(parts[1])) or not entry.is_dir():
            continue
        try:
            for pgid in (entry / "pgid").read_text().split():
                _kill_group(int(pgid))
        except (OSError, ValueError):
            pass
        shutil.rmtree(entry, ignore_errors=True)


@contextlib.contextmanager
def _build_lock(lib: Path, timeout_s: float, what: str) -> Iterator[None]:
    """Hold an exclusive lock on ``<lib>.lock`` (owner-only; released by the kernel if this process dies; the
    holder's pid written into it). While another process holds it, say so and wait, at most twice ``timeout_s``
    (the build's own limit, which bounds the holder's build: a holder still busy after that is stuck), then
    SolverError naming it."""
    path = lib.with_name(lib.name + ".lock")
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o600)
    try:
        if not _try_lock(fd):
            holder = path.read_text(errors="replace").strip() or "?"
            log.warning("[codegen] %s: waiting for process %s, which is building it (%s) ...", what, holder, path)
            deadline = time.monotonic() + 2.0 * timeout_s
            while not _try_lock(fd):
                if time.monotonic() > deadline:
                    raise SolverError(
                        "codegen",
                        f"process {holder} has held the build lock of {what} for more than {2.0 * timeout_s:g} s "
                        "(twice codegen.timeout_s)",
                        f"wait for that process or stop it ({path})",
                    )
                time.sleep(0.2)
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        yield
    finally:
        os.close(fd)


def _try_lock(fd: int) -> bool:
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return False
    return True


def build_once(
    lib: Path, command: Callable[[Path], Sequence[str] | BuildSteps], *, timeout_s: float, what: str, fix: str
) -> bool:
    """Make sure the cache holds a verified ``lib``: build it (:func:`build_library`) unless it is there already.
    Processes that need the same library at once (the workers of a sweep or of the tests) build it once: the
    others wait for the lock and then find it verified. Returns whether this call built it."""
    if verified(lib):
        return False
    with _build_lock(lib, timeout_s, what):
        if verified(lib):
            return False
        build_library(lib, command, timeout_s=timeout_s, what=what, fix=fix)
        return True


@dataclass(frozen=True)
class BuildSteps:
    """The commands of one build (:func:`build_library`): ``compile`` run at once, as many at a time as this process
    may use CPUs (e.g. one compiler per translation unit, :mod:`gpmpc.ocp.c_units`), then ``link``, which writes
    ``out.so`` in the build folder."""

    compile: tuple[tuple[str, ...], ...]
    link: tuple[str, ...]


def usable_cpus() -> int:
    """How many CPUs this process may run on (its affinity mask where the OS has one)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not on Linux
        return max(1, os.cpu_count() or 1)


def build_library(
    lib: Path, command: Callable[[Path], Sequence[str] | BuildSteps], *, timeout_s: float, what: str, fix: str
) -> None:
    """Compile into ``lib`` with ``command(build_folder)``: one compiler command line writing ``build_folder/out.so``,
    or :class:`BuildSteps`; then record the library's digest. Each compiler runs in its own process group, killed if
    this call does not return normally; ``timeout_s`` bounds the whole build."""
    cache = lib.parent
    remove_stale_builds(cache)
    if lib.exists() or sidecar_of(lib).exists():
        log.warning(
            "codegen: %s in the cache is not verified (planted, changed or without its digest): rebuilding", lib.name
        )
    tmp = Path(tempfile.mkdtemp(prefix=f"build-{os.getpid()}-", dir=cache))
    t0 = time.perf_counter()
    try:
        steps = command(tmp)
        if not isinstance(steps, BuildSteps):
            steps = BuildSteps((), tuple(steps))
        jobs = min(usable_cpus(), max(1, len(steps.compile)))
        argv = steps.link
        log.info(
            "[codegen] compiling %s with %s %s%s (once: the library is cached in %s) ...",
            what,
            Path(argv[0]).name,
            " ".join(a for a in argv[1:] if a.startswith("-O")),
            f" ({len(steps.compile)} translation units, {jobs} at a time)" if len(steps.compile) > 1 else "",
            cache,
        )
        deadline = time.monotonic() + timeout_s
        run = _Compilers(tmp, deadline, timeout_s, what, fix)
        run.all([list(a) for a in steps.compile], jobs)
        run.all([list(argv)], 1)
        out = tmp / "out.so"
        if not out.is_file():  # a flag such as -fsyntax-only: the compiler succeeded without writing the library
            raise SolverError("codegen", f"{Path(argv[0]).name} wrote no library for {what}", f"check the flags; {fix}")
        os.chmod(out, 0o700)
        sidecar = tmp / "out.sha256"
        sidecar.write_text(seal(out, lib.name, cache) + "\n")
        os.chmod(sidecar, 0o600)
        os.replace(out, lib)  # atomic: concurrent builds of the same key are harmless
        os.replace(sidecar, sidecar_of(lib))
        log.info("[codegen] compiled %s in %.1f s", what, time.perf_counter() - t0)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


@dataclass
class _Compilers:
    """Compiler processes of one build folder: each in its own process group (recorded in ``<tmp>/pgid`` for
    :func:`remove_stale_builds`), stderr to a file, all killed when a step fails, times out or is interrupted."""

    tmp: Path
    deadline: float
    timeout_s: float
    what: str
    fix: str
    started: int = 0

    def all(self, argvs: list[list[str]], jobs: int) -> None:
        """Run ``argvs``, at most ``jobs`` at a time, in order of start; raise SolverError on the first failure."""
        pending = list(argvs)
        running: list[tuple[subprocess.Popen, Path, list[str]]] = []
        try:
            while pending or running:
                while pending and len(running) < jobs:
                    running.append(self._start(pending.pop(0)))
                for entry in list(running):
                    proc, err, argv = entry
                    if proc.poll() is None:
                        continue
                    running.remove(entry)
                    if proc.returncode != 0:
                        message = err.read_text(errors="replace")[-400:]
                        raise SolverError("codegen", f"{Path(argv[0]).name} failed on {self.what}: {message}", self.fix)
                if time.monotonic() > self.deadline:
                    raise SolverError(
                        "codegen",
                        f"compiling {self.what} exceeded {self.timeout_s} s",
                        "raise codegen.timeout_s or use lower optimisation flags (-O1)",
                    )
                if running:
                    with contextlib.suppress(subprocess.TimeoutExpired):
                        running[0][0].wait(timeout=0.02)
        finally:
            for proc, _, _ in running:
                if proc.poll() is None:
                    _kill_group(proc.pid)
                    proc.wait()

    def _start(self, argv: list[str]) -> tuple[subprocess.Popen, Path, list[str]]:
        err = self.tmp / f"compiler-{self.started}.err"
        self.started += 1
        with open(err, "w") as fh:
            proc = subprocess.Popen(
                argv, stdout=subprocess.DEVNULL, stderr=fh, start_new_session=True, preexec_fn=_die_with_parent
            )
        with open(self.tmp / "pgid", "a") as fh:
            fh.write(f"{proc.pid}\n")
        return proc, err, argv
